"""ar-tracking detect-markers: square markers in still images, with pose where a camera is given."""
from pathlib import Path

import cv2
from tqdm import tqdm

from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.cli.main import number, print_json
from ar_tracking.errors import ArTrackingError
from ar_tracking.markers.detect import BACKENDS
from ar_tracking.markers.tracker import MarkerTracker, TrackerConfig


def add_arguments(parser) -> None:
    parser.add_argument('images', nargs='+', metavar='IMAGE', help='image files (any format OpenCV reads)')
    parser.add_argument('--dictionary', required=True,
                        help='OpenCV dictionary name (DICT_4X4_50 ... DICT_APRILTAG_36h11) or a custom dictionary YAML')
    parser.add_argument('--backend', choices=BACKENDS, default='aruco', help='detector (default: aruco)')
    parser.add_argument('--camera', help='ROS calibration YAML of the camera: adds each marker\'s pose')
    parser.add_argument('--size', type=number(0, low_open=True),
                        help='marker side (black border) in metres, with --camera')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def run(args) -> int:
    if (args.camera is None) != (args.size is None):
        raise ArTrackingError('--camera and --size go together: a pose needs both the camera and the marker size')
    camera = load_camera_yaml(args.camera) if args.camera else None
    config = TrackerConfig(dictionary=args.dictionary, backend=args.backend, default_size_m=args.size or 1.0,
                           flow_max_frames=0)
    tracker = MarkerTracker(config)
    report = []
    for path in tqdm(args.images, desc='detect-markers', unit='image', disable=len(args.images) < 2):
        if not Path(path).is_file():
            raise ArTrackingError(f'{path}: no such file')
        image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ArTrackingError(f'{path}: not an image OpenCV can read')
        report.append({'path': path, 'detections': detect_one(tracker, image, camera, Path(path).name)})
    if args.json:
        print_json({'images': report})
    else:
        for entry in report:
            print(f'{entry["path"]}: {len(entry["detections"])} marker(s)')
            for d in entry['detections']:
                where = ' '.join(f'({x:.2f},{y:.2f})' for x, y in d['corners'])
                pose = d.get('pose')
                at = '' if pose is None else ' at ({:.3f}, {:.3f}, {:.3f}) m'.format(
                    *(row[3] for row in pose['T_camera_marker'][:3]))
                print(f'  id {d["id"]}: {where}{at}')
    return 0


def detect_one(tracker: MarkerTracker, image, camera, name: str) -> list[dict]:
    if camera is None:
        _, detections = tracker.detect(image)
        return [_detection_json(d) for d in detections]
    if (camera.width, camera.height) != (image.shape[1], image.shape[0]):
        raise ArTrackingError(f'{name}: image is {image.shape[1]}x{image.shape[0]} but the camera is '
                              f'{camera.width}x{camera.height}')
    pinhole = tracker.pinhole_for(camera)
    gray, detections = tracker.detect(image, pinhole)
    out = []
    for d in detections:
        # One detection at a time: the tracker keeps one target per id, which would give markers sharing an id
        # (a sheet of one tag printed many times) one pose; and the images are not a sequence.
        tracker.reset()
        entry = _detection_json(d)
        for target in tracker.process_detections(gray, [d], pinhole, 0).targets:
            entry['pose'] = {'T_camera_marker': target.T_camera_target.tolist(),
                             'covariance': target.covariance.tolist()}
        out.append(entry)
    return out


def _detection_json(d) -> dict:
    return {'id': d.marker_id, 'corners': d.corners_px.tolist(), 'margin': d.margin}
