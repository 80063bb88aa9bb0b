"""One subprocess per node: start them, watch them, respawn or stop, forward SIGINT/SIGTERM.

Children run in their own process groups, so a Ctrl-C in the terminal reaches the launcher
only, and each node sees exactly one SIGINT (forwarded); a second Ctrl-C while stopping
kills what is left. On Linux a child also gets SIGTERM if the launcher itself dies.
"""
import ctypes
import ctypes.util
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

# How long nodes get to exit after the forwarded signal, and after the SIGTERM that follows.
STOP_TIMEOUT_S = 10.0
TERM_TIMEOUT_S = 3.0
POLL_S = 0.05
PR_SET_PDEATHSIG = 1


@dataclass
class ProcessSpec:
    label: str                  # what the log calls it: the node's full name
    argv: list
    respawn: bool = False
    respawn_delay_s: float = 0.0


@dataclass
class _Child:
    spec: ProcessSpec
    process: subprocess.Popen | None = None
    pids: list = field(default_factory=list)
    exit_codes: list = field(default_factory=list)
    restart_at: float | None = None


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f'was killed by {signal.Signals(-code).name} (exit code {code})'
        except ValueError:
            return f'was killed by signal {-code} (exit code {code})'
    return f'exited with code {code}'


def shell_exit_code(code: int) -> int:
    """The launcher's own exit code for a node's: non-zero always, 128+N for signal N as a shell does."""
    return 128 - code if code < 0 else code or 1


def _die_with_parent() -> None:
    libc = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class Supervisor:
    """``Supervisor(specs).run()`` -> exit code: 0 after a clean stop on SIGINT/SIGTERM.

    A node that exits on its own is reported with its exit code; unless it respawns, the
    graph is stopped and ``run`` returns non-zero (see ``shell_exit_code``).
    """

    def __init__(self, specs, *, stop_timeout_s: float = STOP_TIMEOUT_S, log=None):
        self.children = [_Child(spec) for spec in specs]
        self.stop_timeout_s = stop_timeout_s
        self._log = log or (lambda text: print(f'[launch] {text}', file=sys.stderr, flush=True))
        self._signals = []

    def _on_signal(self, signum, _frame) -> None:
        self._signals.append(signum)

    def _start(self, child: _Child) -> None:
        child.process = subprocess.Popen(child.spec.argv, stdin=subprocess.DEVNULL, stdout=sys.stderr,
                                         process_group=0, preexec_fn=_die_with_parent)
        child.pids.append(child.process.pid)
        child.restart_at = None
        self._log(f'started {child.spec.label} pid {child.process.pid}')

    def run(self) -> int:
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            return self._run()
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)

    def _run(self) -> int:
        missing = [c.spec for c in self.children if shutil.which(c.spec.argv[0]) is None]
        if missing:
            self._log('cannot start ' + ', '.join(f'{spec.label} ({spec.argv[0]} is not an executable file)'
                                                   for spec in missing))
            return 1
        try:
            for child in self.children:
                self._start(child)
        except OSError as exc:
            self._log(f'cannot start {child.spec.label}: {exc}')
            self._stop(signal.SIGINT)
            return 1
        while not self._signals:
            failed = self._check_children()
            if failed is not None:
                self._log(f'stopping the graph because {failed.spec.label} '
                          f'{describe_exit(failed.exit_codes[-1])}')
                self._stop(signal.SIGINT)
                return shell_exit_code(failed.exit_codes[-1])
            time.sleep(POLL_S)
        signum = self._signals[0]
        self._log(f'{signal.Signals(signum).name}: stopping {len(self.children)} nodes')
        return 0 if self._stop(signum) else 1

    def _check_children(self):
        """Note exits and due restarts; return the first child that exited and does not respawn."""
        now = time.monotonic()
        for child in self.children:
            if child.process is not None and child.process.poll() is not None:
                code = child.process.returncode
                child.exit_codes.append(code)
                child.process = None
                if not child.spec.respawn:
                    return child
                self._log(f'{child.spec.label} {describe_exit(code)}; respawning in {child.spec.respawn_delay_s:g} s')
                child.restart_at = now + child.spec.respawn_delay_s
            elif child.process is None and child.restart_at is not None and now >= child.restart_at:
                self._start(child)
        return None

    def _stop(self, signum) -> bool:
        """Forward ``signum``, then SIGTERM, then SIGKILL to what still runs; True if all exited with 0.

        A signal arriving meanwhile (a second Ctrl-C) cuts the current wait short.
        """
        self._signals.clear()
        running = [c for c in self.children if c.process is not None]
        clean = True
        term_timeout_s = min(TERM_TIMEOUT_S, self.stop_timeout_s)
        stages = ((signum, self.stop_timeout_s), (signal.SIGTERM, term_timeout_s), (signal.SIGKILL, term_timeout_s))
        for stage, (sig, timeout_s) in enumerate(stages):
            if not running:
                break
            if stage:
                clean = False
                self._log(f'{", ".join(c.spec.label for c in running)} still running: {signal.Signals(sig).name}')
            for child in running:
                child.process.send_signal(sig)
            deadline = time.monotonic() + timeout_s
            while running and time.monotonic() < deadline and not self._signals:
                for child in list(running):
                    if child.process.poll() is not None:
                        running.remove(child)
                        clean = self._reap(child, sig if stage == 0 else None) and clean
                time.sleep(POLL_S)
            self._signals.clear()
        return clean and not running

    def _reap(self, child: _Child, forwarded: int | None) -> bool:
        """Record a child's exit while stopping; True if it stopped cleanly: with 0, or killed by the
        ``forwarded`` stop signal itself, as a node still starting up (no handler yet: a respawned one
        still importing rclpy) is."""
        code = child.process.returncode
        child.exit_codes.append(code)
        child.process = None
        if code == 0:
            return True
        if forwarded is not None and code == -forwarded:
            self._log(f'{child.spec.label} {describe_exit(code)} before it could handle it')
            return True
        self._log(f'{child.spec.label} {describe_exit(code)} while stopping')
        return False

    def summary(self) -> list:
        return [{'name': c.spec.label, 'pids': c.pids, 'exit_codes': c.exit_codes,
                 'restarts': max(0, len(c.pids) - 1)} for c in self.children]
