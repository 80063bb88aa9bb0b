"""`ar-tracking calibrate extrinsic BAG`: the camera pose in the mocap frame from views of a tracked board.

Board corners are detected in every image (``ar_tracking.calibration.patterns``), the board
body's mocap pose is interpolated at each image stamp, and ``calibrate_mocap_extrinsic``
solves T_camera_mocap and T_body_board over all views.
"""
import sys

import numpy as np
from tqdm import tqdm

from ar_tracking.bag import open_bag
from ar_tracking.calibration.patterns import PATTERNS, BoardSpec, detect
from ar_tracking.cli.main import number, print_json
from ar_tracking.evaluation.bag_trajectory import read_bag_trajectory
from ar_tracking.evaluation.extrinsic import BoardView, ExtrinsicError, calibrate_mocap_extrinsic
from ar_tracking.evaluation.interpolate import interpolate_at
from ar_tracking.geometry import invert_transform, make_transform, matrix_from_rpy, rpy_from_matrix
from msg_adapters.camera_info import camera_info_to_model
from msg_adapters.image import compressed_to_bgr, image_to_bgr
from msg_adapters.time import header_fields

IMAGE_READERS = {'sensor_msgs/msg/Image': image_to_bgr, 'sensor_msgs/msg/CompressedImage': compressed_to_bgr}


def add_arguments(parser) -> None:
    parser.add_argument('bag')
    parser.add_argument('--image-topic', default='/camera/image_raw',
                        help='Image or CompressedImage topic (default %(default)s)')
    parser.add_argument('--camera-info-topic', default='/camera/camera_info',
                        help='CameraInfo topic giving the intrinsics (default %(default)s)')
    parser.add_argument('--board-topic', required=True, help="pose topic of the board's mocap body")
    parser.add_argument('--pattern', choices=PATTERNS, default='chessboard')
    parser.add_argument('--cols', type=number(1, integer=True), required=True, help='inner corners (chessboard) / squares (charuco) across')
    parser.add_argument('--rows', type=number(1, integer=True), required=True, help='the same, down')
    parser.add_argument('--square', type=number(0, low_open=True), required=True, help='square side, metres')
    parser.add_argument('--marker', type=number(0, low_open=True), help='ChArUco marker side, metres')
    parser.add_argument('--dictionary', default='DICT_5X5_100')
    parser.add_argument('--max-gap', type=number(0, low_open=True), default=0.05,
                        help='largest mocap gap (s) an image stamp may be interpolated across (default %(default)s)')
    parser.add_argument('--initial', type=number(), nargs=6, metavar=('X', 'Y', 'Z', 'ROLL', 'PITCH', 'YAW'),
                        help='rough camera pose in the mocap frame (m, degrees) to start from, board at the '
                             'body origin; default: the closed-form hand-eye start')
    parser.add_argument('--json', action='store_true', help='print the report as one JSON document')


def _camera_model(bag, topic):
    if topic in {t.name for t in bag.topics}:
        for record in bag.messages(topics=[topic]):
            return camera_info_to_model(record.message)
    raise ExtrinsicError(f'{bag.path}: no CameraInfo on {topic!r} (topics: {", ".join(t.name for t in bag.topics)})')


def _detections(bag, topic, board):
    types = {t.name: t for t in bag.topics}
    if topic not in types:
        raise ExtrinsicError(f'{bag.path}: no image topic {topic!r}')
    read = IMAGE_READERS.get(types[topic].msgtype)
    if read is None:
        raise ExtrinsicError(f'{bag.path}: {topic!r} is {types[topic].msgtype}, not Image or CompressedImage')
    stamps, corners = [], []
    for record in tqdm(bag.messages(topics=[topic]), total=types[topic].count, desc='board corners',
                       unit='frame', file=sys.stderr):
        found = detect(read(record.message), board)
        if found is not None and len(found.image_points) == len(board.object_points()):
            stamps.append(header_fields(record.message)[0])
            corners.append(found.image_points)
    return np.array(stamps, dtype=np.int64), corners, types[topic].count


def _pose_json(T) -> dict:
    return {'position_m': T[:3, 3].tolist(), 'rpy_deg': np.degrees(rpy_from_matrix(T[:3, :3])).tolist()}


def run(args) -> int:
    board = BoardSpec(args.pattern, args.cols, args.rows, args.square, args.marker, args.dictionary)
    bag = open_bag(args.bag)
    camera = _camera_model(bag, args.camera_info_topic)
    body = read_bag_trajectory(args.bag, args.board_topic)
    stamps, corners, frames = _detections(bag, args.image_topic, board)
    if len(stamps) == 0:
        raise ExtrinsicError(f'{args.bag}: the {args.cols}x{args.rows} {args.pattern} was not found in any of '
                             f'the {frames} frames of {args.image_topic}')
    poses, covered = interpolate_at(body, stamps, int(args.max_gap * 1e9))
    views = [BoardView(int(s), c, M) for s, c, M in
             zip(stamps[covered], [c for c, k in zip(corners, covered) if k], poses.matrices())]
    initial = None
    if args.initial is not None:
        T_mocap_camera = make_transform(matrix_from_rpy(*np.radians(args.initial[3:])), args.initial[:3])
        initial = (invert_transform(T_mocap_camera), np.eye(4))
    result = calibrate_mocap_extrinsic(camera, board.object_points(), views, initial=initial,
                                       body=f'mocap body {args.board_topic}')
    document = result.to_json()
    document.update({
        'T_mocap_camera': _pose_json(invert_transform(result.T_camera_mocap)),
        'board_in_body': _pose_json(result.T_body_board),
        'frames': frames, 'board_found': int(len(stamps)), 'no_mocap': int((~covered).sum()),
        'start': 'initial' if initial is not None else 'hand-eye'})
    if args.json:
        print_json(document)
    else:
        cam = document['T_mocap_camera']
        print(f'camera in mocap: position {np.round(cam["position_m"], 4).tolist()} m, '
              f'rpy {np.round(cam["rpy_deg"], 3).tolist()} deg')
        print(f'mean corner error {result.mean_error_before_px:.2f} px ({document["start"]} start) -> '
              f'{result.mean_error_after_px:.3f} px over {result.views} views '
              f'({frames} frames, board in {len(stamps)}, {document["no_mocap"]} without mocap)')
    return 0
