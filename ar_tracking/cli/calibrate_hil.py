"""`ar-tracking calibrate hil`: the HIL facility's forward/inverse polynomial distortion models from dots."""
import csv

import numpy as np

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.hil import evaluate, fit_hil, plot_cdf
from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.cli.main import output_file, png_path

COLUMNS = ('screen_u', 'screen_v', 'camera_u', 'camera_v')


def add_arguments(parser):
    parser.add_argument('--pairs', required=True,
                        help=f'CSV of observed calibration dots with a header naming {",".join(COLUMNS)} (px)')
    parser.add_argument('--camera', required=True, help='facility camera intrinsics, ROS calibration YAML')
    parser.add_argument('--screen', required=True,
                        help='screen intrinsics through the collimator (focal length in screen pixels), ROS YAML')
    parser.add_argument('--degree', type=int, default=3, help='total polynomial degree (default %(default)s)')
    parser.add_argument('--test-pairs', help='unseen dots (same CSV format) to report the error on')
    parser.add_argument('--plot', type=png_path, metavar='PNG',
                        help='PNG of the angular-error CDF against the camera and screen IFoV')
    parser.add_argument('--out', type=output_file, required=True, help='HIL model YAML to write (read by camera_capture)')
    parser.add_argument('--json', action='store_true', help='print the report as one JSON document')


def read_pairs(path):
    """(screen_px, camera_px) from a CSV with a header; other columns (e.g. pattern) are ignored."""
    try:
        with open(path, newline='') as handle:
            reader = csv.DictReader(handle)
            header, rows = reader.fieldnames or [], list(reader)
    except UnicodeDecodeError:
        raise CalibrationError(f'{path}: not a text file, so not CSV with columns {",".join(COLUMNS)}') from None
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise CalibrationError(f'{path}: missing column(s) {",".join(missing)} (header: {header})')
    try:
        values = np.array([[float(row[c]) for c in COLUMNS] for row in rows], dtype=float).reshape(-1, 4)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f'{path}: non-numeric dot coordinates ({exc})') from exc
    if not np.all(np.isfinite(values)):
        raise CalibrationError(f'{path}: dot coordinates must be finite numbers (no nan or inf)')
    return values[:, :2], values[:, 2:]


def run(args) -> int:
    camera = load_camera_yaml(args.camera)
    screen = load_camera_yaml(args.screen)
    screen_px, camera_px = read_pairs(args.pairs)
    # Every input is read before anything is written: a bad test set must leave no model behind.
    test_pairs = read_pairs(args.test_pairs) if args.test_pairs else None
    model = fit_hil(camera, screen, screen_px, camera_px, args.degree)
    reports = {'fit': evaluate(model, screen_px, camera_px)}
    if test_pairs is not None:
        reports['test'] = evaluate(model, *test_pairs)
    if args.plot:
        plot_cdf(reports, args.plot)
    model.save(args.out)
    document = {'degree': args.degree, **{name: r.to_json() for name, r in reports.items()}}
    if args.json:
        from ar_tracking.cli.main import print_json
        print_json(document)
    else:
        for name, r in reports.items():
            j = r.to_json()
            print(f'{name}: {r.dots} dots, pixel error mean {np.round(r.pixel_error_mean_px, 4).tolist()} px, '
                  f'sd {np.round(np.sqrt(np.diag(r.pixel_error_cov_px2)), 4).tolist()} px; angular error mean '
                  f'{j["angular_error_arcsec"]["mean"]:.2f}" p99 {j["angular_error_arcsec"]["p99"]:.2f}"; '
                  f'{j["below_screen_ifov"]:.1%} below screen IFoV {r.screen_ifov_arcsec:.1f}", '
                  f'{j["below_camera_ifov"]:.1%} below camera IFoV {r.camera_ifov_arcsec:.1f}"')
        print(f'wrote {args.out}')
    return 0
