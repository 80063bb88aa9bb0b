"""bag_player and bag_recorder nodes over real DDS, in-process (rate 'max' is covered by test_cli_bag)."""
import time

import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.interfaces import QosDurability, QosReliability
from std_msgs.msg import String

from ar_tracking.bag import DEFAULT_QOS, BagError, BagWriter, open_bag
from ar_tracking.nodes.bag_player import BagPlayer
from ar_tracking.nodes.bag_recorder import BagRecorder

pytestmark = pytest.mark.ros

TRANSIENT_BEST_EFFORT = DEFAULT_QOS._replace(reliability=QosReliability.BEST_EFFORT,
                                             durability=QosDurability.TRANSIENT_LOCAL)
STEP_NS = 100_000_000  # messages 0.1 s apart in bag time


def make_bag(path, n=10):
    """/chatter (reliable, volatile) every 0.1 s and /pose (best effort, transient local) every 0.2 s."""
    raw = {'/chatter': [], '/pose': []}
    with BagWriter(path) as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String', qos=DEFAULT_QOS)
        bag.add_topic('/pose', 'geometry_msgs/msg/PoseStamped', qos=TRANSIENT_BEST_EFFORT)
        for k in range(n):
            time_ns = 10**9 + k * STEP_NS
            raw['/chatter'].append((time_ns, serialize_message(String(data=f'message {k}'))))
            if k % 2 == 0:
                pose = PoseStamped()
                pose.pose.position.x = float(k)
                raw['/pose'].append((time_ns, serialize_message(pose)))
        for topic, records in raw.items():
            for time_ns, data in records:
                bag.write(topic, time_ns, data)
    return raw


class Sink:
    """A subscriber node collecting raw messages (keep-all, so nothing is overwritten) with arrival times."""

    def __init__(self, topics: dict, executor, best_effort=()):
        import rclpy
        self.node = rclpy.create_node('sink')
        self.received = {topic: [] for topic in topics}
        for topic, msg_type in topics.items():
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                             reliability=(ReliabilityPolicy.BEST_EFFORT if topic in best_effort
                                          else ReliabilityPolicy.RELIABLE))
            self.node.create_subscription(
                msg_type, topic, lambda raw, t=topic: self.received[t].append((time.monotonic(), raw)), qos, raw=True)
        executor.add_node(self.node)

    def payloads(self, topic):
        return [raw for _, raw in self.received[topic]]


def player(executor, bag, *params, cli_args=None):
    node = BagPlayer(parameter_overrides=[Parameter('bag', value=str(bag)), Parameter('exit_when_done', value=False),
                                          Parameter('wait_for_subscribers_s', value=5.0), *params],
                     cli_args=cli_args)
    executor.add_node(node)
    return node


def spin_until(executor, done, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    return done()


@pytest.fixture
def executor(ros_context):
    executor = SingleThreadedExecutor()
    yield executor
    for node in list(executor.get_nodes()):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()


def test_player_publishes_the_recorded_bytes_with_the_recorded_qos(executor, tmp_path):
    raw = make_bag(tmp_path / 'bag')
    sink = Sink({'/chatter': String, '/pose': PoseStamped}, executor, best_effort={'/pose'})
    node = player(executor, tmp_path / 'bag', Parameter('rate', value=20.0))
    assert spin_until(executor, lambda: node.done and len(sink.received['/pose']) == 5)
    spin_until(executor, lambda: len(sink.received['/chatter']) == 10, 2.0)
    assert sink.payloads('/chatter') == [data for _, data in raw['/chatter']]
    assert sink.payloads('/pose') == [data for _, data in raw['/pose']]
    qos = {p.topic_name: p.qos_profile for p in node.publishers if p.topic_name in ('/chatter', '/pose')}
    assert (qos['/chatter'].reliability, qos['/chatter'].durability) == \
           (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    assert (qos['/pose'].reliability, qos['/pose'].durability) == \
           (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.TRANSIENT_LOCAL)
    assert node.published == {'/chatter': 10, '/pose': 5}


@pytest.mark.parametrize('rate', [2.0, 5.0])
def test_player_keeps_the_recorded_spacing_at_the_rate(executor, tmp_path, rate):
    make_bag(tmp_path / 'bag')
    sink = Sink({'/chatter': String}, executor)
    node = player(executor, tmp_path / 'bag', Parameter('rate', value=rate), Parameter('topics', value=['/chatter']))
    assert spin_until(executor, lambda: len(sink.received['/chatter']) == 10)
    span_s = sink.received['/chatter'][-1][0] - sink.received['/chatter'][0][0]
    expected_s = 9 * STEP_NS / 1e9 / rate
    # Never early (that would be the rate ignored); late by at most scheduling noise on a shared machine.
    assert expected_s * 0.95 <= span_s <= expected_s + 0.25
    assert node.published == {'/chatter': 10}


def test_remap_window_and_exclude(executor, tmp_path):
    raw = make_bag(tmp_path / 'bag')
    sink = Sink({'/talk': String}, executor)
    node = player(executor, tmp_path / 'bag', Parameter('rate', value=20.0), Parameter('exclude', value=['/pose']),
                  Parameter('start_offset_s', value=0.2), Parameter('duration_s', value=0.5),
                  cli_args=['--ros-args', '-r', '/chatter:=/talk'])
    assert spin_until(executor, lambda: node.done)
    spin_until(executor, lambda: len(sink.received['/talk']) == 5, 2.0)
    # Bag time [1.2 s, 1.7 s): messages 2..6.
    assert sink.payloads('/talk') == [data for _, data in raw['/chatter'][2:7]]
    assert node.published == {'/chatter': 5}


def test_loop_plays_the_bag_again(executor, tmp_path):
    raw = make_bag(tmp_path / 'bag', n=4)
    sink = Sink({'/chatter': String}, executor)
    node = player(executor, tmp_path / 'bag', Parameter('rate', value=20.0), Parameter('loop', value=True),
                  Parameter('topics', value=['/chatter']))
    assert spin_until(executor, lambda: len(sink.received['/chatter']) >= 12)
    assert sink.payloads('/chatter')[:12] == [data for _, data in raw['/chatter']] * 3
    assert node.loops >= 2 and not node.done


def test_clock_follows_bag_time(executor, tmp_path):
    from rosgraph_msgs.msg import Clock
    make_bag(tmp_path / 'bag')
    sink = Sink({'/chatter': String, '/clock': Clock}, executor)
    node = player(executor, tmp_path / 'bag', Parameter('rate', value=2.0), Parameter('clock_hz', value=50.0))
    assert spin_until(executor, lambda: node.done)
    from rclpy.serialization import deserialize_message
    stamps = [deserialize_message(raw, Clock).clock for raw in sink.payloads('/clock')]
    times_ns = [s.sec * 10**9 + s.nanosec for s in stamps]
    assert len(times_ns) >= 10 and times_ns == sorted(times_ns)
    assert 10**9 <= times_ns[0] and times_ns[-1] <= 10**9 + 9 * STEP_NS + 50_000_000


def test_start_paused_holds_until_toggled(executor, tmp_path):
    make_bag(tmp_path / 'bag', n=4)
    sink = Sink({'/chatter': String}, executor)
    node = player(executor, tmp_path / 'bag', Parameter('rate', value=20.0), Parameter('start_paused', value=True),
                  Parameter('topics', value=['/chatter']))
    spin_until(executor, lambda: False, 0.5)
    assert sink.received['/chatter'] == [] and node.paused
    assert node.toggle_pause() is False
    assert spin_until(executor, lambda: len(sink.received['/chatter']) == 4)


@pytest.mark.parametrize('params, message', [
    ([], 'parameter bag'),
    ([Parameter('bag', value='/nowhere/bag')], 'no bag at /nowhere/bag'),
])
def test_player_bad_configuration(ros_context, params, message):
    with pytest.raises(BagError, match=message):
        BagPlayer(parameter_overrides=params)


@pytest.mark.shared_data
def test_a_ros1_bag_is_refused(ros_context, shared_data):
    with pytest.raises(BagError, match='ROS 1 bag cannot be played'):
        BagPlayer(parameter_overrides=[Parameter('bag', value=str(shared_data / 'robot_localization' / 'test1.bag'))])


def test_recorder_writes_what_it_received_with_the_publishers_qos(executor, tmp_path):
    import rclpy
    source = rclpy.create_node('source')
    executor.add_node(source)
    latched = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = source.create_publisher(String, '/status', latched)
    recorder = BagRecorder(parameter_overrides=[Parameter('out', value=str(tmp_path / 'rec')),
                                                Parameter('topics', value=['/status']),
                                                Parameter('storage', value='mcap')])
    executor.add_node(recorder)
    assert spin_until(executor, lambda: recorder.diagnostic_values()['recording_topics'] == 1)
    assert spin_until(executor, lambda: publisher.get_subscription_count() == 1)
    sent = [serialize_message(String(data=f'status {k}')) for k in range(20)]
    for data in sent:
        publisher.publish(data)
    assert spin_until(executor, lambda: recorder.counts['recorded'] == 20)
    recorder.close()
    with open_bag(tmp_path / 'rec') as bag:
        assert bag.storage == 'mcap'
        (topic,) = bag.topics
        assert [r.raw for r in bag.messages()] == sent
    assert (topic.name, topic.msgtype, topic.count) == ('/status', 'std_msgs/msg/String', 20)
    (offered,) = topic.qos
    assert (offered.reliability, offered.durability) == (QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)


def test_recorder_bad_configuration(ros_context, tmp_path):
    with pytest.raises(BagError, match='parameter topics'):
        BagRecorder(parameter_overrides=[Parameter('out', value=str(tmp_path / 'rec'))])
    with pytest.raises(BagError, match="storage 'zip'"):
        BagRecorder(parameter_overrides=[Parameter('out', value=str(tmp_path / 'rec')),
                                         Parameter('topics', value=['/a']), Parameter('storage', value='zip')])


def test_qos_overrides_file_replaces_the_recorded_profile(executor, tmp_path):
    make_bag(tmp_path / 'bag', n=2)
    overrides = tmp_path / 'qos.yaml'
    overrides.write_text('/chatter: {reliability: best_effort, depth: 3}\n/pose: {durability: volatile}\n')
    node = player(executor, tmp_path / 'bag', Parameter('qos_overrides_path', value=str(overrides)),
                  Parameter('wait_for_subscribers_s', value=0.0))
    qos = {p.topic_name: p.qos_profile for p in node.publishers if p.topic_name in ('/chatter', '/pose')}
    assert (qos['/chatter'].reliability, qos['/chatter'].depth) == (ReliabilityPolicy.BEST_EFFORT, 3)
    assert (qos['/pose'].reliability, qos['/pose'].durability) == \
           (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)


def test_a_bad_qos_overrides_file_is_one_error(ros_context, tmp_path):
    make_bag(tmp_path / 'bag', n=2)
    (tmp_path / 'qos.yaml').write_text('/chatter: {reliability: sometimes}\n')
    with pytest.raises(BagError, match="QoS override of /chatter: reliability 'sometimes'"):
        BagPlayer(parameter_overrides=[Parameter('bag', value=str(tmp_path / 'bag')),
                                       Parameter('qos_overrides_path', value=str(tmp_path / 'qos.yaml'))])
