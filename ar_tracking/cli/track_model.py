"""`ar-tracking track-model`: track CAD models or planar templates through images or a bag, offline."""
import glob
import sys
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.cli.main import number
from ar_tracking.errors import ArTrackingError
from ar_tracking.geometry.transforms import rotation_defect

# How far R^T R of an initial pose may be from the identity. A 4x4 printed with 6 significant digits
# rounds each entry by up to 5e-7, which moves R^T R by up to about 3e-6; a rotation block that is not
# one (a scale, a shear, a transposed or mistyped entry) is off by orders more. The tracker refines from
# the pose as given, so a looser one would start it from a distorted model.
INIT_ROTATION_TOLERANCE = 1e-4


def add_arguments(parser) -> None:
    from ar_tracking.markerless.detect import DETECT_MAX_FALSE_ALARM, DETECT_MIN_SCORE, PoseRange
    from ar_tracking.markerless.tracker import MAX_FALSE_ALARM, MIN_SCORE, TURN_CHECK_EVERY_N_FRAMES

    fraction, probability = number(0, 1), number(0, 1, low_open=True)
    defaults = PoseRange()
    parser.add_argument('--model', action='append', required=True, metavar='FILE',
                        help='model file (STL, OBJ, PLY, OFF, DXF, .cao, or an image = planar template); repeatable')
    parser.add_argument('--name', action='append', default=[], help='one name per --model (default: file stem)')
    parser.add_argument('--units', help='unit of the CAD coordinates: m, cm, mm, in, ft (required for a CAD model)')
    parser.add_argument('--scale', type=number(0, 1e6, low_open=True), default=1.0,
                        help='extra scale of the CAD coordinates')
    parser.add_argument('--template-width-m', type=float, default=0.0, help='physical width of a planar template')
    parser.add_argument('--camera', required=True, help='camera calibration YAML (ROS format)')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--images', help='glob of image files, tracked in sorted order')
    source.add_argument('--bag', help='rosbag2 bag (folder or .db3/.mcap)')
    parser.add_argument('--topic', default='/camera/image_raw', help='image topic in the bag (Image or CompressedImage)')
    parser.add_argument('--init-pose', default='auto', metavar='FILE|auto',
                        help='4x4 row-major T_camera_model for the first frame (16 numbers: the same pose for every '
                             '--model, or 16 per --model), or auto: detection over the pose range on every frame '
                             'where an object is not tracked')
    parser.add_argument('--min-score', type=fraction, default=MIN_SCORE,
                        help='score under which an object is re-detected (default %(default)g)')
    parser.add_argument('--detect-min-score', type=fraction, default=DETECT_MIN_SCORE,
                        help='score a detection must reach to be believed (no prior backs it; default %(default)g)')
    parser.add_argument('--max-false-alarm', type=probability, default=MAX_FALSE_ALARM,
                        help='largest chance probability of a tracked pose\'s edge matches (default %(default)g)')
    parser.add_argument('--detect-max-false-alarm', type=probability, default=DETECT_MAX_FALSE_ALARM,
                        help='the same for a detection (default %(default)g)')
    parser.add_argument('--turn-check-every-n-frames', type=number(0, integer=True), default=TURN_CHECK_EVERY_N_FRAMES,
                        help='try a tracked pose turned about the line of sight once in this many frames '
                             '(default %(default)d, 0: never)')
    parser.add_argument('--detect-effort', choices=('fast', 'thorough'), default='fast',
                        help='detection effort: fast, or thorough (twice the matches at every stage, about 1.6x '
                             'the time, finds more)')
    range_help = 'detection pose range (the node\'s parameter of that name): %s, default %s'
    parser.add_argument('--longitude-deg', type=float, nargs=2, metavar=('LO', 'HI'), default=defaults.longitude_deg,
                        help=range_help % ('turn about the camera\'s y axis, deg', '%(default)s'))
    parser.add_argument('--latitude-deg', type=float, nargs=2, metavar=('LO', 'HI'), default=defaults.latitude_deg,
                        help=range_help % ('turn about the camera\'s x axis, deg', '%(default)s'))
    parser.add_argument('--roll-deg', type=float, nargs=2, metavar=('LO', 'HI'), default=defaults.roll_deg,
                        help=range_help % ('turn about the optical axis, deg', '%(default)s'))
    parser.add_argument('--distance-m', type=float, nargs=2, metavar=('LO', 'HI'), default=defaults.distance_m,
                        help=range_help % ('depth of the reference point, m', '%(default)s'))
    parser.add_argument('--view-step-deg', type=float, default=defaults.view_step_deg,
                        help=range_help % ('step of the trained views, deg', '%(default)s'))
    parser.add_argument('--reference-rpy-deg', type=float, nargs=3, metavar=('R', 'P', 'Y'),
                        default=defaults.reference_rpy_deg,
                        help='detection: the model\'s orientation in the camera at the centre of the range '
                             '(roll pitch yaw, deg; every --model). 0 0 0 puts the model\'s axes along the '
                             'camera\'s, which then sees its -z side; a camera looking down on a model drawn z up, '
                             'or facing a planar template, needs 180 0 0')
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
    if not np.all(np.isfinite(values)):
        raise ArTrackingError(f'{path}: the initial pose must be finite numbers (no nan or inf)')
    poses = values.reshape(-1, 4, 4)
    if not np.allclose(poses[:, 3], [0, 0, 0, 1]):
        raise ArTrackingError(f'{path}: the last row of a 4x4 pose must be 0 0 0 1')
    for k, R in enumerate(poses[:, :3, :3]):
        gram_error, det = rotation_defect(R)
        if gram_error > INIT_ROTATION_TOLERANCE or det <= 0:
            which = f'pose {k + 1}: ' if len(poses) > 1 else ''
            raise ArTrackingError(f'{path}: {which}the rotation block (upper-left 3x3) is not a rotation: it must be '
                                  f'orthonormal with det +1, R^T R is off the identity by {gram_error:.3g} '
                                  f'(at most {INIT_ROTATION_TOLERANCE:g}), det {det:.6g}')
    return [poses[min(k, len(poses) - 1)] for k in range(count)]


_IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')


def _open_frames(args):
    """(label, grey image) pairs from the images or the bag, and their number; the source is checked before
    anything is read, so that a wrong glob, bag or topic is reported before the training."""
    if args.images:
        paths = sorted(glob.glob(args.images))
        if not paths:
            raise ArTrackingError(f'--images {args.images!r} matches no file')
        return _image_frames(paths), len(paths)
    from ar_tracking.bag import open_bag
    bag = open_bag(args.bag)
    names = {t.name: t.msgtype for t in bag.topics}
    if args.topic not in names:
        raise ArTrackingError(f'{args.bag}: no topic {args.topic!r} (topics: {", ".join(sorted(names))})')
    if names[args.topic] not in _IMAGE_TYPES:
        raise ArTrackingError(f'{args.bag}: topic {args.topic!r} holds {names[args.topic]}, not an image')
    return _bag_frames(bag, args.topic, names[args.topic]), bag.topic(args.topic).count


def _image_frames(paths):
    for path in paths:
        image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ArTrackingError(f'{path}: not a readable image')
        yield path, image


def _bag_frames(bag, topic: str, msgtype: str):
    from msg_adapters.image import compressed_to_bgr, image_to_bgr
    from msg_adapters.time import header_fields
    convert = compressed_to_bgr if msgtype.endswith('CompressedImage') else image_to_bgr
    for record in bag.messages([topic]):
        image = convert(record.message)
        stamp_ns, _ = header_fields(record.message)
        yield stamp_ns, cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def run(args) -> int:
    from tqdm import tqdm

    from ar_tracking.camera.model import CameraModelError, load_camera_yaml
    from ar_tracking.markerless.detect import Detector, PoseRange, train
    from ar_tracking.markerless.model import load_model
    from ar_tracking.markerless.tracker import MultiTracker, ObjectTracker

    camera = load_camera_yaml(args.camera)
    try:
        camera.validate()
    except CameraModelError as exc:
        raise ArTrackingError(f'{args.camera}: {exc}') from exc
    if args.name and len(args.name) != len(args.model):
        raise ArTrackingError(f'{len(args.name)} --name for {len(args.model)} --model')
    names = args.name or [None] * len(args.model)
    models = [load_model(path, units=args.units, scale=args.scale, name=name, template_width_m=args.template_width_m)
              for path, name in zip(args.model, names)]
    pose_range = PoseRange(longitude_deg=tuple(args.longitude_deg), latitude_deg=tuple(args.latitude_deg),
                           roll_deg=tuple(args.roll_deg), distance_m=tuple(args.distance_m),
                           reference_rpy_deg=tuple(args.reference_rpy_deg), view_step_deg=args.view_step_deg).validate()
    init_poses = None if args.init_pose == 'auto' else read_init_poses(args.init_pose, len(models))
    source, frame_count = _open_frames(args)
    trackers = []
    for model in models:
        shape = train(model, camera, pose_range, args.cache_dir)
        detector = Detector(model, camera, shape, args.detect_min_score, effort=args.detect_effort,
                            max_false_alarm=args.detect_max_false_alarm)
        trackers.append(ObjectTracker(model, camera, detector, args.min_score, max_false_alarm=args.max_false_alarm,
                                      turn_check_every_n_frames=args.turn_check_every_n_frames))
    for tracker, T in zip(trackers, init_poses or ()):
        tracker.init_pose(T)
    multi = MultiTracker(trackers)
    frames = []
    progress = tqdm(source, total=frame_count, desc='tracking', unit='frame', file=sys.stderr)
    for index, (label, gray) in enumerate(progress):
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
