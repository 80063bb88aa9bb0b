"""Shared pytest set-up: a private ROS domain per worker and the shared real data."""
from pathlib import Path

import pytest

from ar_tracking.testing.ros_domain import claim_ros_domain

# Must happen before any test module initialises rclpy.
claim_ros_domain()

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / 'shared' / 'data'
BAGS = REPO / 'bags'


@pytest.fixture(scope='session')
def shared_data() -> Path:
    """../shared/data, or a skip that says why (a user's fresh clone does not have it)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f'real reference data not found at {SHARED_DATA} (CI always has it)')
    return SHARED_DATA
