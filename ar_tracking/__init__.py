"""ar_tracking: AR tracking stack for remote handling (ROS 2 Jazzy, Python).

Subpackages named by domain hold pure cores (no rclpy); ``ar_tracking.nodes``
wires them to topics; ``msg_adapters`` is the one place that touches message fields.
"""
__version__ = '0.1.0'
