"""NavSatFix <-> GnssFix: status, service, covariance and its type; rejections; the real Husky fixes."""
import math
import re

import numpy as np
import pytest

from msg_adapters import MessageError
from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.navsat import GnssFix, fix_to_navsat, navsat_to_fix

FACTORIES = {'rclpy': RCLPY, 'rosbags': RosbagsFactory()}

FIXES = {
    'sbas, approximated': GnssFix(1, 'gps_link', 42.375812, -71.14739466666667, 7.3, status=1, service=1,
                                  covariance=np.diag([0.81, 0.81, 3.24]), covariance_type=1),
    'rtk, full covariance': GnssFix(2, 'gps_link', -33.8688, 151.2093, 58.1, status=2, service=1 | 2 | 8,
                                    covariance=np.array([[0.01, 0.002, 0], [0.002, 0.02, 0], [0, 0, 0.05]]),
                                    covariance_type=3),
    'no altitude, unknown covariance': GnssFix(3, 'gps_link', 0.0, 180.0, math.nan, status=0, service=4),
    'no fix': GnssFix(4, 'gps_link', math.nan, math.nan, math.nan, status=-1, service=0),
}


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('name', FIXES)
def test_round_trip(name, factory):
    fix = FIXES[name]
    back = navsat_to_fix(fix_to_navsat(fix, FACTORIES[factory]))
    for field in ('stamp_ns', 'frame_id', 'status', 'service', 'covariance_type'):
        assert getattr(back, field) == getattr(fix, field), field
    np.testing.assert_array_equal([back.latitude_deg, back.longitude_deg, back.altitude_m],
                                  [fix.latitude_deg, fix.longitude_deg, fix.altitude_m])
    if fix.covariance is None:
        assert back.covariance is None
    else:
        np.testing.assert_array_equal(back.covariance, fix.covariance)
    assert back.has_fix == (fix.status >= 0)


def test_status_and_service_names():
    fix = FIXES['rtk, full covariance']
    assert fix.status_name == 'GBAS_FIX' and fix.services == ['GPS', 'GLONASS', 'GALILEO']


def _navsat(status=0, service=1, latitude=10.0, longitude=20.0, altitude=5.0, cov=None, cov_type=1):
    cov = np.eye(3).reshape(-1) if cov is None else cov
    factory = FACTORIES['rosbags']
    return factory.new('sensor_msgs/msg/NavSatFix', header=factory.new('std_msgs/msg/Header', frame_id='gps'),
                       status=factory.new('sensor_msgs/msg/NavSatStatus', status=status, service=service),
                       latitude=latitude, longitude=longitude, altitude=altitude, position_covariance=cov,
                       position_covariance_type=cov_type)


@pytest.mark.parametrize('msg, text', [
    (_navsat(latitude=91.0), "NavSatFix from 'gps': latitude 91.0 is not in [-90, 90] degrees"),
    (_navsat(longitude=math.nan), 'longitude nan is not in [-180, 180] degrees'),
    (_navsat(status=5), 'status.status 5 is not one of [-2, -1, 0, 1, 2]'),
    (_navsat(cov_type=7), 'position_covariance_type 7 is not one of [0, 1, 2, 3]'),
    (_navsat(cov=np.zeros(4)), 'position_covariance needs 9 values (3x3), got 4'),
    (_navsat(cov=np.full(9, np.nan), cov_type=2), 'position_covariance holds NaN or Inf'),
    (_navsat(altitude=math.inf), 'altitude is infinite'),
])
def test_malformed_navsat_is_rejected(msg, text):
    with pytest.raises(MessageError, match=re.escape(text)):
        navsat_to_fix(msg)


@pytest.mark.shared_data
def test_reads_every_fix_of_the_husky_bag(shared_data):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([shared_data / 'robot_localization' / 'test1.bag'],
                   default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        connections = [c for c in reader.connections if c.topic == '/fix']
        fixes = [navsat_to_fix(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(connections)]
    # The data README: 989 fixes at ~2.5 Hz, status 1, sigma 0.8-1.7 m, starting at 42.375812, -71.147395.
    assert len(fixes) == 989
    assert {f.status for f in fixes} == {1} and all(f.has_fix for f in fixes)
    assert (round(fixes[0].latitude_deg, 6), round(fixes[0].longitude_deg, 6)) == (42.375812, -71.147395)
    sigma_m = np.sqrt([f.covariance[0, 0] for f in fixes])
    assert 0.79 <= sigma_m.min() and sigma_m.max() <= 1.71
