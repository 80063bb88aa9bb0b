"""`ar-tracking fuse-bag BAG --params FILE`: run the fusion filter over a bag (``fusion.bag_replay``) and report
the result."""
from ar_tracking.cli.main import png_path, print_json
from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.bag_replay import FuseResult, fuse_bag
from ar_tracking.fusion.params import load_params
from ar_tracking.geometry.transforms import matrix_to_quat_xyzw


def add_arguments(parser) -> None:
    parser.add_argument('bag', help='bag: rosbag2 folder, .db3/.mcap file or ROS 1 .bag')
    parser.add_argument('--params', required=True, help='ROS 2 params file with a "fusion:" section')
    parser.add_argument('--plot', type=png_path, metavar='PNG',
                        help='write the fused trajectory (and GPS, if any) here')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def _plot(result: FuseResult, path: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    _, p = result.positions()
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(p[:, 0], p[:, 1], label='fused')
    ax.plot(p[-1, 0], p[-1, 1], 'o', label='last')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_aspect('equal')
    ax.legend()
    ax.grid(True)
    fig.savefig(path, dpi=100, bbox_inches='tight')
    plt.close(fig)


def run(args) -> int:
    params = load_params(args.params)
    result = fuse_bag(args.bag, params)
    if not result.outputs:
        raise ArTrackingError(f'{args.bag}: no fused output (no usable {params["imu_topic"]!r} samples?)')
    last = result.outputs[-1]
    counts = result.counts
    document = {
        'final': {'stamp': last.stamp_ns * 1e-9, 'stamp_ns': int(last.stamp_ns),
                  'position': [round(float(x), 6) for x in last.T_world_output[:3, 3]],
                  'orientation_xyzw': [round(float(x), 9) for x in matrix_to_quat_xyzw(last.T_world_output[:3, :3])],
                  'source': last.source},
        'updates': {k: v for k, v in sorted(counts.items()) if not k.startswith('gated_')},
        'rejected': {**{k: v for k, v in sorted(counts.items()) if k.startswith('gated_')},
                     **{f'invalid_{k}': v for k, v in sorted(result.rejected.items())}},
        'rejected_reasons': result.errors,
        'outputs': len(result.outputs),
    }
    if args.plot:
        _plot(result, args.plot)
        document['plot'] = args.plot
    if args.json:
        print_json(document)
    else:
        f = document['final']
        print(f'final {f["stamp"]:.3f} s  position {f["position"]}  orientation_xyzw {f["orientation_xyzw"]}')
        print(f'updates {document["updates"]}')
        print(f'rejected {document["rejected"]}')
    return 0
