"""The fusion engine: stamp order, re-filtering, gating, resets, bad input, and the simulator acceptance figures."""
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.engine import EngineConfig, FusionEngine
from ar_tracking.fusion.gps import Datum
from ar_tracking.fusion.sim_streams import engine_config_for, run_sim, vision_poses, walk_scenario_text
from ar_tracking.sim import NS, Scenario
from ar_tracking.sim.sensors import imu_series

RTK = {'rate_hz': 5.0, 'sigma_h_m': 0.02, 'sigma_v_m': 0.02,
       'world_in_enu': {'position': [12.0, -7.0, 1.0], 'rpy_deg': [0.0, 0.0, 35.0]}}


@pytest.fixture(scope='module')
def walk10():
    scenario = Scenario.from_text(walk_scenario_text(10.0, seed=7), base_dir='.')
    vision = vision_poses(scenario, rng=np.random.default_rng(8))
    return scenario, imu_series(scenario, np.random.default_rng(7)), vision


def events_of(imu, vision, vision_delay_ns=0):
    """(arrival key, kind, stamp, index): vision may arrive vision_delay_ns after its stamp."""
    events = [(int(s), 0, 'imu', int(s), k) for k, s in enumerate(imu.stamps_ns)]
    events += [(int(s) + vision_delay_ns, 1, 'vision', int(s), k) for k, s in enumerate(vision.stamps_ns)]
    return sorted(events)


def feed(engine, imu, vision, events):
    outputs = {}
    for _, _, kind, stamp, k in events:
        if kind == 'imu':
            out = engine.add_imu(stamp, imu.gyro[k], imu.accel[k])
            if out is not None:      # None until the first vision fix: no pose is made up
                outputs[stamp] = out.T_world_output
        else:
            engine.add_vision_camera(stamp, vision.T_world_camera[k], vision.covariance)
    return outputs


def test_late_vision_is_refiltered_to_the_in_order_result(walk10):
    scenario, imu, vision = walk10
    config = engine_config_for(scenario)
    engines = {'in order': FusionEngine(config), 'late': FusionEngine(config)}
    feed(engines['in order'], imu, vision, events_of(imu, vision))
    feed(engines['late'], imu, vision, events_of(imu, vision, vision_delay_ns=120_000_000))
    assert engines['late'].counts['refiltered'] == len(vision.stamps_ns)
    # Once the last frame is in, re-filtering has reached the state in-order processing reaches.
    a, b = (e.main.filter.state for e in engines.values())
    np.testing.assert_allclose(b.p, a.p, atol=1e-9)
    np.testing.assert_allclose(b.R, a.R, atol=1e-9)
    np.testing.assert_allclose(b.P, a.P, atol=1e-12)


def test_duplicates_old_stamps_and_time_jumps(walk10):
    scenario, imu, vision = walk10
    engine = FusionEngine(engine_config_for(scenario, history_s=0.5, reset_jump_s=2.0))
    feed(engine, imu, vision, events_of(imu, vision)[:3000])
    last_imu = max(int(s) for s in imu.stamps_ns[:2700])
    k = int(np.searchsorted(imu.stamps_ns, last_imu))
    with pytest.raises(FusionInputError, match='duplicated'):
        engine.add_imu(last_imu, imu.gyro[k], imu.accel[k])
    with pytest.raises(FusionInputError, match='older than'):
        engine.add_imu(last_imu - 1_000_000_000, imu.gyro[0], imu.accel[0])
    # A bag played again from its start: far before the newest stamp -> reset, no error.
    out = engine.add_imu(int(imu.stamps_ns[0]), imu.gyro[0], imu.accel[0])
    assert engine.counts['resets'] == 1
    assert out is None and engine.counts['outputs_before_fix'] >= 1     # no pose until a new fix
    # And a forward jump far beyond the newest stamp resets too.
    engine.add_imu(int(imu.stamps_ns[0]) + 100 * NS, imu.gyro[0], imu.accel[0])
    assert engine.counts['resets'] == 2


def test_vision_outlier_is_gated(walk10):
    scenario, imu, vision = walk10
    engine = FusionEngine(engine_config_for(scenario))
    events = events_of(imu, vision)
    feed(engine, imu, vision, events[:1500])
    stamp = events[1500][3] + 1
    T = scenario.camera_trajectory.pose(stamp / NS)
    T[:3, 3] += [0.5, 0.0, 0.0]
    before = engine.main.filter.state.p.copy()
    engine.add_vision_camera(stamp, T, vision.covariance)
    assert engine.counts['gated_vision'] == 1
    assert np.linalg.norm(engine.main.filter.state.p - before) < 0.01


@pytest.mark.parametrize('relock_after_s, relocked', [(1.0, True), (60.0, False)])
def test_a_lost_filter_relocks_on_vision(walk10, relock_after_s, relocked):
    """A filter knocked 0.5 m off while it claims millimetres gates every true vision pose after
    it; after relock_after_s of nothing but gated vision it re-seeds from vision and ends on the
    truth; with the relock out of reach it stays lost."""
    scenario, imu, vision = walk10
    engine = FusionEngine(engine_config_for(scenario, relock_after_s=relock_after_s))
    events = events_of(imu, vision)
    feed(engine, imu, vision, events[:300])
    state = engine.main.filter.state
    state.p = state.p + [0.5, 0.0, 0.0]
    outputs = feed(engine, imu, vision, events[300:])
    last = max(outputs)
    error_m = np.linalg.norm(outputs[last][:3, 3] - scenario.camera_trajectory.pose(last / NS)[:3, 3])
    assert engine.counts['gated_vision'] >= 5
    assert engine.counts.get('vision_relocks', 0) == (1 if relocked else 0)
    assert (error_m < 0.01) if relocked else (error_m > 0.1)


BAD = {
    'nan gyro': lambda e: e.add_imu(5, [np.nan, 0, 0], [0, 0, 9.8]),
    'inf accel': lambda e: e.add_imu(5, [0, 0, 0], [0, np.inf, 9.8]),
    'vision nan': lambda e: e.add_vision_camera(5, np.full((4, 4), np.nan), np.eye(6)),
    'vision covariance -1': lambda e: e.add_vision_camera(5, np.eye(4), np.diag([-1.0, 0, 0, 0, 0, 0])),
    'vision covariance indefinite': lambda e: e.add_vision_camera(5, np.eye(4),
                                                                  np.diag([1e-4, 1e-4, -1.0, 1e-4, 1e-4, 1e-4])),
    'odometry nan': lambda e: e.add_body_velocity(5, [np.nan, 0, 0], np.eye(3)),
    'orientation not a rotation': lambda e: e.add_imu_orientation(5, np.eye(3) * 2, np.eye(3)),
    'gps no fix': lambda e: e.add_gps(5, -1, 46.0, 6.0, 400.0, np.eye(3)),
    'gps absurd covariance': lambda e: e.add_gps(5, 0, 46.0, 6.0, 400.0, np.eye(3) * 1e8),
    'gps covariance -1': lambda e: e.add_gps(5, 0, 46.0, 6.0, 400.0, np.diag([-1.0, 0, 0])),
    'gps nan latitude': lambda e: e.add_gps(5, 0, np.nan, 6.0, 400.0, np.eye(3)),
}


@pytest.mark.parametrize('case', BAD)
def test_bad_input_is_refused_without_touching_the_state(case):
    engine = FusionEngine(EngineConfig(initial_position=np.zeros(3)))
    engine.add_imu(1, [0, 0, 0], [0, 0, 9.80665])
    snapshot = engine.main.snapshot()[0]
    with pytest.raises(FusionInputError):
        BAD[case](engine)
    state = engine.main.filter.state
    np.testing.assert_array_equal(state.P, snapshot.P)
    out = engine.add_imu(2_000_000, [0, 0, 0], [0, 0, 9.80665])
    assert np.all(np.isfinite(out.T_world_output)) and np.all(np.isfinite(out.covariance))


def test_singular_vision_covariance_is_floored_not_trusted(walk10):
    scenario, imu, vision = walk10
    engine = FusionEngine(engine_config_for(scenario))
    events = events_of(imu, vision)
    feed(engine, imu, vision, events[:600])
    stamp = events[600][3] + 1
    out = engine.add_vision_camera(stamp, scenario.camera_trajectory.pose(stamp / NS), np.zeros((6, 6)))
    assert engine.counts['floored_vision_covariance'] == 1
    out = engine.add_imu(stamp + 1_000_000, imu.gyro[0], imu.accel[0])
    assert np.all(np.isfinite(out.T_world_output)) and np.all(np.isfinite(out.covariance))


def test_sources_follow_the_inputs(walk10):
    scenario, imu, vision = walk10
    engine = FusionEngine(engine_config_for(scenario, gps_world='enu', datum=Datum(46.0, 6.0, 400.0)))
    assert engine.source == 'dead_reckoning'
    events = events_of(imu, vision)
    feed(engine, imu, vision, [e for e in events if e[3] < 2 * NS])
    assert engine.source == 'hybrid'
    feed(engine, imu, vision, [e for e in events if 2 * NS <= e[3] < 3 * NS and e[2] == 'imu'])
    assert engine.source == 'dead_reckoning'
    engine.add_gps(3 * NS, 0, 46.0, 6.0, 400.0, np.eye(3) * 1e-4)
    assert engine.source == 'gps_imu'


def test_orientation_rms_with_vision_dropouts():
    """Acceptance: orientation RMS <= 0.5 deg over 60 s, MEMS IMU, 15 Hz vision out for up to 2 s."""
    scenario = Scenario.from_text(walk_scenario_text(60.0, seed=1), base_dir='.')
    v_world = scenario.camera_trajectory.kinematics(np.arange(0, 60, 0.01))[0]
    assert np.linalg.norm(v_world, axis=1).max() <= 0.5
    vision = vision_poses(scenario, outages_s=[(10, 12), (25, 27), (40, 42), (50, 51.5)], rng=np.random.default_rng(1))
    run = run_sim(scenario, engine_config_for(scenario), vision, seed=1)
    settled = run.window(1.0, 60.0)
    rms = float(np.sqrt(np.mean(run.rotation_errors_deg()[settled] ** 2)))
    assert rms <= 0.5, rms
    assert run.rotation_errors_deg()[run.window(10, 12)].max() < 0.5


@pytest.fixture(scope='module')
def rtk_outage():
    scenario = Scenario.from_text(walk_scenario_text(40.0, seed=2, gps=RTK), base_dir='.')
    vision = vision_poses(scenario, outages_s=[(28.0, 33.0)], rng=np.random.default_rng(2))
    return scenario, vision, run_sim(scenario, engine_config_for(scenario), vision, seed=2)


def test_rtk_gps_carries_a_5_s_vision_outage_within_5_cm(rtk_outage):
    scenario, vision, run = rtk_outage
    outage = run.window(28.0, 33.0)
    # Vision counts as tracking for vision_timeout_s after its last frame.
    assert set(run.sources[run.window(28.0 + run.engine.config.vision_timeout_s, 33.0)]) == {'gps_imu'}
    assert run.engine.counts['gps_offset_corrected'] >= 20
    assert run.position_errors_m()[outage].max() <= 0.05


def test_return_of_vision_does_not_jump(rtk_outage):
    scenario, vision, run = rtk_outage
    t = run.stamps_ns / NS
    before = int(np.searchsorted(t, 33.0)) - 1
    offset = run.position_errors_m()[before]
    after = run.window(33.0, 36.0)
    steps = np.linalg.norm(np.diff(run.T_world_camera[:, :3, 3] - run.truth[:, :3, 3], axis=0), axis=1)
    # No output step larger than the offset being removed (plus a millimetre of noise).
    assert steps[after[1:]].max() <= offset + 0.001
    assert run.position_errors_m()[run.window(35.0, 36.0)].max() < 0.01


def test_demo_scenario_occlusion_with_its_rtk_gps():
    """The simulator's demo (bags/scenarios/demo.yaml): every target hidden 14-19 s, RTK GPS with 1 % outliers."""
    scenario = Scenario.from_yaml(Path(__file__).resolve().parents[1] / 'bags' / 'scenarios' / 'demo.yaml')
    vision = vision_poses(scenario, outages_s=[(14.0, 19.0)], rng=np.random.default_rng(1))
    run = run_sim(scenario, engine_config_for(scenario), vision, seed=1)
    outage = run.window(14.0, 19.0)
    assert run.position_errors_m()[outage].max() <= 0.05
    assert abs(run.engine.gps_alignment.alignment.yaw_deg + 30.0) < 0.5   # world_in_enu turns 30 deg
    assert run.rotation_errors_deg()[run.window(1.0, 30.0)].max() < 0.5

