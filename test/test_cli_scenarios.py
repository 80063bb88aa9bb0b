"""`ar-tracking scenarios` on a 3 s cut of the straight-in approach: the table's numbers against the
scenario's own truth (its trajectories, not the bag's mocap the report reads)."""
import json

import numpy as np
import pytest
import yaml

from ar_tracking.cli.main import main
from ar_tracking.evaluation.trajectory import read_tum
from ar_tracking.geometry.transforms import rotation_angle_deg
from ar_tracking.resources import data_path
from ar_tracking.sim.scenario import Scenario

DURATION_S = 3.0


def _config(tmp_path, **approach) -> str:
    path = tmp_path / 'scenarios.yaml'
    config = yaml.safe_load(data_path('params/scenarios/scenarios.yaml').read_text())
    config['graph'] = str(data_path('params/demo.launch.yaml'))
    config['approaches'] = {'straight_in': {'title': 'straight-in', 'duration_s': DURATION_S,
                                            'scenario': str(data_path('bags/scenarios/straight_in.yaml')),
                                            **approach}}
    path.write_text(yaml.safe_dump(config))
    return str(path)


def _scenario() -> Scenario:
    data = yaml.safe_load(data_path('bags/scenarios/straight_in.yaml').read_text())
    data['duration_s'] = DURATION_S
    return Scenario.from_text(yaml.safe_dump(data), base_dir=data_path('bags/scenarios'))


def _errors(scenario, estimate, truth_of):
    """Per pose: position error (m), distance of the truth (m), rotation error (deg)."""
    pos, dist, rot = [], [], []
    for stamp, T in zip(estimate.stamps_ns, estimate.matrices()):
        T_true = truth_of(int(stamp))
        pos.append(np.linalg.norm(T[:3, 3] - T_true[:3, 3]))
        dist.append(np.linalg.norm(T_true[:3, 3]))
        rot.append(rotation_angle_deg(T_true[:3, :3].T @ T[:3, :3]))
    return np.array(pos), np.array(dist), np.array(rot)


@pytest.mark.ros
def test_table_matches_the_scenario_truth(tmp_path, capfd):
    out = tmp_path / 'out'
    assert main(['scenarios', '--config', _config(tmp_path), '--out', str(out), '--json']) == 0
    document = json.loads(capfd.readouterr().out)
    assert document == json.loads((out / 'report.json').read_text())
    result = document['approaches']['straight_in']
    scenario = _scenario()
    frames = scenario.frame_times_ns()
    assert result['frames'] == len(frames) == 45

    # Visible frames: all four corners of the marker inside the image (the report uses its centre).
    visible = {int(t) for t in frames if ('marker7', 7) in scenario.marker_corners_px(int(t))}
    marker = result['trackers']['marker_7']
    estimate = read_tum(out / 'straight_in' / 'marker_7.tum')
    tracked = sum(int(s) in visible for s in estimate.stamps_ns)
    assert marker['frames_visible'] == len(visible) == 45
    assert marker['frames_tracked'] == tracked
    assert marker['tracked_fraction'] == pytest.approx(tracked / len(visible))
    assert marker['tracked_fraction'] >= 0.9

    pos, dist, rot = _errors(scenario, estimate, lambda t: scenario.T_camera_object('marker7', t))
    # Mocap (100 Hz, interpolated) against the exact trajectory: micrometres apart.
    assert marker['ate_m'] == pytest.approx(np.sqrt(np.mean(pos ** 2)), abs=1e-5)
    assert marker['median_err_pct_of_distance'] == pytest.approx(np.median(pos / dist) * 100, abs=1e-3)
    assert marker['median_rot_deg'] == pytest.approx(np.median(rot), abs=1e-3)
    # A 10 cm marker 2.3-3 m away: within 2 % of the distance, a few degrees.
    assert marker['median_err_pct_of_distance'] < 2.0
    assert marker['median_rot_deg'] < 5.0

    fused = read_tum(out / 'straight_in' / 'fused_camera.tum')
    mocap_end_ns = (scenario.duration_s - 1 / scenario.mocap.rate_hz) * 1e9
    fused = fused.subset(fused.stamps_ns <= mocap_end_ns)
    pos, _, rot = _errors(scenario, fused, lambda t: scenario.truth(t)['camera'])
    assert result['fused']['pairs'] == len(fused) > 500
    assert result['fused']['ate_m'] == pytest.approx(np.sqrt(np.mean(pos ** 2)), abs=1e-5)
    assert result['fused']['median_rot_deg'] == pytest.approx(np.median(rot), abs=1e-3)

    table = (out / 'report.md').read_text()
    assert f'| straight-in | marker_7 | {marker["ate_m"] * 1000:.2f} |' in table
    assert (out / 'straight_in' / 'errors.png').stat().st_size > 10_000
    assert (out / 'summary.png').stat().st_size > 10_000


@pytest.mark.parametrize('argv, config, reason', [
    (['--only', 'loop_the_loop'], {}, 'unknown approach(es) loop_the_loop'),
    ([], {'duration_s': 30.0}, 'scenarios.yaml: approach straight_in: duration_s 30.0 is not in (0, 10.0] (the '
                               'duration of straight_in.yaml)'),
    ([], {'duration_s': float('nan')}, 'approach straight_in: duration_s nan is not in (0, 10.0]'),
    ([], {'duration_s': -2}, 'approach straight_in: duration_s -2.0 is not in (0, 10.0]'),
    ([], {'parameters': {'no_such_node': {'x': 1}}}, 'no node named no_such_node'),
    ([], {'parameters': {'overlay': {'jpeg_quality': 50}}},
     'approach straight_in: parameters for node overlay, which is left out (without: overlay)'),
    ([], {'parameters': {'markerless_tracker': {'distanse_m': [0.5, 3.2]}}},
     "approach straight_in: node markerless_tracker: unknown parameter 'distanse_m'; did you mean 'distance_m'?"),
])
def test_bad_input_is_one_clear_error(tmp_path, capfd, argv, config, reason):
    code = main(['scenarios', '--config', _config(tmp_path, **config), '--out', str(tmp_path / 'out')] + argv)
    assert code == 2
    (line,) = capfd.readouterr().err.strip().splitlines()
    assert reason in line
    # Refused before any approach starts and anything is written.
    assert not (tmp_path / 'out').exists()
