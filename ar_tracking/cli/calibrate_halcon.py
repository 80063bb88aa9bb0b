"""`ar-tracking calibrate import-halcon`: HALCON division-model parameters to a ROS camera YAML."""
from ar_tracking.calibration.halcon import HalconDivision, fit_plumb_bob
from ar_tracking.camera.model import save_camera_yaml
from ar_tracking.cli.main import output_file, print_json


def add_arguments(parser):
    parser.add_argument('--focus', type=float, required=True, help='Focus, metres')
    parser.add_argument('--kappa', type=float, required=True, help='Kappa, 1/m^2 (division model)')
    parser.add_argument('--sx', type=float, required=True, help='Sx, cell width in metres')
    parser.add_argument('--sy', type=float, required=True, help='Sy, cell height in metres')
    parser.add_argument('--cx', type=float, required=True, help='Cx, principal point column, px')
    parser.add_argument('--cy', type=float, required=True, help='Cy, principal point row, px')
    parser.add_argument('--width', type=int, required=True, help='ImageWidth, px')
    parser.add_argument('--height', type=int, required=True, help='ImageHeight, px')
    parser.add_argument('--camera-name', default='camera')
    parser.add_argument('--out', type=output_file, required=True, help='ROS calibration YAML to write')
    parser.add_argument('--json', action='store_true', help='print the result as one JSON document')


def run(args) -> int:
    division = HalconDivision(args.focus, args.kappa, args.sx, args.sy, args.cx, args.cy, args.width, args.height)
    fit = fit_plumb_bob(division, args.camera_name)
    save_camera_yaml(fit.model, args.out)
    document = {'camera_matrix': fit.model.K.tolist(), 'distortion': fit.model.D.tolist(),
                'distortion_model': fit.model.distortion_model, 'max_residual_px': fit.max_residual_px,
                'rms_residual_px': fit.rms_residual_px, 'samples': fit.samples}
    if args.json:
        print_json(document)
    else:
        K = fit.model.K
        print(f'fx {K[0, 0]:.4f}  fy {K[1, 1]:.4f}  cx {K[0, 2]:.4f}  cy {K[1, 2]:.4f}\n'
              f'D {fit.model.D.tolist()}\nworst residual {fit.max_residual_px:.4f} px over {fit.samples} pixels '
              f'(RMS {fit.rms_residual_px:.5f} px)\nwrote {args.out}')
    return 0
