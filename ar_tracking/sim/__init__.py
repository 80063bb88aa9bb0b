"""Scenario simulator: scenario YAML -> scene, trajectories, rendered frames, IMU, GPS, mocap.

Pure (no rclpy); ``ar_tracking.sim.bag_output`` writes the bag. See doc/readme/simulator.md.
"""
from ar_tracking.sim.scenario import NS, Scenario, ScenarioError
from ar_tracking.sim.scene import FrameTruth, render_frame
from ar_tracking.sim.trajectory import Trajectory, TrajectoryError, look_at

__all__ = ['NS', 'Scenario', 'ScenarioError', 'FrameTruth', 'render_frame', 'Trajectory', 'TrajectoryError', 'look_at']
