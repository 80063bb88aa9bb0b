"""Start a node graph described in YAML (ros2 launch is not installable here).

``graph`` parses and checks the YAML, ``supervisor`` runs one process per node; both are
pure. ``in_process`` runs the whole graph on one rclpy executor.
"""
from ar_tracking.launch.graph import Graph, GraphError, NodeSpec, load_graph  # noqa: F401
