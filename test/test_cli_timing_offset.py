"""`ar-tracking timing-offset` on the simulator's timing scenario: a known 40 ms lag between two mocap bodies."""
import json
from pathlib import Path

import pytest

from ar_tracking.cli.main import main
from ar_tracking.sim import Scenario
from ar_tracking.sim.bag_output import write_bag

SCENARIO = Path(__file__).resolve().parent.parent / 'bags' / 'scenarios' / 'timing_offset.yaml'
LAG_MS = 40.0     # `lagging` follows `board`'s waypoints 0.040 s later (see the scenario)


@pytest.fixture(scope='module')
def timing_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('timing') / 'bag'
    write_bag(Scenario.from_yaml(SCENARIO), path, progress=False)
    return path


@pytest.mark.parametrize('truth, estimate, expected_ms', [
    ('/mocap/board/pose', '/mocap/lagging/pose', LAG_MS),     # estimate(t + 40 ms) = truth(t)
    ('/mocap/lagging/pose', '/mocap/board/pose', -LAG_MS),    # the sign follows the roles
])
def test_finds_the_known_offset_with_its_sign(timing_bag, capsys, truth, estimate, expected_ms):
    assert main(['timing-offset', str(timing_bag), '--truth-topic', truth, '--estimate-topic', estimate,
                 '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert abs(doc['offset_ms'] - expected_ms) <= 5.0
    # Noise-free mocap makes the lag exact: sub-sample precision is expected (a fine search confined
    # to +-2 grid steps stopped on the flat correlation peak at 37.0 ms).
    assert abs(doc['offset_ms'] - expected_ms) <= 0.5
    assert doc['sigma_ms'] < 5.0 and doc['axis'] == 'z' and doc['correlation'] > 0.9


def test_text_output_names_the_streams(timing_bag, capsys):
    assert main(['timing-offset', str(timing_bag), '--truth-topic', '/mocap/board/pose',
                 '--estimate-topic', '/mocap/lagging/pose']) == 0
    out = capsys.readouterr().out
    assert '/mocap/lagging/pose is +40.' in out and 'behind /mocap/board/pose' in out


@pytest.mark.parametrize('argv, reason', [
    (['--truth-topic', '/camera/camera_info', '--estimate-topic', '/mocap/board/pose'], 'not a pose type'),
    (['--truth-topic', '/mocap/nope/pose', '--estimate-topic', '/mocap/board/pose'], "no topic '/mocap/nope/pose'"),
    # 8 s of overlap cannot be searched over +-3 s.
    (['--truth-topic', '/mocap/board/pose', '--estimate-topic', '/mocap/lagging/pose', '--max-offset-ms', '3000'],
     'too short'),
    # A topic against itself gave 0 ms at correlation 1, exit 0.
    (['--truth-topic', '/mocap/board/pose', '--estimate-topic', '/mocap/board/pose'],
     '--truth-topic and --estimate-topic are both /mocap/board/pose: give two topics'),
])
def test_bad_input_is_one_line_and_exit_2(timing_bag, capsys, argv, reason):
    assert main(['timing-offset', str(timing_bag), *argv]) == 2
    err = capsys.readouterr().err
    assert reason in err and err.count('\n') == 1
