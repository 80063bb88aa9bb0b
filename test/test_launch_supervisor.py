"""Process supervision with real child processes (plain Python children: the logic needs no ROS)."""
import signal
import sys

import pytest

from ar_tracking.launch.supervisor import ProcessSpec, Supervisor, describe_exit, shell_exit_code

# A child that runs until SIGINT and then exits 0, as a node does; it creates `ready` once its
# handler is in place (Python start-up can take a while on a loaded machine).
NODE_LIKE = ('import pathlib, signal, sys, time; signal.signal(signal.SIGINT, lambda *a: sys.exit(0)); '
             'pathlib.Path({ready!r}).touch(); time.sleep(60)')
WAIT_READY = 'import os, time\nwhile not os.path.exists({ready!r}): time.sleep(0.01)\n'


def child(label, code, **kwargs) -> ProcessSpec:
    return ProcessSpec(label, [sys.executable, '-c', code], **kwargs)


def steady(tmp_path) -> tuple[ProcessSpec, str]:
    """A node-like child, and the code that waits until it is up."""
    ready = str(tmp_path / 'ready')
    return child('/steady', NODE_LIKE.format(ready=ready)), WAIT_READY.format(ready=ready)


def run(specs, **kwargs):
    log = []
    supervisor = Supervisor(specs, log=log.append, **kwargs)
    return supervisor.run(), supervisor.summary(), log


def test_a_node_that_exits_stops_the_graph_with_its_code(tmp_path):
    # The long-running sibling must be told to stop (SIGINT) and exit cleanly.
    node, wait_ready = steady(tmp_path)
    code, summary, log = run([node, child('/failing', wait_ready + 'exit(3)')])
    assert code == 3
    assert summary[1]['exit_codes'] == [3]
    assert summary[0]['exit_codes'] == [0]
    assert 'stopping the graph because /failing exited with code 3' in log


def test_a_respawn_node_restarts_until_the_graph_is_stopped(tmp_path):
    # Each start appends a line and fails; the third start runs like a node and asks the
    # launcher (its parent) to stop.
    starts = tmp_path / 'starts'
    node, wait_ready = steady(tmp_path)
    flaky = (f'import signal, sys\nf = open({str(starts)!r}, "a"); f.write("x\\n"); f.close()\n'
             f'if len(open({str(starts)!r}).readlines()) < 3: exit(5)\n'
             'signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n'
             f'{wait_ready}os.kill(os.getppid(), signal.SIGINT)\ntime.sleep(60)\n')
    code, summary, log = run([node, child('/flaky', flaky, respawn=True, respawn_delay_s=0.1)])
    assert code == 0, log
    assert starts.read_text().count('x') == summary[1]['restarts'] + 1 >= 3
    assert summary[0]['exit_codes'] == [0]
    assert '/flaky exited with code 5; respawning in 0.1 s' in log


@pytest.mark.parametrize('on_sigint, code, exit_code, words', [
    # No handler yet (a node still importing): Python dies by the signal, which is the stop asked for.
    ('', 0, -signal.SIGINT, '/starting was killed by SIGINT (exit code -2) before it could handle it'),
    ('signal.signal(signal.SIGINT, lambda *a: sys.exit(3)); ', 1, 3, '/starting exited with code 3 while stopping'),
])
def test_a_node_stopped_by_the_forwarded_signal_itself_stopped_cleanly(on_sigint, code, exit_code, words):
    starting = f'import os, signal, sys, time; {on_sigint}os.kill(os.getppid(), signal.SIGINT); time.sleep(60)'
    result, summary, log = run([child('/starting', starting)])
    assert result == code, log
    assert summary[0]['exit_codes'] == [exit_code]
    assert words in log


def test_a_node_that_ignores_sigint_is_escalated(tmp_path):
    stubborn = ('import os, signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                'signal.signal(signal.SIGTERM, signal.SIG_IGN); os.kill(os.getppid(), signal.SIGINT); time.sleep(60)')
    code, summary, log = run([child('/stubborn', stubborn)], stop_timeout_s=0.5)
    assert code == 1
    assert summary[0]['exit_codes'] == [-signal.SIGKILL]
    assert '/stubborn still running: SIGTERM' in log and '/stubborn still running: SIGKILL' in log


def test_a_missing_program_is_reported_before_anything_starts(tmp_path):
    code, summary, log = run([steady(tmp_path)[0], ProcessSpec('/ghost', ['/nonexistent/program'])])
    assert code == 1
    assert [s['pids'] for s in summary] == [[], []]
    assert log == ['cannot start /ghost (/nonexistent/program is not an executable file)']


@pytest.mark.parametrize('code, text, shell', [
    (0, 'exited with code 0', 1),
    (2, 'exited with code 2', 2),
    (-signal.SIGKILL, 'was killed by SIGKILL (exit code -9)', 137),
    (-signal.SIGSEGV, 'was killed by SIGSEGV (exit code -11)', 139),
])
def test_exit_codes_are_described_and_mapped_to_non_zero(code, text, shell):
    assert describe_exit(code) == text
    assert shell_exit_code(code) == shell
