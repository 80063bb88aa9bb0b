import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ar_tracking.cli.main import main
from ar_tracking.evaluation.trajectory import Trajectory, write_tum


def _write_pair(tmp_path, offset):
    t = np.arange(0, 10, 0.05)
    truth = Trajectory((t * 1e9).astype(np.int64), np.column_stack([t, np.sin(t), 0 * t]),
                       Rotation.from_rotvec(np.column_stack([0 * t, 0 * t, 0.1 * t])).as_quat())
    est = Trajectory(truth.stamps_ns, truth.positions + offset, truth.quats_xyzw,
                     scores=np.where(np.arange(len(t)) % 2 == 0, 0.95, 0.5))
    write_tum(truth, tmp_path / 'truth.txt')
    write_tum(est, tmp_path / 'est.txt')


def test_json_is_one_document_and_matches_the_offset(tmp_path, capsys):
    _write_pair(tmp_path, offset=[0.0, 0.0, 0.25])
    code = main(['evaluate', '--estimate', str(tmp_path / 'est.txt'), '--truth', str(tmp_path / 'truth.txt'),
                 '--align', 'none', '--min-score', '0.9', '--plots', str(tmp_path / 'plots'), '--json'])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert abs(doc['ate']['rmse'] - 0.25) < 1e-6
    assert doc['filtered']['ate']['pairs'] == 100
    assert set(doc) >= {'ate', 'rpe', 'alignment'}
    assert doc['alignment_degenerate'] is False and doc['filtered']['alignment_degenerate'] is False
    assert (tmp_path / 'plots' / 'errors_over_time.png').stat().st_size > 1000


def test_missing_file_exits_non_zero_with_a_reason(tmp_path, capsys):
    code = main(['evaluate', '--estimate', str(tmp_path / 'nope.txt'), '--truth', str(tmp_path / 'nope.txt')])
    assert code != 0
    assert 'nope.txt' in capsys.readouterr().err


def _run(args):
    try:
        return main(args)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize('estimate, truth, message', [
    ('nan.txt', 'truth.txt', 'nan.txt: all 200 rows dropped as non-finite (NaN or Inf, or a zero quaternion)'),
    ('bag_folder', 'truth.txt', '--estimate {folder}/bag_folder: is a directory, not a tum file (a bag folder? '
                                'give --format bag'),
    ('est.txt', 'bag_folder', '--truth {folder}/bag_folder: is a directory'),
])
def test_bad_input_exits_with_one_line(tmp_path, capsys, estimate, truth, message):
    _write_pair(tmp_path, offset=[0.0, 0.0, 0.0])
    rows = (tmp_path / 'est.txt').read_text().splitlines()
    (tmp_path / 'nan.txt').write_text('\n'.join(rows[:1] + [' '.join(['nan'] * 9)] * (len(rows) - 1)))
    (tmp_path / 'bag_folder').mkdir()
    code = _run(['evaluate', '--estimate', str(tmp_path / estimate), '--truth', str(tmp_path / truth)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('ar-tracking evaluate: error: ')
    assert message.format(folder=tmp_path) in err[0]


def test_an_rpe_delta_beyond_the_trajectory_says_why(tmp_path, capsys):
    _write_pair(tmp_path, offset=[0.0, 0.0, 0.0])
    assert main(['evaluate', '--estimate', str(tmp_path / 'est.txt'), '--truth', str(tmp_path / 'truth.txt'),
                 '--rpe-delta', '1000']) == 0
    out = capsys.readouterr().out
    assert ('RPE  none: no pose pair is 1000 frames apart, the 200 paired poses span 199 frames '
            '(give a smaller --rpe-delta)') in out


@pytest.mark.parametrize('align', ['se3', 'sim3'])
def test_an_alignment_of_a_straight_line_warns(tmp_path, capsys, align):
    t = np.arange(0, 10, 0.05)
    truth = Trajectory((t * 1e9).astype(np.int64), np.column_stack([0.1 * t, 0 * t, 0 * t]),
                       Rotation.from_rotvec(np.column_stack([0 * t, 0 * t, 0.1 * t])).as_quat())
    noise = np.random.default_rng(1).normal(scale=0.003, size=truth.positions.shape)
    write_tum(truth, tmp_path / 'truth.txt')
    write_tum(Trajectory(truth.stamps_ns, truth.positions + noise, truth.quats_xyzw), tmp_path / 'est.txt')
    assert main(['evaluate', '--estimate', str(tmp_path / 'est.txt'), '--truth', str(tmp_path / 'truth.txt'),
                 '--align', align, '--json']) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)['alignment_degenerate'] is True
    (line,) = err.strip().splitlines()
    assert line.startswith('ar-tracking evaluate: warning: the positions lie near one straight line')
    assert f'the {align} alignment\'s rotation about it is fitted to noise' in line and '--align none' in line


def test_a_row_with_a_nan_stamp_is_dropped_as_non_finite(tmp_path, capsys):
    _write_pair(tmp_path, offset=[0.0, 0.0, 0.0])
    rows = (tmp_path / 'est.txt').read_text().splitlines()
    rows[5] = 'nan ' + rows[5].split(maxsplit=1)[1]
    (tmp_path / 'est.txt').write_text('\n'.join(rows))
    assert main(['evaluate', '--estimate', str(tmp_path / 'est.txt'), '--truth', str(tmp_path / 'truth.txt'),
                 '--json']) == 0
    out, err = capsys.readouterr()
    document = json.loads(out)
    assert document['excluded_nonfinite'] == 1 and document['ate']['pairs'] == 199
    assert err == ''
