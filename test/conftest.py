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


@pytest.fixture(scope='session')
def bench_markerless():
    """The markerless bench's module (bench/ is no package), for its subjects: the thin tool, its camera, its
    random poses."""
    import importlib.util

    spec = importlib.util.spec_from_file_location('bench_markerless', REPO / 'bench' / 'bench_markerless.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def ros_context():
    """rclpy initialised (default context) in this worker's ROS domain for one test, then shut down.

    Signal handlers stay pytest's, so Ctrl-C still stops the run.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield rclpy.get_default_context()
    finally:
        rclpy.try_shutdown()


@pytest.fixture
def replay(ros_context):
    """``replay(nodes, bag_path_or_messages, outputs, **kwargs)`` -> messages collected per output topic.

    A bag (path) is replayed record by record as recorded bytes, other input as (topic, msg)
    pairs; each message only once the nodes have taken the previous one (ar_tracking.testing.replay).
    """
    import os

    from ar_tracking.bag import open_bag
    from ar_tracking.testing.replay import replay_bag, replay_through

    def run(nodes, source, outputs, **kwargs):
        if isinstance(source, (str, os.PathLike)):
            return replay_bag(nodes, open_bag(source).messages(), outputs, **kwargs)
        return replay_through(nodes, source, outputs, **kwargs)
    return run
