"""fusion.bag_replay on robot_localization's real Husky bag: what it feeds, what it collects, what it refuses."""
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.bag_replay import fuse_bag
from ar_tracking.fusion.params import load_params

PARAMS = Path(__file__).resolve().parents[1] / 'params' / 'robot_localization_test1.yaml'


def _husky(shared_data) -> Path:
    return shared_data / 'robot_localization' / 'test1.bag'


def _counts(bag: Path) -> dict:
    """Messages per topic, as plain rosbags reads the bag."""
    with AnyReader([bag]) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


@pytest.mark.shared_data
def test_collected_fixes_are_kept_but_not_fused(shared_data):
    bag = _husky(shared_data)
    params = load_params(PARAMS)
    assert params['gps_topic'] == ''
    result = fuse_bag(bag, params, progress=False, collect_gps_topic='/fix')
    counts = _counts(bag)
    assert len(result.gps_fixes) == counts['/fix']
    assert result.counts['imu'] == counts['/imu/data'] and result.counts['odom'] == counts['/husky_velocity_controller/odom']
    assert not any(k.startswith('gps') for k in result.counts), result.counts
    assert not result.rejected
    stamps, positions = result.positions()
    assert len(stamps) == len(result.outputs) > 0 and positions.shape == (len(stamps), 3)
    assert (stamps[1:] >= stamps[:-1]).all()


@pytest.mark.shared_data
@pytest.mark.parametrize('changes, message', [
    ({'odom_topic': '/imu/data'}, "topic '/imu/data' is given two roles, imu and odom"),
    ({'gps_topic': '/husky_velocity_controller/odom'},
     "topic '/husky_velocity_controller/odom' is given two roles, odom and gps"),
    ({'vision_topics': ['/fix']}, "topic '/fix' holds sensor_msgs/msg/NavSatFix, not the "
                                  'geometry_msgs/msg/PoseWithCovarianceStamped a vision input needs'),
    ({'odom_topic': '/wheel/odom'}, "topic(s) ['/wheel/odom'] not in the bag"),
])
def test_a_topic_in_the_wrong_role_is_one_error_before_the_run(shared_data, changes, message):
    """Before, every message was refused one by one and the run ended as if all was well."""
    params = {**load_params(PARAMS), **changes}
    with pytest.raises(ArTrackingError) as info:
        fuse_bag(_husky(shared_data), params, progress=False)
    assert message in str(info.value)
