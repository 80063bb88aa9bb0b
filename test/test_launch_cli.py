"""`ar-tracking launch` as a user runs it: a real subprocess, real relay nodes, real DDS."""
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
AR_TRACKING = [sys.executable, '-m', 'ar_tracking.cli.main']
FLOW_TIMEOUT_S = 20.0


def write_graph(folder: Path, nodes: list) -> Path:
    path = folder / 'graph.yaml'
    path.write_text(yaml.safe_dump({'nodes': nodes}))
    return path


def two_relays(folder: Path, **relay_b) -> Path:
    """/chatter -> relay_a -> /mid -> relay_b -> /out, Int32 set by a param file (the default is String)."""
    (folder / 'int32.yaml').write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'message_type': 'std_msgs/msg/Int32'}}}))
    return write_graph(folder, [
        {'executable': 'relay', 'name': 'relay_a', 'namespace': '/t',
         'param_files': [str(REPO / 'params' / 'relay.yaml'), 'int32.yaml'],
         'remaps': {'input': '/chatter', 'output': '/mid'}},
        {'executable': 'ar_tracking.nodes.relay:main', 'name': 'relay_b', 'namespace': '/t',
         'param_files': [str(REPO / 'params' / 'relay.yaml'), 'int32.yaml'],
         'remaps': {'input': '/mid', 'output': '/out'}, **relay_b},
    ])


class Launcher:
    """`ar-tracking launch` in the background; its stderr lines collected as they come."""

    def __init__(self, graph: Path, *args):
        self.process = subprocess.Popen(AR_TRACKING + ['launch', str(graph), *args], stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True)
        self._lines = []
        self._reader = threading.Thread(target=lambda: self._lines.extend(self.process.stderr), daemon=True)
        self._reader.start()

    def read_log(self) -> str:
        return ''.join(self._lines)

    def pids(self, label: str) -> list:
        return [int(p) for p in re.findall(rf'started {re.escape(label)} pid (\d+)', self.read_log())]

    def wait_for(self, predicate, what: str, timeout_s: float = FLOW_TIMEOUT_S):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(0.05)
        self.stop(signal.SIGKILL)
        pytest.fail(f'timed out waiting for {what}; launcher log:\n{self.read_log()}')

    def stop(self, sig=signal.SIGINT, timeout_s: float = 30.0) -> int:
        if self.process.poll() is None:
            self.process.send_signal(sig)
        return self.wait(timeout_s, f'{sig!r}')

    def wait(self, timeout_s: float = 30.0, after: str = 'the node died') -> int:
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            pytest.fail(f'launcher did not stop within {timeout_s} s of {after}; log:\n{self.read_log()}')
        self._reader.join(10)
        self.log = self.read_log()
        self.stdout = self.process.stdout.read()
        return self.process.returncode


@pytest.fixture
def probe(ros_context):
    """Publishes Int32 on /chatter, collects what arrives on /out."""
    import rclpy
    from std_msgs.msg import Int32
    node = rclpy.create_node('launch_probe')
    received = []
    node.create_subscription(Int32, '/out', lambda msg: received.append(msg.data), 10)
    pub = node.create_publisher(Int32, '/chatter', 10)
    sent = iter(range(10**9))

    def arrived(count: int, after: int = -1) -> bool:
        """Publish one message, spin a little; True once ``count`` messages newer than ``after`` came."""
        pub.publish(Int32(data=next(sent)))
        rclpy.spin_once(node, timeout_sec=0.1)
        return sum(1 for value in received if value > after) >= count
    arrived.received = received
    yield arrived
    node.destroy_node()


@pytest.mark.ros
@pytest.mark.parametrize('mode', [[], ['--processes']], ids=['in_process', 'processes'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['sigint', 'sigterm'])
def test_two_relays_flow_end_to_end_and_stop_cleanly(tmp_path, probe, mode, sig):
    launcher = Launcher(two_relays(tmp_path), *mode, '--json')
    launcher.wait_for(lambda: probe(5), 'Int32 messages through both relays')
    assert launcher.stop(sig) == 0, launcher.log
    summary = json.loads(launcher.stdout)
    assert summary['exit_code'] == 0
    assert [n['name'] for n in summary['nodes']] == ['/t/relay_a', '/t/relay_b']
    if mode:
        assert all(n['exit_codes'] == [0] for n in summary['nodes']), summary
    values = probe.received
    assert values == sorted(values)


@pytest.mark.ros
def test_a_node_that_dies_is_reported_and_stops_the_graph(tmp_path, probe):
    launcher = Launcher(two_relays(tmp_path), '--processes')
    launcher.wait_for(lambda: probe(1), 'messages through both relays')
    (pid,) = launcher.pids('/t/relay_b')
    os.kill(pid, signal.SIGKILL)
    code = launcher.wait()
    assert code == 128 + signal.SIGKILL, launcher.log
    assert '/t/relay_b was killed by SIGKILL' in launcher.log
    assert 'stopping the graph' in launcher.log
    (pid_a,) = launcher.pids('/t/relay_a')
    with pytest.raises(ProcessLookupError):
        os.kill(pid_a, 0)


@pytest.mark.ros
def test_a_node_that_fails_to_start_in_process_is_named_in_the_json_summary(tmp_path):
    graph = two_relays(tmp_path, parameters={'message_type': 'no_pkg/msg/X'})
    result = subprocess.run(AR_TRACKING + ['launch', str(graph), '--json'], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2, result.stderr
    summary = json.loads(result.stdout)
    assert (summary['mode'], summary['exit_code']) == ('in_process', 2)
    assert [n['name'] for n in summary['nodes']] == ['/t/relay_a', '/t/relay_b']
    assert summary['failed']['name'] == '/t/relay_b'
    assert "message_type: 'no_pkg/msg/X' is not a message type" in summary['failed']['reason']
    errors = [line for line in result.stderr.splitlines() if 'error' in line]
    assert errors == [f"ar-tracking launch: error: /t/relay_b failed to start: {summary['failed']['reason']}"]


@pytest.mark.ros
def test_a_respawn_node_is_restarted_and_the_graph_keeps_flowing(tmp_path, probe):
    launcher = Launcher(two_relays(tmp_path, respawn=True, respawn_delay=0.2), '--processes', '--json')
    launcher.wait_for(lambda: probe(1), 'messages through both relays')
    (first,) = launcher.pids('/t/relay_b')
    os.kill(first, signal.SIGKILL)
    launcher.wait_for(lambda: len(launcher.pids('/t/relay_b')) == 2, 'relay_b respawned')
    last_before = max(probe.received)
    launcher.wait_for(lambda: probe(3, after=last_before), 'messages through the respawned relay')
    assert launcher.stop() == 0, launcher.log
    relay_b = json.loads(launcher.stdout)['nodes'][1]
    assert relay_b['restarts'] == 1
    assert relay_b['exit_codes'] == [-signal.SIGKILL, 0]
    assert 'respawning in 0.2 s' in launcher.log


@pytest.mark.ros
def test_nodes_do_not_outlive_a_killed_launcher(tmp_path, probe):
    launcher = Launcher(two_relays(tmp_path), '--processes')
    launcher.wait_for(lambda: probe(1), 'messages through both relays')
    pids = launcher.pids('/t/relay_a') + launcher.pids('/t/relay_b')
    launcher.process.kill()
    launcher.wait()

    def gone(pid) -> bool:
        """Exited: no such process, or a zombie its new parent (init) has yet to reap."""
        try:
            return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] == 'Z'
        except FileNotFoundError:
            return True
    launcher.wait_for(lambda: all(gone(pid) for pid in pids), 'the nodes to get SIGTERM from the kernel')


GRAPH_ERRORS = [
    # (what is wrong, node entries, words the one-line error must contain)
    ('unknown executable', [{'executable': 'no_such_node'}], "unknown executable 'no_such_node'"),
    ('missing param file', [{'executable': 'relay', 'param_files': ['absent.yaml']}], 'absent.yaml not found'),
    ('duplicate names', [{'executable': 'relay'}, {'executable': 'relay'}], 'two nodes are named /relay'),
]


@pytest.mark.parametrize('what, nodes, words', GRAPH_ERRORS, ids=[g[0] for g in GRAPH_ERRORS])
@pytest.mark.parametrize('mode', [[], ['--processes']], ids=['in_process', 'processes'])
def test_a_bad_graph_is_one_error_before_anything_starts(tmp_path, what, nodes, words, mode):
    result = subprocess.run(AR_TRACKING + ['launch', str(write_graph(tmp_path, nodes)), *mode],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stdout == ''
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], result.stderr
    assert 'started' not in result.stderr


EXPLODING_NODE = '''
from rclpy.node import Node

from ar_tracking.nodes.common import run_node


class Exploding(Node):
    def __init__(self, **kwargs):
        super().__init__('exploding', **kwargs)
        self.create_timer(0.3, self.explode)

    def explode(self):
        raise RuntimeError('boom from a timer')


def main(args=None):
    return run_node(Exploding, args)
'''


@pytest.mark.ros
@pytest.mark.parametrize('mode, words', [([], 'a node raised, stopping the graph'),
                                         (['--processes'], '/exploding exited with code 1')],
                         ids=['in_process', 'processes'])
def test_a_node_that_raises_stops_the_graph_with_exit_1(tmp_path, mode, words):
    (tmp_path / 'exploding_node.py').write_text(EXPLODING_NODE)
    graph = write_graph(tmp_path, [{'executable': 'exploding_node:main', 'name': 'exploding'},
                                   {'executable': 'relay', 'remaps': {'input': '/a', 'output': '/b'}}])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get('PYTHONPATH', '')]))
    result = subprocess.run(AR_TRACKING + ['launch', str(graph), *mode], capture_output=True, text=True,
                            timeout=60, env=env)
    assert result.returncode == 1, result.stderr
    assert 'RuntimeError: boom from a timer' in result.stderr
    assert words in result.stderr
