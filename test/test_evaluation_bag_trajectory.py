"""Pose topics of bags as trajectories, and `evaluate --format bag` end to end against simulator truth."""
import json
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped

from ar_tracking.bag import BagWriter
from ar_tracking.cli.main import main
from ar_tracking.evaluation.bag_trajectory import read_bag_trajectory
from ar_tracking.evaluation.trajectory import TrajectoryError
from ar_tracking.geometry.transforms import make_transform
from ar_tracking.sim import Scenario
from ar_tracking.sim.bag_output import write_bag
from msg_adapters.pose import StampedPose, pose_to_pose_stamped

SCENARIO = Path(__file__).resolve().parent.parent / 'bags' / 'scenarios' / 'timing_offset.yaml'
POSE = 'geometry_msgs/msg/PoseStamped'


@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    scenario = Scenario.from_yaml(SCENARIO)
    path = tmp_path_factory.mktemp('bag_trajectory') / 'bag'
    write_bag(scenario, path, progress=False)
    return path, scenario


def _pose_bag(path, stamps_s, positions, topic='/est/pose'):
    with BagWriter(path) as bag:
        bag.add_topic(topic, POSE)
        for t, p in zip(stamps_s, positions):
            stamp_ns = int(round(t * 1e9))
            pose = StampedPose(stamp_ns, 'mocap', make_transform(np.eye(3), p))
            bag.write(topic, stamp_ns, pose_to_pose_stamped(pose))
    return path


def _evaluate(estimate, truth, *more, estimate_topic='/mocap/lagging/pose', truth_topic='/mocap/board/pose'):
    return main(['evaluate', '--format', 'bag', '--estimate', str(estimate), '--truth', str(truth),
                 '--estimate-topic', estimate_topic, '--truth-topic', truth_topic, '--json', *more])


def test_mocap_topic_is_the_scenario_truth_at_the_header_stamps(sim):
    path, scenario = sim
    trajectory = read_bag_trajectory(path, '/mocap/board/pose')
    assert len(trajectory) == 960 and trajectory.excluded_nonfinite == 0
    assert np.array_equal(trajectory.stamps_ns, np.round(np.arange(960) * 1e9 / 120).astype(np.int64))
    for k in (0, 333, 959):
        T = scenario.mocap.T_mocap_world @ scenario.truth(int(trajectory.stamps_ns[k]))['board']
        assert np.allclose(trajectory.positions[k], T[:3, 3], atol=1e-9)


def test_evaluate_bag_ate_is_the_lag_error_computed_from_the_scenario(sim, capsys):
    path, scenario = sim
    assert _evaluate(path, path, '--align', 'none') == 0
    doc = json.loads(capsys.readouterr().out)
    stamps = np.round(np.arange(960) * 1e9 / 120).astype(np.int64)
    error = [np.linalg.norm(scenario.truth(int(t))['lagging'][:3, 3] - scenario.truth(int(t))['board'][:3, 3])
             for t in stamps]
    assert doc['ate']['pairs'] == 960 and doc['excluded_unmatched'] == 0
    assert doc['ate']['rmse'] == pytest.approx(np.sqrt(np.mean(np.square(error))), abs=1e-6)
    assert doc['ate']['max'] == pytest.approx(max(error), abs=1e-6)
    assert doc['ate']['rmse'] > 0.005                  # 40 ms of a board moving at up to ~0.5 m/s


@pytest.mark.parametrize('mode', [['--max-dt', '0.01'], ['--interpolate', '--max-dt', '0.05']])
def test_truth_gaps_longer_than_max_dt_are_counted_not_hidden(sim, tmp_path, capsys, mode):
    path, _ = sim
    truth = read_bag_trajectory(path, '/mocap/board/pose')
    keep = (truth.stamps_s < 3.0) | (truth.stamps_s >= 4.0)          # a one-second mocap dropout
    gapped = _pose_bag(tmp_path / 'gapped', truth.stamps_s[keep], truth.positions[keep])
    assert _evaluate(path, gapped, '--align', 'none', *mode, truth_topic='/est/pose') == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['excluded_unmatched'] == int((~keep).sum()) == 120
    assert doc['ate']['pairs'] == 840


@pytest.mark.parametrize('case, reason', [
    ('not_pose', 'not a pose type'),
    ('no_overlap', 'no stamps overlap'),
    ('missing_topic', "no topic '/nope'"),
])
def test_bad_bag_input_is_one_clear_error(sim, tmp_path, capsys, case, reason):
    path, _ = sim
    if case == 'not_pose':
        code = _evaluate(path, path, truth_topic='/camera/camera_info')
    elif case == 'no_overlap':
        late = _pose_bag(tmp_path / 'late', np.arange(100.0, 108.0, 0.1), np.zeros((80, 3)))
        code = _evaluate(path, late, truth_topic='/est/pose')
    else:
        code = _evaluate(path, path, truth_topic='/nope')
    assert code == 2
    err = capsys.readouterr().err
    assert reason in err and err.count('\n') == 1


def test_a_non_finite_pose_is_excluded_and_counted(sim, tmp_path, capsys):
    path, _ = sim
    with BagWriter(tmp_path / 'nan') as bag:
        bag.add_topic('/est/pose', POSE)
        for k in range(8):
            msg = PoseStamped()
            msg.header.stamp.sec = k
            msg.pose.orientation.w = 1.0
            msg.pose.position.x = float('nan') if k == 5 else 0.0
            bag.write('/est/pose', k * 1_000_000_000, msg)
    assert _evaluate(tmp_path / 'nan', path, estimate_topic='/est/pose') == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['excluded_nonfinite'] == 1 and doc['ate']['pairs'] == 7


def test_reader_errors_are_typed(sim):
    path, _ = sim
    with pytest.raises(TrajectoryError, match='not a pose type'):
        read_bag_trajectory(path, '/camera/image_raw')
