"""`ar-tracking simulate SCENARIO.yaml --out BAG`: render a scenario into a rosbag2 bag with exact truth."""
from pathlib import Path

from ar_tracking.cli.main import number
from ar_tracking.errors import ArTrackingError


def add_arguments(parser):
    parser.add_argument('scenario', type=Path, help='scenario YAML (see bags/scenarios/)')
    parser.add_argument('--out', type=Path, required=True, help='bag folder to create (must not exist)')
    parser.add_argument('--seed', type=number(0, integer=True), default=None, help="noise seed (default: the scenario's seed)")
    parser.add_argument('--storage', choices=('sqlite3', 'mcap'), default='sqlite3')
    parser.add_argument('--compressed', action='store_true',
                        help='write JPEG CompressedImage on /camera/image_raw/compressed instead of raw Image')
    parser.add_argument('--preview', type=Path, default=None,
                        help='also write a PNG contact sheet of 8 frames of the bag')
    parser.add_argument('--json', action='store_true', help='print a JSON summary on stdout')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


def run(args) -> int:
    from ar_tracking.cli.main import print_json
    from ar_tracking.sim.bag_output import write_bag
    from ar_tracking.sim.scenario import Scenario
    if args.out.exists():
        raise ArTrackingError(f'{args.out} exists already; choose a new --out')
    if args.preview is not None:
        import cv2
        # Checked before the bag is written: a preview that cannot be written must not leave a bag behind.
        if args.preview.is_dir() or not args.preview.parent.is_dir() or not cv2.haveImageWriter(str(args.preview)):
            raise ArTrackingError(f'{args.preview}: cannot write the preview there (an image file, e.g. .png, in '
                                  'an existing folder)')
    scenario = Scenario.from_yaml(args.scenario)
    counts = write_bag(scenario, args.out, seed=args.seed, storage=args.storage, compressed=args.compressed,
                       progress=not args.quiet)
    size = sum(f.stat().st_size for f in args.out.rglob('*') if f.is_file())
    if args.preview is not None:
        import cv2
        from ar_tracking.sim.preview import contact_sheet
        seed = scenario.seed if args.seed is None else args.seed
        if not cv2.imwrite(str(args.preview), contact_sheet(scenario, seed), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise ArTrackingError(f'{args.preview}: cannot write the preview PNG')
    summary = {'bag': str(args.out), 'scenario': scenario.name, 'duration_s': scenario.duration_s,
               'seed': scenario.seed if args.seed is None else args.seed, 'storage': args.storage,
               'size_bytes': size, 'messages': counts,
               'preview': None if args.preview is None else str(args.preview)}
    if args.json:
        print_json(summary)
    else:
        import sys
        print(f'{args.out}: {sum(counts.values())} messages, {size / 1e6:.1f} MB', file=sys.stderr)
    return 0
