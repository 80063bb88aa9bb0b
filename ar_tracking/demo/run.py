"""Run a node graph over a bag in this process, deterministically, and keep what it published.

The graph file is the launcher's (``ar-tracking launch``), so the demo runs the very nodes
and parameters a user would launch; the bag is fed through the replay harness (publish one
message, spin until every node has taken it), so nothing is dropped and the result is the
same on every run and machine.
"""
import dataclasses
import os
import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from tqdm import tqdm

from ar_tracking.bag import open_bag
from ar_tracking.evaluation.trajectory import Trajectory
from ar_tracking.launch.graph import GraphError, check_parameters, load_graph
from ar_tracking.launch.in_process import node_class
from ar_tracking.testing.replay import Replay
from ar_tracking.testing.ros_domain import claim_free_domain
from msg_adapters.factory import rclpy_class
from msg_adapters.markers import marker_array_to_targets
from msg_adapters.pose import odometry_to_state

IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')


@dataclass
class RunOutput:
    """Per output topic, (arrival perf_counter_ns, message) in arrival order; per input image stamp,
    the perf_counter_ns at which it was published."""
    messages: dict = field(default_factory=lambda: defaultdict(list))
    image_published_ns: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    published: int = 0

    def tracker_trajectories(self, topics) -> dict:
        """name -> Trajectory of T_camera_model from the trackers' MarkerArrays on ``topics``: the model
        frame where a mesh is attached; lost targets are left out."""
        series = {}
        for topic in topics:
            for _, msg in self.messages.get(topic, []):
                for target in marker_array_to_targets(msg):
                    if target.T_camera_target is None or target.state == 'lost':
                        continue
                    T = target.T_camera_target @ target.extra.get('T_target_model', np.eye(4))
                    stamps, poses, scores = series.setdefault(target.name, ([], [], []))
                    stamps.append(target.stamp_ns)
                    poses.append(T)
                    scores.append(target.score)
        return {name: Trajectory.from_matrices(s, p, scores=sc, name=name) for name, (s, p, sc) in series.items()}

    def odometry_trajectory(self, topic: str, name: str = 'fused') -> Trajectory:
        """The poses of the Odometry messages on ``topic`` (e.g. the fusion's T_world_camera)."""
        states = [odometry_to_state(msg) for _, msg in self.messages.get(topic, [])]
        return Trajectory.from_matrices([s.pose.stamp_ns for s in states], [s.pose.T for s in states], name=name)


class _Collector(Node):
    """Subscribes the outputs and timestamps each arrival: the harness then waits for it like any node."""

    def __init__(self, outputs: dict, sink: dict, context):
        super().__init__('demo_collector', context=context, start_parameter_services=False)
        for topic, typename in outputs.items():
            self.create_subscription(rclpy_class(typename), topic,
                                     lambda msg, t=topic: sink[t].append((time.perf_counter_ns(), msg)), 100)


def run_graph_over_bag(graph_path, bag_path, outputs: dict, *, topics=None, parameters=None, without=(),
                       progress: bool = True, timeout_s: float = 30.0, header_stamp_of=None) -> RunOutput:
    """Feed ``bag_path`` (only ``topics`` if given) through the graph; collect ``outputs`` {topic: type}.

    ``parameters`` {node name: {parameter: value}} override the graph's and the nodes named in
    ``without`` are left out, so one graph serves several set-ups. ``header_stamp_of(record)``
    gives an image record's header stamp, to time the pipeline from the moment each frame enters it.
    """
    graph = load_graph(graph_path)
    specs = graph_with_parameters(graph, parameters or {}, without)
    classes = [node_class(spec.executable) for spec in specs]
    bag = open_bag(bag_path)
    wanted = [t.name for t in bag.topics if topics is None or t.name in topics]
    total = sum(t.count for t in bag.topics if t.name in wanted)
    result = RunOutput()
    # A private domain on localhost: no other ROS traffic can enter the result.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=claim_free_domain(), signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    try:
        for spec, cls in zip(specs, classes):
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


def graph_with_parameters(graph, parameters: dict, without=()) -> list:
    """The graph's node specs with ``parameters`` {node name: {parameter: value}} over their own,
    less the nodes named in ``without``."""
    by_name = {spec.name: spec for spec in graph.nodes}
    unknown = sorted((set(parameters) | set(without)) - set(by_name))
    if unknown:
        raise GraphError(f'{graph.path}: no node named {", ".join(unknown)} (nodes: {", ".join(by_name)})')
    left_out = sorted(set(parameters) & set(without))
    if left_out:
        raise GraphError(f'parameters for node {", ".join(left_out)}, which is left out '
                         f'(without: {", ".join(without)})')
    return [dataclasses.replace(spec, parameters={**spec.parameters, **check_parameters(
                spec.executable, parameters.get(spec.name, {}), f'node {spec.name}')})
            for spec in graph.nodes if spec.name not in without]
