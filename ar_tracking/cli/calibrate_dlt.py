"""`ar-tracking calibrate dlt`: 11-parameter DLT from >= 6 non-coplanar 3D-2D points, decomposed."""
import csv
import sys

import numpy as np

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.dlt import calibrate_dlt
from ar_tracking.camera.model import CameraModel, save_camera_yaml
from ar_tracking.cli.main import number, output_file

COLUMNS = ('X', 'Y', 'Z', 'u', 'v')


def add_arguments(parser):
    parser.add_argument('--points', required=True, help='CSV with columns X,Y,Z,u,v (world units, px); header optional')
    parser.add_argument('--refine', action='store_true',
                        help='nonlinear refinement of all parameters plus radial distortion k1, k2')
    parser.add_argument('--width', type=number(1, integer=True), help='image width in px (default: 2 u0, rounded)')
    parser.add_argument('--height', type=number(1, integer=True), help='image height in px (default: 2 v0, rounded)')
    parser.add_argument('--camera-name', default='camera')
    parser.add_argument('--out', type=output_file, required=True, help='ROS calibration YAML to write')
    parser.add_argument('--json', action='store_true', help='print the result as one JSON document')


def read_points(path):
    """(N, 3) world points and (N, 2) pixels from the CSV; a first row that is not numbers is a header."""
    expected = ",".join(COLUMNS)
    try:
        with open(path, newline='') as handle:
            reader = csv.reader(handle)
            rows = [(reader.line_num, r) for r in reader if r and not r[0].lstrip().startswith('#')]
    except UnicodeDecodeError:
        raise CalibrationError(f'{path}: not a text file, so not CSV with columns {expected}') from None
    if rows and not _numbers(rows[0][1]):
        line, header = rows.pop(0)
        if len(header) != len(COLUMNS):
            raise CalibrationError(f'{path}: line {line}: the header has {len(header)} columns '
                                   f'({",".join(c.strip() for c in header)}), need the 5 columns {expected}')
    values = []
    for line, row in rows:
        # The line, so that one bad row among hundreds of surveyed points can be found.
        if len(row) != len(COLUMNS):
            raise CalibrationError(f'{path}: line {line}: {len(row)} columns, need the 5 columns {expected}')
        numbers = _numbers(row)
        if numbers is None or not np.all(np.isfinite(numbers)):
            raise CalibrationError(f'{path}: line {line}: {",".join(row)} is not 5 finite numbers {expected}')
        values.append(numbers)
    values = np.array(values, dtype=float).reshape(-1, len(COLUMNS))
    return values[:, :3], values[:, 3:]


def _numbers(row):
    try:
        return [float(c) for c in row]
    except ValueError:
        return None


def run(args) -> int:
    points_world, pixels = read_points(args.points)
    result = calibrate_dlt(points_world, pixels, refine=args.refine)
    K = result.K
    width = args.width or int(round(2 * K[0, 2]))
    height = args.height or int(round(2 * K[1, 2]))
    if not (args.width and args.height):
        print(f'image size not given: writing {width}x{height} (twice the principal point)', file=sys.stderr)
    save_camera_yaml(CameraModel(width=width, height=height, K=K, D=result.D, camera_name=args.camera_name), args.out)
    document = {**result.intrinsics, 'camera_matrix': K.tolist(), 'R': result.R.tolist(), 't': result.t.tolist(),
                'distortion': result.D.tolist(), 'M': result.M.tolist(), 'refined': bool(args.refine),
                'points': int(points_world.shape[0]),
                'residual_px': result.residual_rms_px, 'residual_max_px': result.residual_max_px}
    if args.json:
        from ar_tracking.cli.main import print_json
        print_json(document)
    else:
        i = result.intrinsics
        print(f'alpha_u {i["alpha_u"]:.4f}  alpha_v {i["alpha_v"]:.4f}  u0 {i["u0"]:.4f}  v0 {i["v0"]:.4f}  '
              f'skew {i["skew"]:.4g}\nt {np.round(result.t, 6).tolist()}\n'
              f'residual RMS {result.residual_rms_px:.4f} px, max {result.residual_max_px:.4f} px\nwrote {args.out}')
    return 0
