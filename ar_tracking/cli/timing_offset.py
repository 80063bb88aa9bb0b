"""`ar-tracking timing-offset BAG`: time offset between a truth and an estimate pose topic."""
from ar_tracking.cli.main import number, print_json
from ar_tracking.errors import ArTrackingError
from ar_tracking.evaluation.bag_trajectory import read_bag_trajectory
from ar_tracking.evaluation.timing import estimate_offset


def add_arguments(parser) -> None:
    parser.add_argument('bag')
    parser.add_argument('--truth-topic', required=True)
    parser.add_argument('--estimate-topic', required=True)
    parser.add_argument('--axis', choices=('x', 'y', 'z'), help='motion axis (default: the one that moves most)')
    parser.add_argument('--max-offset-ms', type=number(0, low_open=True), default=500.0)
    parser.add_argument('--json', action='store_true')


def run(args) -> int:
    if args.truth_topic == args.estimate_topic:
        # A topic against itself is 0 ms behind by construction: a result that says nothing.
        raise ArTrackingError(f'--truth-topic and --estimate-topic are both {args.truth_topic}: give two topics')
    truth = read_bag_trajectory(args.bag, args.truth_topic)
    estimate = read_bag_trajectory(args.bag, args.estimate_topic)
    result = estimate_offset(truth.stamps_ns, truth.positions, estimate.stamps_ns, estimate.positions,
                             axis=None if args.axis is None else 'xyz'.index(args.axis),
                             max_offset_ms=args.max_offset_ms)
    if args.json:
        print_json(result.to_json())
    else:
        print(f'{args.estimate_topic} is {result.offset_ms:+.2f} +- {result.sigma_ms:.2f} ms behind '
              f'{args.truth_topic} (axis {"xyz"[result.axis]}, correlation {result.correlation:.3f}, '
              f'{result.samples} samples)')
    return 0
