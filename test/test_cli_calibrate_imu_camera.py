"""`ar-tracking calibrate imu-camera` on a simulator bag: R_CI against the scenario's truth."""
import json

import numpy as np
import yaml

from ar_tracking.cli.main import main
from ar_tracking.fusion.sim_streams import walk_scenario_text
from ar_tracking.geometry.transforms import rotation_angle_deg
from ar_tracking.sim import Scenario
from ar_tracking.sim.bag_output import write_bag


def test_r_ci_from_a_simulated_bag(tmp_path, capsys):
    doc = yaml.safe_load(walk_scenario_text(20.0, seed=3, R_CI_rpy_deg=(88.0, 3.0, 91.0)))
    doc['camera']['resolution'] = [160, 120]      # images are not used here: keep the bag small
    doc['mocap'] = {'rate_hz': 100.0, 'bodies': ['camera']}
    scenario = Scenario.from_text(yaml.safe_dump(doc), base_dir='.')
    write_bag(scenario, tmp_path / 'bag', progress=False)
    assert main(['calibrate', 'imu-camera', str(tmp_path / 'bag'), '--pose-topic', '/mocap/camera/pose',
                 '--convention', 'camera-in-world', '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    R_CI = np.array(result['R_CI'])
    assert rotation_angle_deg(R_CI.T @ scenario.imu.T_camera_imu[:3, :3]) <= 0.2
    assert result['pairs'] > 1000 and result['rejected_messages'] == 0


def test_wrong_pose_type_is_one_clear_error(tmp_path, capsys):
    doc = yaml.safe_load(walk_scenario_text(2.0, seed=3))
    doc['camera']['resolution'] = [80, 60]
    write_bag(Scenario.from_text(yaml.safe_dump(doc), base_dir='.'), tmp_path / 'bag', progress=False)
    assert main(['calibrate', 'imu-camera', str(tmp_path / 'bag'), '--pose-topic', '/camera/camera_info']) == 2
    assert 'not a PoseStamped' in capsys.readouterr().err
