"""What every node shares: arguments it cannot use stop it with one line and exit 2, no traceback; its shipped
params file lists every parameter it declares."""
import importlib.metadata
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from rclpy.parameter import Parameter

from ar_tracking.launch.graph import ROS_NODE_PARAMETERS, resolve_executable
from ar_tracking.launch.in_process import node_class


@pytest.mark.ros
@pytest.mark.parametrize('ros_args, message', [
    (['--params-file', '{tmp}/missing.yaml'], "FusionNode: failed to initialize rcl: Couldn't parse params file"),
    (['--params-file', '{tmp}/binary.yaml'], "FusionNode: failed to initialize rcl: Couldn't parse params file"),
    (['-x'], "FusionNode: unknown ROS arguments ['-x']"),
    (['-p', 'imu_topic:=bad topic'], "FusionNode: Invalid topic name: topic name must not contain characters other than "
                                     "alphanumerics, '_', '~', '{', or '}': 'bad topic'"),
], ids=['missing params file', 'binary params file', 'unknown argument', 'bad topic name'])
def test_unusable_arguments_stop_the_node_with_one_line(tmp_path, ros_args, message):
    (tmp_path / 'binary.yaml').write_bytes(b'\x89PNG\r\n\x1a\n\xff\xfe')
    args = [a.format(tmp=tmp_path) for a in ros_args]
    result = subprocess.run([sys.executable, '-m', 'ar_tracking.nodes.fusion', '--ros-args', *args],
                            capture_output=True, text=True, timeout=60)
    lines = [line for line in result.stderr.splitlines() if not line.startswith('[ERROR]')]
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and lines[0].startswith(message), result.stderr


REPO = Path(__file__).resolve().parents[1]
PACKAGE_NODES = sorted(ep.name for ep in importlib.metadata.distribution('ar_tracking').entry_points
                       if ep.group == 'console_scripts' and ep.value.startswith('ar_tracking.nodes.'))


def _start_parameters(name: str, tmp_path: Path) -> list:
    """What a node needs on top of its params file to get through __init__ (nothing it reads is trained or
    opened before then: the markerless tracker trains on its first camera_info)."""
    if name == 'camera_capture':
        (tmp_path / 'frames').mkdir()
        cv2.imwrite(str(tmp_path / 'frames' / 'a.png'), np.zeros((4, 4, 3), np.uint8))
        return [Parameter('source', value=str(tmp_path / 'frames'))]
    if name == 'markerless_tracker':
        return [Parameter('model_files', value=[str(REPO / 'bags' / 'meshes' / 'tool.stl')]),
                Parameter('model_names', value=['tool'])]
    if name == 'bag_player':
        return [Parameter('bag', value=str(REPO / 'bags' / 'demo'))]
    if name == 'bag_recorder':
        return [Parameter('out', value=str(tmp_path / 'recorded'))]
    return []


@pytest.mark.ros
def test_rclpy_declares_the_parameters_the_launcher_takes_for_its_own(ros_context):
    from rclpy.node import Node

    node = Node('plain')
    assert set(node.list_parameters([], 0).names) == ROS_NODE_PARAMETERS
    node.destroy_node()


@pytest.mark.ros
@pytest.mark.parametrize('name', PACKAGE_NODES)
def test_the_shipped_params_file_lists_every_parameter_the_node_declares(ros_context, tmp_path, name):
    # The launcher rejects a graph's parameter that is not in the file (launch.graph.node_parameters).
    path = REPO / 'params' / f'{name}.yaml'
    (section,) = yaml.safe_load(path.read_text()).values()
    cls = node_class(resolve_executable(name))
    node = cls(cli_args=['--ros-args', '--params-file', str(path)], parameter_overrides=_start_parameters(name, tmp_path))
    try:
        declared = set(node.list_parameters([], 0).names) - ROS_NODE_PARAMETERS
    finally:
        node.destroy_node()
    assert sorted(declared) == sorted(section['ros__parameters'])


# A node whose spin ends by the context's shutdown (as when rclpy's own SIGINT handler shuts it down) and which,
# being destroyed, gets the SIGINT whose KeyboardInterrupt reached Python only then.
_SIGINT_DURING_CLEAN_UP = '''
import signal
import rclpy
from rclpy.node import Node
from ar_tracking.nodes.common import run_node

class StopsItself(Node):
    def __init__(self):
        super().__init__('stops_itself')
        self.create_timer(0.05, rclpy.try_shutdown)

    def destroy_node(self):
        signal.raise_signal(signal.SIGINT)
        super().destroy_node()

print(run_node(StopsItself), rclpy.ok())
'''


@pytest.mark.ros
def test_a_sigint_during_the_clean_up_is_the_same_stop():
    """The late KeyboardInterrupt of the SIGINT that stopped the node neither kills it by the signal (exit -2, seen
    in a respawned relay's exit codes) nor cuts its clean-up short."""
    result = subprocess.run([sys.executable, '-c', _SIGINT_DURING_CLEAN_UP], capture_output=True, text=True,
                            timeout=60)
    assert (result.returncode, result.stdout.split()) == (0, ['0', 'False']), result.stderr
