"""run_node: a node started with arguments it cannot use stops with one line and exit 2, no traceback."""
import subprocess
import sys

import pytest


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
