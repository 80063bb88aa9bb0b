"""The pure playback pieces: rate, remaps, topic selection, time window, the pausable clock."""
import pytest

from ar_tracking.bag import BagError, TopicInfo
from ar_tracking.bag.playback import (PlaybackClock, check_topic_name, parse_rate, parse_remaps, select_topics,
                                      time_window)

TOPICS = [TopicInfo('/camera/image_raw', 'sensor_msgs/msg/Image', 10),
          TopicInfo('/camera/camera_info', 'sensor_msgs/msg/CameraInfo', 10),
          TopicInfo('/imu/data_raw', 'sensor_msgs/msg/Imu', 100)]


@pytest.mark.parametrize('text, rate', [('1', 1.0), ('0.25', 0.25), ('max', None), ('MAX', None), ('10', 10.0),
                                        ('1000', 1000.0)])
def test_rate(text, rate):
    assert parse_rate(text) == rate


@pytest.mark.parametrize('text', ['0', '-1', 'fast', 'inf', 'nan', '1e6'])  # 1e6: the node's descriptor refused it
def test_bad_rate(text):
    with pytest.raises(BagError, match='rate'):
        parse_rate(text)


def test_remaps():
    assert parse_remaps(['/a:=/b', 'c:=/d/e']) == {'/a': '/b', 'c': '/d/e'}
    for bad in ['/a=/b', ':=/b', '/a:=']:
        with pytest.raises(BagError, match='FROM:=TO'):
            parse_remaps([bad])


@pytest.mark.parametrize('name, ok', [('/topic', True), ('topic', True), ('~/private', True), ('/a/b_2', True),
                                      ('bad name', False), ('/a//b', False), ('/2d', False), ('/a/', False)])
def test_topic_names(name, ok):
    """rcl refused a bad remap with an RCLError that named no option."""
    if ok:
        assert check_topic_name(name) == name and parse_remaps([f'{name}:=/x']) == {name: '/x'}
    else:
        with pytest.raises(BagError, match='is not a topic name'):
            parse_remaps([f'/x:={name}'])


@pytest.mark.parametrize('include, exclude, names', [
    ([], [], ['/camera/image_raw', '/camera/camera_info', '/imu/data_raw']),
    (['/imu/data_raw'], [], ['/imu/data_raw']),
    (['/camera/*'], [], ['/camera/image_raw', '/camera/camera_info']),
    ([], ['/camera/*'], ['/imu/data_raw']),
    (['/camera/*'], ['/camera/camera_info'], ['/camera/image_raw']),
])
def test_select_topics(include, exclude, names):
    assert [t.name for t in select_topics(TOPICS, include, exclude)] == names


def test_selecting_a_topic_that_is_not_there_names_those_that_are():
    with pytest.raises(BagError, match='topic /gps/fix is not in the bag .*/imu/data_raw'):
        select_topics(TOPICS, ['/gps/fix'])


@pytest.mark.parametrize('offset_s, duration_s, window', [
    (0.0, None, (None, None)),
    (1.5, None, (11_500_000_000, None)),
    (0.0, 2.0, (None, 12_000_000_000)),
    (1.0, 0.5, (11_000_000_000, 11_500_000_000)),
    (1.0, 9.0, (11_000_000_000, 20_000_000_000)),  # past the end: to the last message
])
def test_time_window(offset_s, duration_s, window):
    result = time_window(10_000_000_000, 15_000_000_000, offset_s, duration_s)
    assert (result.start_ns, result.stop_ns) == window


def test_a_bag_of_one_message_plays_from_its_start():
    window = time_window(10_000_000_000, 10_000_000_000)
    assert (window.start_ns, window.stop_ns) == (None, None)


@pytest.mark.parametrize('offset_s, duration_s, message', [
    (-1.0, None, 'start offset must be >= 0 s'),
    (0.0, 0.0, 'duration must be > 0 s'),
    (0.0, -2.0, 'duration must be > 0 s'),
    # A 5 s bag played from 100 s published nothing and ended without a word.
    (100.0, None, 'start offset 100 s is at or beyond the end of the bag, which lasts 5.000 s'),
    (5.0, 1.0, 'start offset 5 s is at or beyond the end of the bag, which lasts 5.000 s'),
])
def test_bad_time_window(offset_s, duration_s, message):
    with pytest.raises(BagError, match=message):
        time_window(0, 5_000_000_000, offset_s, duration_s)


def test_clock_maps_bag_time_to_wall_time_at_the_rate():
    clock = PlaybackClock(rate=2.0, bag_start_ns=1_000, wall_now_ns=50_000)
    assert clock.wall_due_ns(1_000) == 50_000
    assert clock.wall_due_ns(1_000 + 2_000_000) == 50_000 + 1_000_000  # twice as fast
    assert clock.bag_now_ns(50_000 + 1_000_000) == 1_000 + 2_000_000


def test_pause_stops_bag_time_and_resume_continues_where_it_stopped():
    clock = PlaybackClock(rate=1.0, bag_start_ns=0, wall_now_ns=0)
    assert clock.toggle(wall_now_ns=100) is True
    assert clock.bag_now_ns(wall_now_ns=5_000) == 100  # frozen while paused
    assert clock.toggle(wall_now_ns=5_000) is False
    assert clock.bag_now_ns(wall_now_ns=5_050) == 150
    assert clock.wall_due_ns(200) == 5_100  # everything later is shifted by the 4.9 us pause


def test_restart_for_a_loop():
    clock = PlaybackClock(rate=1.0, bag_start_ns=0, wall_now_ns=0)
    clock.pause(10)
    clock.restart(bag_start_ns=0, wall_now_ns=1_000)
    assert not clock.paused and clock.wall_due_ns(500) == 1_500


def test_rate_must_be_positive():
    with pytest.raises(BagError):
        PlaybackClock(rate=0.0, bag_start_ns=0, wall_now_ns=0)
