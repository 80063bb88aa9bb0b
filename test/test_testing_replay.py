"""The deterministic replay harness, with real relay nodes over real DDS in this worker's domain."""
import threading
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32, String

from ar_tracking.bag import BagWriter, open_bag
from ar_tracking.nodes.relay import RelayNode
from ar_tracking.testing.replay import Replay, ReplayError, default_executor, replay_through

pytestmark = pytest.mark.ros

COUNT = 1000
NAIVE_DEPTH = 100


def relay(name: str, source: str, target: str, *params: str) -> RelayNode:
    args = ['--ros-args', '-r', f'__node:={name}', '-r', f'input:={source}', '-r', f'output:={target}']
    for param in params:
        args += ['-p', param]
    return RelayNode(cli_args=args)


def naive_received(count: int) -> int:
    """What a spin-in-a-thread, publish-in-a-loop test gets through a relay (reliable, depth 100)."""
    node = relay('relay_naive', '/naive/in', '/naive/out', f'qos_depth:={NAIVE_DEPTH}')
    io = Node('naive_io')
    qos = QoSProfile(depth=NAIVE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    pub = io.create_publisher(String, '/naive/in', qos)
    received = []
    io.create_subscription(String, '/naive/out', received.append, qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(io)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin)
    spinner.start()
    deadline = time.monotonic() + 10
    while (pub.get_subscription_count() < 1 or node._pub.get_subscription_count() < 1) \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    for k in range(count):
        pub.publish(String(data=str(k)))
    seen, quiet_since = -1, time.monotonic()
    while time.monotonic() - quiet_since < 1.0:
        if len(received) != seen:
            seen, quiet_since = len(received), time.monotonic()
        time.sleep(0.01)
    stop.set()
    spinner.join()
    executor.shutdown()
    node.destroy_node()
    io.destroy_node()
    return len(received)


def test_1000_messages_through_a_relay_all_arrive_in_order(ros_context, record_property):
    node = relay('relay', '/in', '/out', f'qos_depth:={NAIVE_DEPTH}')
    sent = [String(data=f'message {k}') for k in range(COUNT)]
    outputs = replay_through([node], [('/in', msg) for msg in sent], ['/out'])
    assert [m.data for m in outputs['/out']] == [m.data for m in sent]
    node.destroy_node()
    # The baseline the harness replaces, measured for the record (how many it loses varies
    # with the load on the machine, so it is reported, not asserted).
    naive = naive_received(COUNT)
    record_property('naive_received', naive)
    print(f'naive publish loop: {naive}/{COUNT} received, harness: {COUNT}/{COUNT}')


@pytest.mark.parametrize('executor', [default_executor, SingleThreadedExecutor],
                         ids=['default_executor', 'SingleThreadedExecutor'])
def test_a_chain_settles_before_the_next_message(ros_context, executor):
    # Each publish returns only once both relays and the collector took the message, so the
    # collected count grows by exactly one per step.
    first = relay('first', '/chain/in', '/chain/mid', 'message_type:=std_msgs/msg/Int32')
    second = relay('second', '/chain/mid', '/chain/out', 'message_type:=std_msgs/msg/Int32')
    with Replay([first, second], ['/chain/out', '/chain/mid'], executor=executor(context=ros_context)) as replay:
        for k in range(50):
            replay.publish('/chain/in', Int32(data=k))
            assert [m.data for m in replay.outputs['/chain/out']] == list(range(k + 1))
        assert [m.data for m in replay.outputs['/chain/mid']] == list(range(50))
    first.destroy_node()
    second.destroy_node()


def test_a_bag_replays_as_recorded(replay, tmp_path):
    path = tmp_path / 'strings'
    with BagWriter(path) as bag:
        bag.add_topic('/recorded', 'std_msgs/msg/String')
        bag.add_topic('/other', 'std_msgs/msg/Int32')
        for k in range(30):
            bag.write('/recorded', 1000 + k, String(data=f'frame {k}'))
            bag.write('/other', 1000 + k, Int32(data=k))
    node = relay('relay', '/in', '/out')
    outputs = replay([node], path, {'/out': 'std_msgs/msg/String'}, topics={'/recorded'},
                     remap={'/recorded': '/in'}, raw_outputs=True)
    recorded = [r.raw for r in open_bag(path).messages() if r.topic == '/recorded']
    assert len(recorded) == 30
    assert outputs['/out'] == recorded
    node.destroy_node()


class Burst(Node):
    """Publishes ``burst`` messages per input into a depth-2 queue: more than it can hold."""

    def __init__(self, burst: int):
        super().__init__('burst')
        self.burst = burst
        self.pub = self.create_publisher(Int32, '/burst/out', 2)
        self.create_subscription(Int32, '/burst/in', self.on_input, 10)

    def on_input(self, msg):
        for k in range(self.burst):
            self.pub.publish(Int32(data=k))


class Lazy(Node):
    """Creates its output publisher on the first input, as trackers do per newly seen target."""

    def __init__(self):
        super().__init__('lazy')
        self.pub = None
        self.create_subscription(Int32, '/lazy/in', self.on_input, 10)

    def on_input(self, msg):
        if self.pub is None:
            self.pub = self.create_publisher(Int32, '/lazy/out', 10)
        self.pub.publish(Int32(data=msg.data * 2))


def test_publishers_created_in_a_callback_lose_nothing_and_a_node_can_be_replayed_again(ros_context):
    node = Lazy()
    for run in range(2):
        with Replay([node], {'/lazy/out': 'std_msgs/msg/Int32'}) as replay:
            for k in range(5):
                replay.publish('/lazy/in', Int32(data=k))
                assert [m.data for m in replay.outputs['/lazy/out']] == [2 * j for j in range(k + 1)], run
    node.destroy_node()


def test_a_graph_that_loses_messages_is_an_error_not_a_hang(ros_context):
    # The collector subscribes with KEEP_ALL, but the node's own depth-2 writer history
    # cannot hold a burst of 200 before anyone takes them.
    node = Burst(200)
    sink = Node('sink')
    sink.create_subscription(Int32, '/burst/out', lambda msg: None, 2)
    with Replay([node, sink], timeout_s=3.0) as replay:
        with pytest.raises(ReplayError, match=r'/sink took \d+ of 200 on /burst/out'):
            replay.publish('/burst/in', Int32(data=0))
    node.destroy_node()
    sink.destroy_node()


def test_outputs_of_unknown_type_and_untyped_bytes_are_refused(ros_context):
    node = relay('relay', '/in', '/out')
    with pytest.raises(ReplayError, match="output /nowhere: no node under test publishes it"):
        Replay([node], ['/nowhere'])
    with Replay([node], ['/out']) as replay:
        with pytest.raises(ReplayError, match='serialized bytes need their msgtype'):
            replay.publish('/in', b'\x00\x01\x00\x00')
        with pytest.raises(ReplayError, match="'custom_msgs/msg/Thing' is not a package/msg/Type"):
            replay.publish('/in', b'\x00\x01\x00\x00', 'custom_msgs/msg/Thing')
    node.destroy_node()
