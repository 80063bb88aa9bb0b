"""Float64 / Bool adapters: round trips through both factories, refusals."""
import pytest

from msg_adapters import MessageError
from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.std import bool_to_msg, float64_to_float, float_to_float64, msg_to_bool

FACTORIES = {'rclpy': RCLPY, 'rosbags': RosbagsFactory()}


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('value', [0.0, 0.3125, -17.5, 1e300])
def test_float64_round_trip(factory, value):
    assert float64_to_float(float_to_float64(value, FACTORIES[factory])) == value


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('value', [True, False])
def test_bool_round_trip(factory, value):
    msg = bool_to_msg(value, FACTORIES[factory])
    assert msg_to_bool(msg) is value


@pytest.mark.parametrize('value', [float('nan'), float('inf')])
def test_non_finite_distance_is_refused(value):
    with pytest.raises(MessageError, match='not finite'):
        float_to_float64(value)


def test_reading_the_wrong_message_names_the_type():
    with pytest.raises(MessageError, match='float64_to_float needs a std_msgs/msg/Float64'):
        float64_to_float(RCLPY.new('std_msgs/msg/Header'))
