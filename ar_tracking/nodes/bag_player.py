"""bag_player: publish the messages of a bag as recorded (raw CDR, nothing re-serialized).

Timing comes from the pure ``PlaybackClock``; with ``rate`` 0 the player publishes as fast
as the subscribers take the messages: every publisher is reliable and each message waits
for the acknowledgement of every matched reliable subscription before the next goes out.
"""
import os
import tempfile
import time
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)
from rosbags.interfaces import Qos, QosReliability

from ar_tracking.bag import BagError, common_qos, open_bag, qos_from_dict
from ar_tracking.bag.playback import MAX_RATE, PlaybackClock, select_topics, time_window
from ar_tracking.errors import nearest_name, read_yaml
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from msg_adapters.factory import rclpy_class
from msg_adapters.time import ns_to_clock

# In 'max' mode, how long one timer callback may publish before giving the executor back.
MAX_MODE_SLICE_NS = 20_000_000
# Shortest timer period (the timer API needs > 0).
MIN_PERIOD_NS = 1_000


# Fast DDS sends a reliable writer's heartbeat every 3 s and a reader answers after 5 ms, so
# waiting for acknowledgements paces a publisher at one message per 3 s (about 175 per s
# with only the writer side tuned). Measured here with both sides tuned: ~3500 acked String/s.
FAST_ACK_PROFILES = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <publisher profile_name="ar_tracking_fast_ack_writer" is_default_profile="true">
      <times><heartbeatPeriod><sec>0</sec><nanosec>200000</nanosec></heartbeatPeriod></times>
    </publisher>
    <subscriber profile_name="ar_tracking_fast_ack_reader" is_default_profile="true">
      <times><heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay></times>
    </subscriber>
  </profiles>
</dds>
"""


def use_fast_acknowledgements() -> None:
    """Make this process's Fast DDS writers and readers acknowledge promptly; call before rclpy.init().

    Leaves alone a process that runs another rmw or already names its own Fast DDS profiles.
    """
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return
    if os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') or os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE'):
        return
    path = Path(tempfile.gettempdir()) / 'ar_tracking_fast_ack_profiles.xml'
    if not path.exists() or path.read_text() != FAST_ACK_PROFILES:
        staging = path.with_suffix(f'.{os.getpid()}.tmp')
        staging.write_text(FAST_ACK_PROFILES)
        staging.replace(path)
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)


def to_rclpy_qos(qos: Qos) -> QoSProfile:
    """rosbags Qos -> rclpy QoSProfile (rosbags' enums carry the rmw values)."""
    history = HistoryPolicy(qos.history.value)
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history = HistoryPolicy.KEEP_LAST
    return QoSProfile(
        history=history, depth=max(int(qos.depth), 1),
        reliability=ReliabilityPolicy(qos.reliability.value),
        durability=DurabilityPolicy(qos.durability.value),
        liveliness=LivelinessPolicy(qos.liveliness.value),
        deadline=Duration(seconds=qos.deadline.sec, nanoseconds=qos.deadline.nsec),
        lifespan=Duration(seconds=qos.lifespan.sec, nanoseconds=qos.lifespan.nsec),
        liveliness_lease_duration=Duration(seconds=qos.liveliness_lease_duration.sec,
                                           nanoseconds=qos.liveliness_lease_duration.nsec),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def load_qos_overrides(path: str, bag) -> dict:
    """A YAML file ``{topic: {reliability: best_effort, depth: 5, ...}}`` of ``bag``'s topics, as rosbag2 takes it."""
    if not path:
        return {}
    overrides = read_yaml(path, BagError, 'QoS overrides') or {}
    if not isinstance(overrides, dict):
        raise BagError(f'QoS overrides {path}: expected a mapping of topic -> QoS fields')
    names = [t.name for t in bag.topics]
    for topic in overrides:
        if topic not in names:
            # A misspelt topic would leave the recorded profile in place without a word.
            raise BagError(f'{path}: QoS overrides: topic {topic} is not in the bag {bag.path}; '
                           f'{nearest_name(topic, names, "its topics")}')
    return overrides


class BagPlayer(DiagnosedNode):
    """Publishes a bag's topics with their recorded QoS; ``toggle_pause()`` pauses and resumes."""

    def __init__(self, **kwargs):
        super().__init__('bag_player', **kwargs)
        bag_path = declare(self, 'bag', '', 'Bag to play (rosbag2 folder, .db3 or .mcap)', read_only=True)
        rate = declare(self, 'rate', 1.0, 'Speed factor of recorded time; 0 = as fast as subscribers take',
                       low=0.0, high=MAX_RATE)
        self.loop = declare(self, 'loop', False, 'Start again at the end')
        start_offset_s = declare(self, 'start_offset_s', 0.0, 'Skip this much of the bag', low=0.0, high=1e9)
        duration_s = declare(self, 'duration_s', 0.0, 'Play only this long (bag time); 0 = to the end',
                             low=0.0, high=1e9)
        topics = declare(self, 'topics', Parameter.Type.STRING_ARRAY, 'Topics to play (wildcards); unset = all')
        exclude = declare(self, 'exclude', Parameter.Type.STRING_ARRAY, 'Topics not to play (wildcards)')
        clock_hz = declare(self, 'clock_hz', 0.0, 'Publish /clock at this rate; 0 = no clock', low=0.0, high=1000.0)
        self._wait_for_subscribers_s = declare(
            self, 'wait_for_subscribers_s', 0.0,
            'Before playing, wait up to this long until every topic has a subscriber', low=0.0, high=3600.0)
        self._ack_timeout_s = declare(self, 'ack_timeout_s', 10.0,
                                      'rate 0: longest wait for subscribers to acknowledge a message',
                                      low=0.01, high=3600.0)
        overrides_path = declare(self, 'qos_overrides_path', '', 'YAML of per-topic QoS overrides')
        start_paused = declare(self, 'start_paused', False, 'Start paused (toggle_pause() or space resumes)')
        self._exit_when_done = declare(
            self, 'exit_when_done', True,
            'Shut the ROS context down after the last message (in a one-process graph: ends the graph)')
        if not bag_path:
            raise BagError('bag_player: parameter bag (the bag to play) is not set')

        self.rate = rate or None
        self.reader = open_bag(bag_path)
        try:
            if self.reader.serialization != 'cdr':
                raise BagError(f'{bag_path}: a ROS 1 bag cannot be played (its messages are not CDR)')
            self._topics = select_topics(self.reader.topics, topics or (), exclude or ())
            self._window = time_window(self.reader.start_ns, self.reader.end_ns, start_offset_s, duration_s or None)
            overrides = load_qos_overrides(overrides_path, self.reader)
            self._pubs = {t.name: self._make_publisher(t, overrides) for t in self._topics}
        except BaseException:
            self.reader.close()
            raise
        self.published = {t.name: 0 for t in self._topics}
        self.done = False
        self.loops = 0
        self._records = None
        self._next = None
        self._bag_now_ns = self._window.start_ns or self.reader.start_ns or 0
        self._playback_clock = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._play_timer = self.create_timer(1.0, self._tick, clock=self._steady, autostart=False)
        self._clock_publisher = None
        if clock_hz > 0:
            self._clock_publisher = self.create_publisher(rclpy_class('rosgraph_msgs/msg/Clock'), '/clock', 10)
            self.create_timer(1.0 / clock_hz, self._publish_clock, clock=self._steady)
        self._start_paused = start_paused
        self._wait_deadline_ns = time.monotonic_ns() + round(self._wait_for_subscribers_s * 1e9)
        self._wait_timer = self.create_timer(0.02, self._start_when_subscribed, clock=self._steady)

    def _make_publisher(self, topic, overrides):
        qos = common_qos(list(topic.qos))
        if topic.name in overrides:
            qos = qos_from_dict(overrides[topic.name], qos, where=f'QoS override of {topic.name}')
        if self.rate is None and qos.reliability != QosReliability.RELIABLE:
            # Only reliable subscriptions acknowledge; a reliable publisher still serves best-effort ones.
            self.get_logger().info(f'{topic.name}: publishing reliable (recorded best effort) for rate max')
            qos = qos._replace(reliability=QosReliability.RELIABLE)
        try:
            message_class = rclpy_class(topic.msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            raise BagError(f'{self.reader.path}: topic {topic.name}: message type {topic.msgtype} '
                           f'is not installed for rclpy ({exc})') from exc
        return self.create_publisher(message_class, topic.name, to_rclpy_qos(qos))

    def messages_per_pass(self) -> int:
        """How many messages one pass through the bag (the window, the topics played) publishes."""
        return self.reader.count(list(self._pubs), self._window.start_ns, self._window.stop_ns)

    def _start_when_subscribed(self) -> None:
        waiting = [name for name, pub in self._pubs.items() if pub.get_subscription_count() == 0]
        if waiting and time.monotonic_ns() < self._wait_deadline_ns:
            return
        self._wait_timer.cancel()
        if waiting and self._wait_for_subscribers_s > 0:
            self.get_logger().warning(f'no subscriber after {self._wait_for_subscribers_s} s on '
                                      f'{", ".join(waiting)}; playing anyway')
        self._rewind()
        if self._start_paused:
            self._playback_clock.pause(time.monotonic_ns())
        else:
            self._schedule(0)

    def _rewind(self) -> None:
        self._records = self.reader.messages([t.name for t in self._topics],
                                             self._window.start_ns, self._window.stop_ns)
        self._next = next(self._records, None)
        first_ns = self._next.log_time_ns if self._next is not None else self._bag_now_ns
        if self._playback_clock is None:
            self._playback_clock = PlaybackClock(self.rate or 1.0, first_ns, time.monotonic_ns())
        else:
            self._playback_clock.restart(first_ns, time.monotonic_ns())
        if self._next is None:
            self._finish()

    def _schedule(self, delay_ns: int) -> None:
        self._play_timer.timer_period_ns = max(int(delay_ns), MIN_PERIOD_NS)
        self._play_timer.reset()

    def _tick(self) -> None:
        self._play_timer.cancel()
        if self.done or self._playback_clock.paused:
            return
        now = time.monotonic_ns()
        if self.rate is None:
            slice_end = now + MAX_MODE_SLICE_NS
            while self._next is not None and time.monotonic_ns() < slice_end:
                self._publish_next(wait_for_ack=True)
        else:
            while self._next is not None and self._playback_clock.wall_due_ns(self._next.log_time_ns) <= now:
                self._publish_next(wait_for_ack=False)
                now = time.monotonic_ns()
        if self._next is None:
            if not self.loop:
                self._finish()
                return
            self.loops += 1
            self._rewind()
            if self.done:
                return
        delay = 0 if self.rate is None else self._playback_clock.wall_due_ns(self._next.log_time_ns) - time.monotonic_ns()
        self._schedule(delay)

    def _publish_next(self, wait_for_ack: bool) -> None:
        record = self._next
        publisher = self._pubs[record.topic]
        self._bag_now_ns = record.log_time_ns
        publisher.publish(record.raw)
        if wait_for_ack and not publisher.wait_for_all_acked(Duration(seconds=self._ack_timeout_s)):
            self.counts['ack_timeouts'] += 1
            self.get_logger().warning(f'{record.topic}: not acknowledged by every subscriber within '
                                      f'{self._ack_timeout_s} s', throttle_duration_sec=5.0)
        self.published[record.topic] += 1
        self.counts['published'] += 1
        self._next = next(self._records, None)

    def _publish_clock(self) -> None:
        if self._playback_clock is not None and self.rate is not None:
            self._bag_now_ns = self._playback_clock.bag_now_ns(time.monotonic_ns())
        self._clock_publisher.publish(ns_to_clock(self._bag_now_ns))

    def toggle_pause(self) -> bool:
        """Pause or resume; True when now paused."""
        if self._playback_clock is None or self.done:
            self._start_paused = not self._start_paused
            return self._start_paused
        paused = self._playback_clock.toggle(time.monotonic_ns())
        if not paused:
            self._schedule(0)
        return paused

    @property
    def paused(self) -> bool:
        return self._start_paused if self._playback_clock is None else self._playback_clock.paused

    def _finish(self) -> None:
        self.done = True
        self.publish_diagnostics()
        if self._exit_when_done:
            self.context.try_shutdown()

    def diagnostic_values(self) -> dict:
        return {'paused': self.paused, 'loops': self.loops, 'done': self.done,
                'bag_time_s': round(self._bag_now_ns / 1e9, 3)}

    def destroy_node(self):
        self.reader.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(BagPlayer, args)
