"""Tangible tools: measuring pairs and active/inactive tools."""
import numpy as np
import pytest

from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markers.maps import PairConfig, ToolConfig
from ar_tracking.markers.tools import ToolTracker

A = make_transform(matrix_from_rpy(0.1, 0.2, 0.3), [0.1, 0.0, 1.0])
B = make_transform(matrix_from_rpy(-0.2, 0.0, 1.0), [0.4, 0.4, 1.0])


def test_pair_distance_and_relative_pose():
    tools = ToolTracker([PairConfig('ruler', 'a', 'b')], [])
    (reading,), _ = tools.update({'a': A, 'b': B})
    assert reading.distance_m == pytest.approx(0.5)
    np.testing.assert_allclose(A @ reading.T_from_to, B, atol=1e-12)
    assert tools.update({'a': A}) == ([], {})


@pytest.mark.parametrize('hold, seen, expected', [
    (0, [False, True, False, True], [False, True, False, True]),
    (2, [True, False, False, False, True], [True, True, True, False, True]),
])
def test_tool_active_state(hold, seen, expected):
    tools = ToolTracker([], [ToolConfig('pointer', 'p', hold_frames=hold)])
    assert [tools.update({'p': A} if s else {})[1]['pointer'] for s in seen] == expected
