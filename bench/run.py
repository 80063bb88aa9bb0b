"""`make bench`: every benchmark in turn, each in its own process, figures printed as they come.

Each script runs standalone too (`.venv/bin/python bench/bench_<area>.py`); the figures in
the README are theirs. A script that fails is reported and the others still run.
"""
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    scripts = sorted(HERE.glob('bench_*.py'))
    failed = []
    for script in scripts:
        print(f'\n=== {script.name}', flush=True)
        started = time.monotonic()
        code = subprocess.call([sys.executable, str(script)])
        print(f'--- {script.name}: exit {code} after {time.monotonic() - started:.0f} s', flush=True)
        if code:
            failed.append(script.name)
    if failed:
        print(f'\nfailed: {", ".join(failed)}', file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
