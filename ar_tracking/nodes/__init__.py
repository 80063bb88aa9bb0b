"""ROS 2 nodes: each wires topics, parameters, timers and diagnostics to a pure core."""
