"""`ar-tracking scenarios`: the study's five approaches through the trackers and the fusion, one table of errors.

Writes report.md (the table and the plots), report.json, and per approach <name>/errors.png,
<name>/<tracker>.tum (T_camera_target) and <name>/fused_camera.tum (T_world_camera) to --out.
The bags are simulated into a temporary folder (kept with --keep-bags in OUT/bags).
"""
import sys
import tempfile
from pathlib import Path

from ar_tracking.cli.main import print_json
from ar_tracking.demo.scenarios import load_config, markdown_table, run_approach, write_report
from ar_tracking.errors import ArTrackingError
from ar_tracking.resources import data_path


def add_arguments(parser) -> None:
    parser.add_argument('--out', default='out/scenarios', help='output folder (default: out/scenarios)')
    parser.add_argument('--only', nargs='+', metavar='NAME', help='run only these approaches (default: all)')
    parser.add_argument('--config', help='scenarios configuration YAML (default: the bundled '
                                         'params/scenarios/scenarios.yaml)')
    parser.add_argument('--keep-bags', action='store_true', help='keep the simulated bags in OUT/bags')
    parser.add_argument('--json', action='store_true', help='print report.json on stdout')


def run(args) -> int:
    config = load_config(Path(args.config) if args.config else data_path('params/scenarios/scenarios.yaml'))
    approaches = config.approaches
    if args.only:
        known = {a.name for a in approaches}
        unknown = [name for name in args.only if name not in known]
        if unknown:
            raise ArTrackingError(f'unknown approach(es) {", ".join(unknown)} (known: {", ".join(known)})')
        approaches = [a for a in approaches if a.name in args.only]
    out = Path(args.out)
    if args.keep_bags:
        existing = [str(out / 'bags' / a.name) for a in approaches if (out / 'bags' / a.name).exists()]
        if existing:
            raise ArTrackingError(f'--keep-bags: {", ".join(existing)} already there; remove or choose another --out')
    out.mkdir(parents=True, exist_ok=True)
    results = []
    with tempfile.TemporaryDirectory(prefix='ar_tracking_scenarios_') as tmp:
        work = out / 'bags' if args.keep_bags else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for k, approach in enumerate(approaches):
            print(f'scenarios: [{k + 1}/{len(approaches)}] {approach.title} ({approach.scenario_path.name})',
                  file=sys.stderr)
            results.append(run_approach(config, approach, work, out / approach.name))
    document = write_report(out, results)
    if args.json:
        print_json(document)
    else:
        print(markdown_table(results), end='')
        print(f'wrote {out}/report.md, report.json and per-approach errors.png', file=sys.stderr)
    return 0
