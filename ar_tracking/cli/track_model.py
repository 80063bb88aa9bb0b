"""`ar-tracking track-model`: track CAD models or planar templates through images or a bag, offline."""
import glob
import sys
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.errors import ArTrackingError


def add_arguments(parser) -> None:
    from ar_tracking.markerless.detect import DETECT_MAX_FALSE_ALARM, DETECT_MIN_SCORE
    from ar_tracking.markerless.tracker import MAX_FALSE_ALARM, MIN_SCORE, TURN_CHECK_EVERY_N_FRAMES

    parser.add_argument('--model', action='append', required=True, metavar='FILE',
                        help='model file (STL, OBJ, PLY, OFF, DXF, .cao, or an image = planar template); repeatable')
    parser.add_argument('--name', action='append', default=[], help='one name per --model (default: file stem)')
    parser.add_argument('--units', default='m', help='unit of the CAD coordinates (m, cm, mm, in, ft)')
    parser.add_argument('--scale', type=float, default=1.0, help='extra scale of the CAD coordinates')
    parser.add_argument('--template-width-m', type=float, default=0.0, help='physical width of a planar template')
    parser.add_argument('--camera', required=True, help='camera calibration YAML (ROS format)')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--images', help='glob of image files, tracked in sorted order')
    source.add_argument('--bag', help='rosbag2 bag (folder or .db3/.mcap)')
    parser.add_argument('--topic', default='/camera/image_raw', help='image topic in the bag (Image or CompressedImage)')
    parser.add_argument('--init-pose', default='auto', metavar='FILE|auto',
                        help='4x4 row-major T_camera_model for the first frame (one per --model, 16 numbers each), '
                             'or auto: detection over the pose range')
    parser.add_argument('--min-score', type=float, default=MIN_SCORE,
                        help='score under which an object is re-detected (default %(default)g)')
    parser.add_argument('--detect-min-score', type=float, default=DETECT_MIN_SCORE,
                        help='score a detection must reach to be believed (no prior backs it; default %(default)g)')
    parser.add_argument('--max-false-alarm', type=float, default=MAX_FALSE_ALARM,
                        help='largest chance probability of a tracked pose\'s edge matches (default %(default)g)')
    parser.add_argument('--detect-max-false-alarm', type=float, default=DETECT_MAX_FALSE_ALARM,
                        help='the same for a detection (default %(default)g)')
    parser.add_argument('--turn-check-every-n-frames', type=int, default=TURN_CHECK_EVERY_N_FRAMES,
                        help='try a tracked pose turned about the line of sight once in this many frames '
                             '(default %(default)d, 0: never)')
    parser.add_argument('--detect-effort', choices=('fast', 'thorough'), default='fast',
                        help='detection effort: fast, or thorough (2-3x slower, finds more near the camera)')
    parser.add_argument('--distance-m', type=float, nargs=2, default=(0.8, 2.5), help='detection distance range')
    parser.add_argument('--reference-rpy-deg', type=float, nargs=3, default=(0.0, 0.0, 0.0),
                        help='detection: model orientation at the range centre')
    parser.add_argument('--cache-dir', default=None, help='folder for trained views (reused across runs)')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def read_init_poses(path, count: int) -> list:
    try:
        values = np.array(Path(path).read_text().split(), dtype=float)
    except OSError as exc:
        raise ArTrackingError(f'{path}: cannot read the initial pose ({exc.strerror})') from exc
    except ValueError as exc:
        raise ArTrackingError(f'{path}: the initial pose must be whitespace-separated numbers') from exc
    if values.size not in (16, 16 * count):
        raise ArTrackingError(f'{path}: expected 16 numbers (a 4x4 T_camera_model) per model, got {values.size}')
    poses = values.reshape(-1, 4, 4)
    if not np.allclose(poses[:, 3], [0, 0, 0, 1]):
        raise ArTrackingError(f'{path}: the last row of a 4x4 pose must be 0 0 0 1')
    return [poses[min(k, len(poses) - 1)] for k in range(count)]


def _frames(args):
    """(label, grey image) pairs from the images or the bag."""
    if args.images:
        paths = sorted(glob.glob(args.images))
        if not paths:
            raise ArTrackingError(f'--images {args.images!r} matches no file')
        for path in paths:
            image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
            if image is None:
                raise ArTrackingError(f'{path}: not a readable image')
            yield path, image
        return
    from ar_tracking.bag import open_bag
    from msg_adapters.image import compressed_to_bgr, image_to_bgr
    from msg_adapters.time import header_fields
    bag = open_bag(args.bag)
    names = {t.name: t.msgtype for t in bag.topics}
    if args.topic not in names:
        raise ArTrackingError(f'{args.bag}: no topic {args.topic!r} (topics: {", ".join(sorted(names))})')
    convert = compressed_to_bgr if names[args.topic].endswith('CompressedImage') else image_to_bgr
    for record in bag.messages([args.topic]):
        image = convert(record.message)
        stamp_ns, _ = header_fields(record.message)
        yield stamp_ns, cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def run(args) -> int:
    from tqdm import tqdm

    from ar_tracking.camera.model import load_camera_yaml
    from ar_tracking.markerless.detect import Detector, PoseRange, train
    from ar_tracking.markerless.model import load_model
    from ar_tracking.markerless.tracker import MultiTracker, ObjectTracker

    camera = load_camera_yaml(args.camera).validate()
    if args.name and len(args.name) != len(args.model):
        raise ArTrackingError(f'{len(args.name)} --name for {len(args.model)} --model')
    names = args.name or [None] * len(args.model)
    models = [load_model(path, units=args.units, scale=args.scale, name=name, template_width_m=args.template_width_m)
              for path, name in zip(args.model, names)]
    pose_range = PoseRange(distance_m=tuple(args.distance_m), reference_rpy_deg=tuple(args.reference_rpy_deg))
    trackers = []
    for model in models:
        shape = train(model, camera, pose_range, args.cache_dir)
        detector = Detector(model, camera, shape, args.detect_min_score, effort=args.detect_effort,
                            max_false_alarm=args.detect_max_false_alarm)
        trackers.append(ObjectTracker(model, camera, detector, args.min_score, max_false_alarm=args.max_false_alarm,
                                      turn_check_every_n_frames=args.turn_check_every_n_frames))
    if args.init_pose != 'auto':
        for tracker, T in zip(trackers, read_init_poses(args.init_pose, len(trackers))):
            tracker.init_pose(T)
    multi = MultiTracker(trackers)
    frames = []
    for index, (label, gray) in enumerate(tqdm(_frames(args), desc='tracking', unit='frame', file=sys.stderr)):
        if gray.shape != (camera.height, camera.width):
            raise ArTrackingError(f'frame {label}: {gray.shape[1]}x{gray.shape[0]} does not match the camera '
                                  f'{camera.width}x{camera.height}')
        objects = []
        for state in multi.update(gray):
            objects.append({
                'name': state.name, 'score': round(float(state.score), 6), 'state': state.state,
                'T_camera_model': None if state.T_camera_model is None else state.T_camera_model.tolist(),
                'reference_point_camera': None if state.reference_point_camera is None
                else state.reference_point_camera.tolist()})
        frames.append({'index': index, 'path_or_stamp': label, 'objects': objects})
    if args.json:
        from ar_tracking.cli.main import print_json
        print_json({'frames': frames})
    else:
        for frame in frames:
            text = ', '.join(f'{o["name"]} {o["state"]} {o["score"]:.3f}' for o in frame['objects'])
            print(f'{frame["index"]} {frame["path_or_stamp"]}: {text}')
    return 0
