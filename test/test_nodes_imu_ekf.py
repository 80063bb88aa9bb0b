"""imu_ekf node over real DDS: simulator IMU in, oriented Imu and Odometry out, bad samples counted."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from ar_tracking.fusion.imu_ekf import ImuEkf, ImuEkfConfig
from ar_tracking.fusion.sim_streams import walk_scenario_text
from ar_tracking.geometry.transforms import quat_xyzw_to_matrix
from ar_tracking.nodes.imu_ekf import ImuEkfNode
from ar_tracking.sim import Scenario
from ar_tracking.sim.sensors import imu_series
from ar_tracking.testing.replay import Replay
from msg_adapters.diagnostics import msg_to_diagnostics
from msg_adapters.imu import ImuSample, imu_to_sample, sample_to_imu
from msg_adapters.pose import odometry_to_state

pytestmark = pytest.mark.ros
PARAMS = Path(__file__).resolve().parents[1] / 'params' / 'imu_ekf.yaml'


@pytest.fixture(scope='module')
def walk():
    scenario = Scenario.from_text(walk_scenario_text(4.0, seed=9), base_dir='.')
    return scenario, imu_series(scenario, np.random.default_rng(9))


def imu_msg(stamp_ns, gyro, accel):
    return sample_to_imu(ImuSample(int(stamp_ns), 'imu_link', None, None, np.asarray(gyro, float), np.eye(3) * 1e-6,
                                   np.asarray(accel, float), np.eye(3) * 1e-4))


def test_oriented_imu_and_odometry_at_the_input_rate(ros_context, walk):
    scenario, series = walk
    node = ImuEkfNode(cli_args=['--ros-args', '--params-file', str(PARAMS)])
    with Replay([node], ['/imu/data', '/imu_ekf/odom']) as replay:
        for k in range(len(series.stamps_ns)):
            replay.publish('/imu/data_raw', imu_msg(series.stamps_ns[k], series.gyro[k], series.accel[k]))
        out = replay.outputs
    assert len(out['/imu/data']) == len(out['/imu_ekf/odom']) == len(series.stamps_ns)
    last = imu_to_sample(out['/imu/data'][-1])
    assert last.stamp_ns == series.stamps_ns[-1] and last.frame_id == 'imu_link'
    # The node is the core behind DDS: the same samples give the same orientation, bit for bit
    # up to the message's float64 round trip.
    core = ImuEkf(ImuEkfConfig(**{k: v for k, v in yaml.safe_load(PARAMS.read_text())['imu_ekf']['ros__parameters']
                                  .items() if k in ImuEkfConfig.__dataclass_fields__}))
    for k in range(len(series.stamps_ns)):
        expected = core.add_imu(int(series.stamps_ns[k]), series.gyro[k], series.accel[k])
    np.testing.assert_allclose(last.orientation_xyzw, expected.orientation_xyzw, atol=1e-12)
    # Without vision or a magnetometer only the tilt is observable: compare the up axes.
    R_est, R_true = quat_xyzw_to_matrix(last.orientation_xyzw), series.T_world_imu[-1, :3, :3]
    assert np.degrees(np.arccos(np.clip(R_est[2] @ R_true[2], -1, 1))) < 5.0
    assert last.orientation_covariance is not None and np.all(np.linalg.eigvalsh(last.orientation_covariance) > 0)
    odom = odometry_to_state(out['/imu_ekf/odom'][-1])
    assert (odom.frame_id, odom.child_frame_id) == ('world', 'imu_link')
    node.destroy_node()


def corrupted(msg, field: str, value: float):
    """A message the adapters refuse to write, as a faulty driver would send it."""
    setattr(getattr(msg, field), 'x', value)
    return msg


BAD = {
    'nan gyro': lambda s, g, a: corrupted(imu_msg(s + 1, g, a), 'angular_velocity', np.nan),
    'inf accel': lambda s, g, a: corrupted(imu_msg(s + 1, g, a), 'linear_acceleration', np.inf),
    'accel absent (REP 145)': lambda s, g, a: sample_to_imu(ImuSample(int(s) + 1, 'imu_link', None, None, g, None,
                                                                      None, None)),
    'duplicated stamp': lambda s, g, a: imu_msg(s - 5_000_000, g, a),
    'stamp backwards': lambda s, g, a: imu_msg(s - 50_000_000, g, a),
}


def test_bad_samples_are_counted_and_never_reach_the_output(ros_context, walk):
    scenario, series = walk
    node = ImuEkfNode()
    good = 0
    with Replay([node], ['/imu/data', '/diagnostics']) as replay:
        for k in range(200):
            replay.publish('/imu/data_raw', imu_msg(series.stamps_ns[k], series.gyro[k], series.accel[k]))
            good += 1
            if k % 30 == 15:
                make = list(BAD.values())[(k // 30) % len(BAD)]
                replay.publish('/imu/data_raw', make(series.stamps_ns[k], series.gyro[k], series.accel[k]))
        node.publish_diagnostics()
        replay.settle()
        outputs = replay.outputs['/imu/data']
        (record,) = msg_to_diagnostics(replay.outputs['/diagnostics'][-1])
    assert len(outputs) == good
    assert node.counts['rejected_imu'] == 7
    assert all(np.all(np.isfinite(imu_to_sample(m).orientation_xyzw)) for m in outputs)
    assert record.level == 'WARN' and record.values['rejected_imu'] == '7'
    assert float(record.values['measured_rate_hz']) == pytest.approx(200.0, rel=0.05)
    node.destroy_node()


def test_wrong_rate_is_reported_in_diagnostics(ros_context, walk):
    scenario, series = walk
    node = ImuEkfNode(cli_args=['--ros-args', '-p', 'rate_hz:=400.0'])
    with Replay([node], ['/diagnostics']) as replay:
        for k in range(150):
            replay.publish('/imu/data_raw', imu_msg(series.stamps_ns[k], series.gyro[k], series.accel[k]))
        node.publish_diagnostics()
        replay.settle()
        (record,) = msg_to_diagnostics(replay.outputs['/diagnostics'][-1])
    assert record.level == 'WARN' and int(record.values['ekf_rate_mismatch']) > 0
    node.destroy_node()
