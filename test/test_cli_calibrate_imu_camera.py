"""`ar-tracking calibrate imu-camera` on a simulator bag: R_CI against the scenario's truth."""
import json

import numpy as np
import pytest
import yaml

from ar_tracking.cli.main import main
from ar_tracking.fusion.sim_streams import walk_scenario_text
from ar_tracking.geometry.transforms import rotation_angle_deg
from ar_tracking.sim import Scenario
from ar_tracking.sim.bag_output import write_bag


@pytest.fixture(scope='module')
def walk(tmp_path_factory):
    """The README's 20 s walk: a mocap camera pose (camera-in-world) and a MEMS IMU, R_CI rpy (88, 3, 91)."""
    doc = yaml.safe_load(walk_scenario_text(20.0, seed=3, R_CI_rpy_deg=(88.0, 3.0, 91.0)))
    doc['camera']['resolution'] = [160, 120]      # images are not used here: keep the bag small
    doc['mocap'] = {'rate_hz': 100.0, 'bodies': ['camera']}
    scenario = Scenario.from_text(yaml.safe_dump(doc), base_dir='.')
    bag = tmp_path_factory.mktemp('walk') / 'bag'
    write_bag(scenario, bag, progress=False)
    return scenario, bag


def test_r_ci_from_a_simulated_bag(walk, capsys):
    scenario, bag = walk
    assert main(['calibrate', 'imu-camera', str(bag), '--pose-topic', '/mocap/camera/pose',
                 '--convention', 'camera-in-world', '--json']) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    R_CI = np.array(result['R_CI'])
    assert rotation_angle_deg(R_CI.T @ scenario.imu.T_camera_imu[:3, :3]) <= 0.2
    assert result['pairs'] > 1000 and result['rejected_messages'] == 0
    assert 'warning' not in result and 'warning' not in err


def test_a_mocap_camera_pose_read_as_a_tracker_pose_warns_with_the_other_convention(walk, capsys):
    """Read as target-in-camera, the mocap poses gave a wrong R_CI (175, -43, 18) at 2.27 deg, exit 0, silently."""
    scenario, bag = walk
    assert main(['calibrate', 'imu-camera', str(bag), '--pose-topic', '/mocap/camera/pose', '--json']) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result['residual_rms_deg'] > 2.0
    assert '--convention camera-in-world gives 0.07 deg' in result['warning']
    assert [line for line in err.splitlines() if 'warning' in line] == [
        f'ar-tracking calibrate imu-camera: warning: {result["warning"]}']


@pytest.mark.parametrize('topics, message', [
    (['--pose-topic', '/camera/camera_info'],
     '/camera/camera_info: sensor_msgs/msg/CameraInfo is not a PoseStamped or PoseWithCovarianceStamped'),
    # A pose topic given as the IMU was read as nothing: '0 IMU samples and 0 poses, too few'.
    (['--imu-topic', '/camera/camera_info', '--pose-topic', '/camera/camera_info'],
     '/camera/camera_info: sensor_msgs/msg/CameraInfo is not a sensor_msgs/Imu'),
])
def test_a_topic_of_the_wrong_type_is_one_clear_error(tmp_path, capsys, topics, message):
    doc = yaml.safe_load(walk_scenario_text(2.0, seed=3))
    doc['camera']['resolution'] = [80, 60]
    write_bag(Scenario.from_text(yaml.safe_dump(doc), base_dir='.'), tmp_path / 'bag', progress=False)
    assert main(['calibrate', 'imu-camera', str(tmp_path / 'bag'), *topics]) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == f'ar-tracking calibrate imu-camera: error: {message}'
