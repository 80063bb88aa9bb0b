import json

import numpy as np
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
    assert (tmp_path / 'plots' / 'errors_over_time.png').stat().st_size > 1000


def test_missing_file_exits_non_zero_with_a_reason(tmp_path, capsys):
    code = main(['evaluate', '--estimate', str(tmp_path / 'nope.txt'), '--truth', str(tmp_path / 'nope.txt')])
    assert code != 0
    assert 'nope.txt' in capsys.readouterr().err
