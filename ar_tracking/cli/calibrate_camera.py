"""`ar-tracking calibrate camera`: Zhang's method on chessboard, ChArUco or circle-grid views."""
import glob
import sys
from pathlib import Path

import cv2
from tqdm import tqdm

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.patterns import PATTERNS, BoardSpec, detect
from ar_tracking.calibration.zhang import calibrate, select_views
from ar_tracking.camera.model import save_camera_yaml
from ar_tracking.cli.main import number, output_file, png_path


def add_arguments(parser):
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--images', help='glob of image files (quote it)')
    source.add_argument('--bag', help='rosbag2 bag holding the views')
    parser.add_argument('--topic', default='/camera/image_raw', help='image topic in --bag (default %(default)s)')
    parser.add_argument('--pattern', choices=PATTERNS, required=True)
    parser.add_argument('--cols', type=number(1, integer=True), required=True,
                        help='inner corners (chessboard), circles (circles) or squares (charuco) across')
    parser.add_argument('--rows', type=number(1, integer=True), required=True, help='the same, down')
    parser.add_argument('--square', type=number(0, low_open=True), required=True, help='square side or circle spacing, metres')
    parser.add_argument('--marker', type=number(0, low_open=True), help='ChArUco marker side, metres')
    parser.add_argument('--dictionary', default='DICT_5X5_100', help='ChArUco ArUco dictionary (default %(default)s)')
    parser.add_argument('--fix-aspect-ratio', action='store_true', help='estimate one focal length (fx = fy)')
    parser.add_argument('--max-blur', type=number(0, low_open=True), default=5.0,
                        help='reject views whose edge width exceeds this many px (default %(default)s)')
    parser.add_argument('--camera-name', default='camera')
    parser.add_argument('--plot', type=png_path, metavar='PNG',
                        help='PNG of the features used (coverage) and the per-view RMS')
    parser.add_argument('--out', type=output_file, required=True, help='ROS calibration YAML to write')
    parser.add_argument('--json', action='store_true', help='print the report as one JSON document')


def _image_views(pattern: str):
    """(count, iterator of (name, image)) over the files a glob matches."""
    files = sorted(glob.glob(pattern))
    if not files:
        raise CalibrationError(f'--images {pattern!r} matches no file')

    def views():
        for path in files:
            image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
            if image is None:
                raise CalibrationError(f'{path}: not an image OpenCV can read')
            yield path, image
    return len(files), views()


def _bag_views(path: str, topic: str):
    from ar_tracking.bag import open_bag
    from msg_adapters.image import compressed_to_bgr, image_to_bgr

    converters = {'sensor_msgs/msg/Image': image_to_bgr, 'sensor_msgs/msg/CompressedImage': compressed_to_bgr}
    reader = open_bag(path)
    info = reader.topic(topic)
    if info.msgtype not in converters:
        reader.close()
        raise CalibrationError(f'{path}: topic {topic} holds {info.msgtype}, not Image or CompressedImage')

    def views():
        with reader:
            for k, record in enumerate(reader.messages(topics=[topic])):
                yield f'{topic}#{k}', converters[info.msgtype](record.message)
    return info.count, views()


def run(args) -> int:
    board = BoardSpec(args.pattern, args.cols, args.rows, args.square, args.marker, args.dictionary)
    count, views = _image_views(args.images) if args.images else _bag_views(args.bag, args.topic)
    detections, not_found, image_size = [], [], None
    for name, image in tqdm(views, total=count, desc='detecting', unit='view', file=sys.stderr):
        size = (image.shape[1], image.shape[0])
        if image_size is None:
            image_size = size
        elif size != image_size:
            raise CalibrationError(f'{name}: image size {size[0]}x{size[1]} differs from the first view '
                                   f'{image_size[0]}x{image_size[1]}')
        detection = detect(image, board, name)
        if detection is None:
            not_found.append((name, f'{args.pattern} {args.cols}x{args.rows} not found'))
        else:
            detections.append(detection)
    if not detections:
        raise CalibrationError(f'{args.pattern} {args.cols}x{args.rows} found in none of {len(not_found)} view(s)')
    selection = select_views(detections, image_size, max_blur_px=args.max_blur)
    selection.rejected = not_found + selection.rejected
    report = calibrate(selection, image_size, args.fix_aspect_ratio, args.camera_name)
    save_camera_yaml(report.model, args.out)
    if args.plot:
        plot_report(report, detections, args.plot)
    if args.json:
        from ar_tracking.cli.main import print_json
        print_json(report.to_json())
    else:
        K = report.model.K
        print(f'RMS {report.rms_px:.4f} px over {len(report.views_used)} views '
              f'({len(report.views_rejected)} rejected), coverage {report.coverage:.0%}\n'
              f'fx {K[0, 0]:.3f} +- {report.std_dev["fx"]:.3f}  fy {K[1, 1]:.3f} +- {report.std_dev["fy"]:.3f}  '
              f'cx {K[0, 2]:.3f}  cy {K[1, 2]:.3f}\nD {report.model.D.round(6).tolist()}\nwrote {args.out}')
        for name, reason in report.views_rejected:
            print(f'rejected {name}: {reason}')
    return 0


def plot_report(report, detections, path) -> None:
    """Left: every feature of the used views over the image frame. Right: RMS per view, rejected ones marked."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    used = set(report.views_used)
    fig, (ax_cover, ax_rms) = plt.subplots(1, 2, figsize=(11, 4))
    for det in detections:
        if det.name in used:
            ax_cover.plot(det.image_points[:, 0], det.image_points[:, 1], '.', ms=3)
    ax_cover.set_xlim(0, report.model.width)
    ax_cover.set_ylim(report.model.height, 0)
    ax_cover.set_aspect('equal')
    ax_cover.set_title(f'features of {len(used)} views, coverage {report.coverage:.0%}')
    names = [Path(n).name for n in report.per_view_rms_px]
    ax_rms.bar(range(len(names)), list(report.per_view_rms_px.values()))
    ax_rms.axhline(report.rms_px, color='k', ls='--', label=f'overall RMS {report.rms_px:.3f} px')
    ax_rms.set_xticks(range(len(names)), names, rotation=60, fontsize=7)
    ax_rms.set_ylabel('view RMS (px)')
    rejected = '; '.join(f'{Path(n).name}: {r.split(":")[0]}' for n, r in report.views_rejected)
    ax_rms.set_title(f'rejected: {rejected}' if rejected else 'no view rejected', fontsize=8)
    ax_rms.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
