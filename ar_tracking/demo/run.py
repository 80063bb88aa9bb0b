"""Run a node graph over a bag in this process, deterministically, and keep what it published.

The graph file is the launcher's (``ar-tracking launch``), so the demo runs the very nodes
and parameters a user would launch; the bag is fed through the replay harness (publish one
message, spin until every node has taken it), so nothing is dropped and the result is the
same on every run and machine.
"""
import time
from collections import defaultdict
from dataclasses import dataclass, field

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from tqdm import tqdm

from ar_tracking.bag import open_bag
from ar_tracking.launch.graph import load_graph
from ar_tracking.launch.in_process import node_class
from ar_tracking.testing.replay import Replay
from msg_adapters.factory import rclpy_class

IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')


@dataclass
class RunOutput:
    """Per output topic, (arrival perf_counter_ns, message) in arrival order; per input image stamp,
    the perf_counter_ns at which it was published."""
    messages: dict = field(default_factory=lambda: defaultdict(list))
    image_published_ns: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    published: int = 0


class _Collector(Node):
    """Subscribes the outputs and timestamps each arrival: the harness then waits for it like any node."""

    def __init__(self, outputs: dict, sink: dict, context):
        super().__init__('demo_collector', context=context, start_parameter_services=False)
        for topic, typename in outputs.items():
            self.create_subscription(rclpy_class(typename), topic,
                                     lambda msg, t=topic: sink[t].append((time.perf_counter_ns(), msg)), 100)


def run_graph_over_bag(graph_path, bag_path, outputs: dict, *, topics=None, progress: bool = True,
                       timeout_s: float = 30.0, header_stamp_of=None) -> RunOutput:
    """Feed ``bag_path`` (only ``topics`` if given) through the graph; collect ``outputs`` {topic: type}.

    ``header_stamp_of(record)`` gives an image record's header stamp, to time the pipeline from
    the moment each frame enters it.
    """
    graph = load_graph(graph_path)
    classes = [node_class(spec.executable) for spec in graph.nodes]
    bag = open_bag(bag_path)
    wanted = [t.name for t in bag.topics if topics is None or t.name in topics]
    total = sum(t.count for t in bag.topics if t.name in wanted)
    result = RunOutput()
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    try:
        for spec, cls in zip(graph.nodes, classes):
            nodes.append(cls(cli_args=spec.ros_args(), context=context))
        collector = _Collector(outputs, result.messages, context)
        with Replay(nodes + [collector], timeout_s=timeout_s, context=context) as replay:
            nodes.append(collector)
            for record in tqdm(bag.messages(topics=wanted), total=total, desc='replay', unit='msg',
                               disable=not progress):
                if record.msgtype in IMAGE_TYPES and header_stamp_of is not None:
                    result.image_published_ns[header_stamp_of(record)] = time.perf_counter_ns()
                replay.publish(record.topic, record.raw, record.msgtype)
                result.published += 1
        result.diagnostics = {node.get_name(): dict(node.counts) for node in nodes if hasattr(node, 'counts')}
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return result
