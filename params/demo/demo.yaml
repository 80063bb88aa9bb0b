# `ar-tracking demo`: what it replays, through which graph, and which mocap body is each target's truth.
# Paths are relative to this file.
bag: ../../bags/demo
graph: ../demo.launch.yaml
# Bag topics fed to the stack (mocap truth is kept for the report, not replayed).
inputs: [/camera/image_raw/compressed, /camera/camera_info, /imu/data_raw, /gps/fix]
# The trackers' MarkerArrays: every target's pose, state and score per frame.
target_topics: [/markers/targets, /markers/tags/targets, /markerless/objects]
# tracker target name -> mocap body of the scenario
targets:
  marker_7: marker7
  map: map
  tool: tool
