"""Entry point of `ar-tracking`: dispatches to one module per subcommand.

Only the chosen subcommand's module is imported, so `ar-tracking bag info` does not pay
for OpenCV, trimesh and rclpy start-up it does not use. Each module provides
``add_arguments(parser)`` and ``run(args) -> int``, or a ``SUBCOMMANDS`` table of its own.
"""
import argparse
import importlib
import json
import math
import sys

from ar_tracking.errors import ArTrackingError

SUBCOMMANDS = {
    'bag': ('ar_tracking.cli.bag', 'inspect, play and record rosbag2 bags'),
    'launch': ('ar_tracking.cli.launch', 'start a node graph described in YAML'),
    'simulate': ('ar_tracking.cli.simulate', 'render a scenario into a rosbag2 bag with exact truth'),
    'calibrate': ('ar_tracking.cli.calibrate', 'camera, DLT, HALCON, HIL, GPS/IMU-camera and extrinsic calibration'),
    'detect-markers': ('ar_tracking.cli.detect_markers', 'detect square markers in images, with pose'),
    'track-model': ('ar_tracking.cli.track_model', 'track CAD or planar-template models in images or a bag'),
    'fuse-bag': ('ar_tracking.cli.fuse_bag', 'run the fusion filter over a bag and report the result'),
    'evaluate': ('ar_tracking.cli.evaluate', 'trajectory error (ATE/RPE) against truth'),
    'timing-offset': ('ar_tracking.cli.timing_offset', 'time offset between two pose streams'),
    'augment': ('ar_tracking.cli.augment', 'render a virtual occluder into the images of a bag'),
    'scenarios': ('ar_tracking.cli.scenarios', 'run the five approach scenarios and report errors'),
    'demo': ('ar_tracking.cli.demo', 'replay the demo bag through the whole stack and write a report'),
}


class _OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, as every other bad input's: the usage is one --help away."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def _add_lazy_subcommands(parser, table: dict, argv: list, dest: str) -> None:
    """Add one sub-parser per entry; import and fill only the one argv names.

    A module is either a leaf (``add_arguments`` + ``run``) or a group with its own
    ``SUBCOMMANDS`` table (e.g. ``calibrate camera``), handled here the same way.
    """
    sub = parser.add_subparsers(dest=dest, metavar=dest.upper(), required=True)
    positionals = [a for a in argv if not a.startswith('-')]
    chosen = positionals[0] if positionals else None
    for cmd, (module_name, help_text) in table.items():
        sub_parser = sub.add_parser(cmd, help=help_text, description=help_text)
        if cmd != chosen:
            continue
        module = importlib.import_module(module_name)
        if hasattr(module, 'SUBCOMMANDS'):
            rest = argv[argv.index(cmd) + 1:]
            _add_lazy_subcommands(sub_parser, module.SUBCOMMANDS, rest, f'{dest}_{cmd}'.replace('-', '_'))
        else:
            module.add_arguments(sub_parser)
            sub_parser.set_defaults(_module=module_name, _parser=sub_parser)


def build_parser(argv: list) -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog='ar-tracking',
        description='AR tracking stack for remote handling. Logs and progress go to stderr; '
                    'with --json a subcommand prints exactly one JSON document on stdout.')
    _add_lazy_subcommands(parser, SUBCOMMANDS, argv, 'command')
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args, extras = parser.parse_known_args(argv)
    if extras:
        # Report it with the subcommand's own usage, not the top-level one.
        hint = ''
        if any(not e.startswith('-') for e in extras):
            hint = " (a glob such as 'dir/*.jpg' must be quoted, or the shell expands it into many arguments)"
        getattr(args, '_parser', parser).error(f'unrecognized arguments: {" ".join(extras)}{hint}')
    # The subcommand's full name, as its option errors give it ('ar-tracking calibrate extrinsic').
    prog = args._parser.prog
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except ArTrackingError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        reason = f'{exc.strerror}: {exc.filename}' if exc.filename else str(exc)
        print(f'{prog}: error: {reason}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `ar-tracking ... | head` closed stdout: not an error of ours, and nothing more to say.
        sys.stderr.close()
        return 141


def number(low: float = -math.inf, high: float = math.inf, *, low_open: bool = False, integer: bool = False):
    """An argparse type: a finite number from ``low`` to ``high`` (``low`` itself excluded with ``low_open``),
    an integer with ``integer``. NaN would pass every comparison a core makes, and run on to a traceback."""
    interval = (f'{"(" if low_open or low == -math.inf else "["}{low:g}, {high:g}'
                f'{")" if high == math.inf else "]"}')

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text} is not {"an integer" if integer else "a number"}') from None
        if not (math.isfinite(value) and (low < value if low_open else low <= value) and value <= high):
            raise argparse.ArgumentTypeError(f'{text} is not in {interval}')
        return value
    return parse


def output_file(text: str) -> str:
    """An argparse type for a file to write: checked when the options are read, since a command writes its
    files only after its work."""
    import os
    from pathlib import Path
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f'{text} is a folder; give the name of the file to write')
    if not path.parent.is_dir():
        raise argparse.ArgumentTypeError(f'{text}: the folder {path.parent} does not exist')
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise argparse.ArgumentTypeError(f'{text}: cannot write there (permission denied)')
    return text


def png_path(text: str) -> str:
    """An argparse type for a --plot file: matplotlib picks the format from the name, and the plots are PNG."""
    from pathlib import Path
    if Path(text).is_dir() or Path(text).suffix.lower() != '.png':
        raise argparse.ArgumentTypeError(f'{text}: give the name of a .png file to write')
    return output_file(text)


def warn(args, message: str) -> None:
    """One warning line on stderr, named as the subcommand's errors are: stdout is the result."""
    print(f'{args._parser.prog}: warning: {message}', file=sys.stderr)


def print_json(document) -> None:
    """The one JSON document a --json run prints on stdout."""
    json.dump(document, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write('\n')


if __name__ == '__main__':
    sys.exit(main())
