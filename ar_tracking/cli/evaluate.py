"""`ar-tracking evaluate`: ATE/RPE of an estimate against truth (TUM, EuRoC or bag topics)."""
import sys
from pathlib import Path

from ar_tracking.cli.main import number, print_json, warn
from ar_tracking.evaluation.metrics import evaluate
from ar_tracking.evaluation.trajectory import TrajectoryError, read_euroc, read_tum

READERS = {'tum': read_tum, 'euroc': read_euroc}


def add_arguments(parser) -> None:
    parser.add_argument('--estimate', required=True, help='estimate file, or a bag with --format bag')
    parser.add_argument('--truth', required=True, help='truth file, or a bag with --format bag')
    parser.add_argument('--format', choices=('tum', 'euroc', 'bag'), default='tum')
    parser.add_argument('--estimate-topic', help='pose topic of the estimate bag')
    parser.add_argument('--truth-topic', help='pose topic of the truth bag')
    parser.add_argument('--align', choices=('none', 'se3', 'sim3'), default='se3')
    parser.add_argument('--max-dt', type=number(0, low_open=True), default=0.01, help='association window in seconds (default 0.01)')
    parser.add_argument('--interpolate', action='store_true',
                        help='interpolate truth at the estimate stamps (truth gaps over --max-dt are excluded)')
    parser.add_argument('--rpe-delta', type=number(0, low_open=True), default=1.0, help='RPE pair spacing (default 1)')
    parser.add_argument('--rpe-unit', choices=('frames', 's', 'm'), default='frames')
    parser.add_argument('--min-score', type=number(0, 1), help='also report errors over poses with score >= this (TUM 9th column)')
    parser.add_argument('--plots', metavar='DIR', help='write PNG plots here')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def _load(args, option, path, topic):
    if args.format == 'bag':
        if not topic:
            raise TrajectoryError('--format bag needs --estimate-topic and --truth-topic')
        from ar_tracking.evaluation.bag_trajectory import read_bag_trajectory
        return read_bag_trajectory(path, topic)
    if Path(path).is_dir():
        raise TrajectoryError(f'{option} {path}: is a directory, not a {args.format} file (a bag folder? give '
                              f'--format bag with --estimate-topic and --truth-topic)')
    return READERS[args.format](path)


def _warn_degenerate(args, document, what: str) -> None:
    if document['alignment_degenerate']:
        warn(args, f'{what}the positions lie near one straight line, so the {document["alignment"]["mode"]} '
                   f'alignment\'s rotation about it is fitted to noise and rotation_deg is not meaningful; use '
                   f'--align none')


def run(args) -> int:
    estimate = _load(args, '--estimate', args.estimate, args.estimate_topic)
    truth = _load(args, '--truth', args.truth, args.truth_topic)
    options = dict(align=args.align, max_dt_ns=int(args.max_dt * 1e9), rpe_delta=args.rpe_delta,
                   rpe_unit=args.rpe_unit, interpolate=args.interpolate)
    result = evaluate(estimate, truth, **options)
    document = result.to_json()
    document['excluded_nonfinite'] = estimate.excluded_nonfinite + truth.excluded_nonfinite
    if args.min_score is not None:
        document['filtered'] = {'min_score': args.min_score,
                                **evaluate(estimate, truth, min_score=args.min_score, **options).to_json()}
    _warn_degenerate(args, document, '')
    if 'filtered' in document:
        _warn_degenerate(args, document['filtered'], f'score >= {args.min_score:g}: ')
    if args.plots:
        from ar_tracking.evaluation.plots import plot_evaluation
        document['plots'] = [str(p) for p in plot_evaluation(result, args.plots, title=estimate.name)]
    if args.json:
        print_json(document)
    else:
        ate, rot = document['ate'], document['rotation_deg']
        print(f'pairs {ate["pairs"]} (unmatched {document["excluded_unmatched"]}, '
              f'non-finite {document["excluded_nonfinite"]}), alignment {args.align}')
        print(f'ATE  rmse {ate["rmse"]:.6f} m  mean {ate["mean"]:.6f}  median {ate["median"]:.6f}  '
              f'std {ate["std"]:.6f}  max {ate["max"]:.6f}')
        rpe = document['rpe']
        if rpe['pairs']:
            print(f'RPE  rmse {rpe["rmse"]:.6f} m over {rpe["delta"]:g} {rpe["unit"]} ({rpe["pairs"]} pairs)')
        else:
            print(f'RPE  none: no pose pair is {rpe["delta"]:g} {rpe["unit"]} apart, the {ate["pairs"]} paired '
                  f'poses span {rpe["span"]:g} {rpe["unit"]} (give a smaller --rpe-delta)')
        print(f'rotation  median {rot["median"]:.4f} deg  max {rot["max"]:.4f} deg')
        if 'filtered' in document:
            f = document['filtered']['ate']
            print(f'score >= {args.min_score:g}: ATE rmse {f["rmse"]:.6f} m over {f["pairs"]} pairs')
        for p in document.get('plots', []):
            print(f'wrote {p}', file=sys.stderr)
    return 0
