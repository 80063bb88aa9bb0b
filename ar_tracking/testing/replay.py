"""Deterministic in-process replay: publish one message, spin until the graph has taken it, repeat.

Publishing as fast as possible into reliable depth-N queues loses messages as soon as a
subscriber falls N behind. Here every publisher and subscription of the nodes under test is
instrumented (also those created later, from a callback): a publish first waits until DDS
discovery has matched the publisher with every in-graph subscription on its topic (with
compatible QoS), then adds one expected take to each; a callback adds one done take; the
harness spins the one executor until every expected take is done. That covers chains
(A -> B -> outputs) and timers too, so when ``publish()`` returns, the whole graph has settled.

Limits: only nodes handed to the harness are instrumented (other processes are not waited
for), and a node that publishes more messages in one callback than a subscriber's queue
depth loses them; the harness then says which subscription came up short instead of hanging.
"""
import time
from dataclasses import dataclass

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSCompatibility, QoSProfile, ReliabilityPolicy,
                       qos_check_compatible)
from tqdm import tqdm

from ar_tracking.errors import ArTrackingError
from msg_adapters.factory import rclpy_class

# Offers the strongest QoS, so it matches every subscription: reliable or best effort, volatile
# or transient local. Depth 1 suffices: one message is in flight at a time.
INPUT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def default_executor(context):
    """rclpy's C++ EventsExecutor where this rclpy has it (1.2 ms instead of 1.7 ms CPU per VGA frame
    through a relay), else the SingleThreadedExecutor. Both call the instrumented callbacks."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


class ReplayError(ArTrackingError):
    """The graph did not take what was published in time, or a topic's type is unknown."""


@dataclass(eq=False)  # identity: two taps with equal counts are still two subscriptions
class _Tap:
    """One in-graph subscription: how many messages it should have taken, and has."""
    sub: object
    node_name: str
    expected: int = 0
    taken: int = 0


class Replay:
    """The nodes on one executor, plus a harness node that publishes inputs and collects outputs.

    ``outputs`` is a list of topic names (the type is that of the graph's publisher on the
    topic) or a mapping topic -> type ('pkg/msg/Type' or class). With ``raw_outputs`` the
    collected messages are the serialized bytes (cheap for images). ``executor``: one of
    rclpy's single-threaded executors (default: ``default_executor``). Publishers and
    subscriptions the nodes create later (e.g. one per new target) are instrumented as
    they are created; ``close()`` takes the instrumentation off again.
    """

    def __init__(self, nodes, outputs=(), *, timeout_s: float = 10.0, raw_outputs: bool = False, context=None,
                 executor=None):
        self.nodes = list(nodes)
        self.timeout_s = timeout_s
        self._context = context if context is not None else self.nodes[0].context
        self._executor = executor if executor is not None else default_executor(self._context)
        self._harness = Node('replay_harness', context=self._context, start_parameter_services=False,
                             enable_rosout=False)
        self._taps = {}         # id(subscription) -> _Tap
        self._by_topic = {}     # resolved topic -> [_Tap]
        self._publishers = {}   # id(publisher) -> (publisher, ids of the taps it is matched with)
        self._receivers_of = {}  # id(publisher) -> its in-graph receivers
        self._inputs = {}       # topic as given -> harness publisher
        self._undo = []         # (object, attribute, original value or None to delete)
        self.outputs = {}
        for node in self.nodes + [self._harness]:
            self._executor.add_node(node)
            self._watch(node)
        for topic, msg_type in self._output_types(outputs).items():
            self._add_output(topic, msg_type, raw_outputs)

    # -- instrumentation ------------------------------------------------------------------
    def _patch(self, obj, attribute: str, value, restore) -> None:
        self._undo.append((obj, attribute, restore))
        setattr(obj, attribute, value)

    def _watch(self, node) -> None:
        """Tap what ``node`` has and will create."""
        for sub in node.subscriptions:
            self._tap_subscription(node, sub)
        for pub in node.publishers:
            self._tap_publisher(pub)
        create_publisher, create_subscription = node.create_publisher, node.create_subscription

        def created_publisher(*args, **kwargs):
            pub = create_publisher(*args, **kwargs)
            self._tap_publisher(pub)
            return pub

        def created_subscription(*args, **kwargs):
            sub = create_subscription(*args, **kwargs)
            self._tap_subscription(node, sub)
            return sub
        self._patch(node, 'create_publisher', created_publisher, None)
        self._patch(node, 'create_subscription', created_subscription, None)

    def _tap_subscription(self, node, sub) -> None:
        tap = _Tap(sub, node.get_fully_qualified_name())
        self._taps[id(sub)] = tap
        self._by_topic.setdefault(sub.topic_name, []).append(tap)
        self._receivers_of.clear()
        self._patch(sub, 'callback', _counting(sub, tap), sub.callback)

    def _tap_publisher(self, pub) -> None:
        self._publishers[id(pub)] = (pub, set())
        publish = pub.publish

        def expecting(msg):
            receivers = self._receivers(pub)
            self._await_matched(pub, receivers)
            for tap in receivers:
                tap.expected += 1
            publish(msg)
        self._patch(pub, 'publish', expecting, None)

    def _receivers(self, pub) -> list:
        """The in-graph subscriptions that get what ``pub`` publishes (cached until a subscription is added)."""
        receivers = self._receivers_of.get(id(pub))
        if receivers is None:
            receivers = self._receivers_of[id(pub)] = [
                tap for tap in self._by_topic.get(pub.topic_name, ())
                if qos_check_compatible(pub.qos_profile, tap.sub.qos_profile)[0] != QoSCompatibility.ERROR]
        return receivers

    def _await_matched(self, pub, receivers) -> None:
        """Wait for DDS discovery to match ``pub`` with each receiver, both ways, before its first message.

        DDS delivers nothing to a reader it has not matched yet, even when reliable. Discovery
        runs in the middleware's threads, so waiting needs no spinning (this may be inside a callback).
        """
        matched = self._publishers[id(pub)][1]
        if all(id(tap) in matched for tap in receivers):
            return
        deadline = time.monotonic() + self.timeout_s
        while True:
            writers = {id(tap): sum(1 for other, _ in self._publishers.values() if tap in self._receivers(other))
                       for tap in receivers}
            short = [tap for tap in receivers if tap.sub.get_publisher_count() < writers[id(tap)]]
            if pub.get_subscription_count() >= len(receivers) and not short:
                matched.update(id(tap) for tap in receivers)
                return
            if time.monotonic() > deadline:
                raise ReplayError(f'discovery incomplete after {self.timeout_s} s: the publisher on '
                                  f'{pub.topic_name} sees {pub.get_subscription_count()} of {len(receivers)} '
                                  'subscriptions' + ''.join(f'; {tap.node_name} sees {tap.sub.get_publisher_count()}'
                                                            f' of {writers[id(tap)]} publishers' for tap in short))
            time.sleep(0.002)

    # -- set-up ---------------------------------------------------------------------------
    def _graph_publishers(self):
        return [pub for node in self.nodes for pub in node.publishers]

    def _output_types(self, outputs) -> dict:
        if isinstance(outputs, dict):
            return {self._harness.resolve_topic_name(t): _msg_class(m) for t, m in outputs.items()}
        types = {}
        for topic in outputs:
            resolved = self._harness.resolve_topic_name(topic)
            found = [pub for pub in self._graph_publishers() if pub.topic_name == resolved]
            if not found:
                raise ReplayError(f'output {resolved}: no node under test publishes it; give its type '
                                  f"as outputs={{'{resolved}': 'pkg/msg/Type'}}")
            types[resolved] = found[0].msg_type
        return types

    def _add_output(self, topic: str, msg_type, raw: bool) -> None:
        # Same reliability and durability as the graph's publisher, so the two always match.
        offered = next((pub.qos_profile for pub in self._graph_publishers() if pub.topic_name == topic), None)
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                         reliability=offered.reliability if offered else ReliabilityPolicy.RELIABLE,
                         durability=offered.durability if offered else DurabilityPolicy.VOLATILE)
        collected = self.outputs.setdefault(topic, [])
        self._harness.create_subscription(msg_type, topic, collected.append, qos, raw=raw)

    # -- running --------------------------------------------------------------------------
    def publish(self, topic: str, msg, msgtype=None) -> None:
        """Publish one message (a message object, or serialized bytes with ``msgtype``) and settle."""
        pub = self._inputs.get(topic)
        if pub is None:
            resolved = self._harness.resolve_topic_name(topic)
            if isinstance(msg, (bytes, bytearray, memoryview)):
                if msgtype is None:
                    raise ReplayError(f'input {resolved}: serialized bytes need their msgtype')
                msg_type = _msg_class(msgtype)
            else:
                msg_type = type(msg)
            pub = self._inputs[topic] = self._harness.create_publisher(msg_type, resolved, INPUT_QOS)
        pub.publish(bytes(msg) if isinstance(msg, (bytearray, memoryview)) else msg)
        self.settle()

    def settle(self) -> None:
        """Spin until every in-graph subscription has taken everything published to it."""
        deadline = None
        while True:
            pending = [tap for tap in self._taps.values() if tap.taken < tap.expected]
            if not pending:
                return
            now = time.monotonic()
            deadline = deadline or now + self.timeout_s
            if now > deadline:
                raise ReplayError('graph did not settle within {} s: {}'.format(self.timeout_s, '; '.join(
                    f'{t.node_name} took {t.taken} of {t.expected} on {t.sub.topic_name}' for t in pending)))
            self._executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Take the instrumentation off (the nodes may go on into another Replay) and free the harness."""
        for obj, attribute, restore in reversed(self._undo):
            if restore is None:
                delattr(obj, attribute)
            else:
                setattr(obj, attribute, restore)
        self._undo.clear()
        self._executor.shutdown()
        self._harness.destroy_node()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _counting(sub, tap: _Tap):
    callback = sub.callback
    if sub._callback_type is sub.CallbackType.WithMessageInfo:
        def counted(msg, info):
            try:
                return callback(msg, info)
            finally:
                tap.taken += 1
    else:
        def counted(msg):
            try:
                return callback(msg)
            finally:
                tap.taken += 1
    return counted


def _msg_class(msg_type):
    if not isinstance(msg_type, str):
        return msg_type
    try:
        return rclpy_class(msg_type)
    except (ValueError, ImportError, AttributeError):
        raise ReplayError(f'message type {msg_type!r} is not a package/msg/Type this rclpy has') from None


def replay_through(nodes, messages, outputs, *, timeout_s: float = 10.0, raw_outputs: bool = False,
                   progress: bool = False) -> dict:
    """Publish ``messages`` ((topic, msg) or (topic, bytes, msgtype)) one at a time through ``nodes``.

    Returns the messages collected per output topic (resolved names), in arrival order.
    """
    with Replay(nodes, outputs, timeout_s=timeout_s, raw_outputs=raw_outputs) as replay:
        for item in tqdm(messages, desc='replay', unit='msg', disable=not progress):
            replay.publish(*item)
        return replay.outputs


def replay_bag(nodes, records, outputs, *, topics=None, remap=None, **kwargs) -> dict:
    """Replay records of ``ar_tracking.bag.open_bag(...).messages()`` as serialized bytes.

    ``remap`` maps a recorded topic to the topic it is published on; ``topics`` limits the
    recorded topics replayed.
    """
    remap = remap or {}
    messages = ((remap.get(r.topic, r.topic), r.raw, r.msgtype) for r in records
                if topics is None or r.topic in topics)
    return replay_through(nodes, messages, outputs, **kwargs)
