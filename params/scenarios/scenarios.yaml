# `ar-tracking scenarios`: the aerial-refuelling study's five approaches, simulated, run through the demo's
# stack and judged against each scene's motion capture. Paths are relative to this file.
# The approach scenes hold the demo's targets at the same places (map at the origin, marker 7 at (0.2, 0, 0),
# the CAD tool at (-0.22, 0, 0)), so the demo graph fits; the overlay is left out (nothing looks at it here),
# and the scenes have no GPS: the fusion starts from the first marker pose.
graph: ../demo.launch.yaml
without: [overlay]
# Bag topics fed to the stack (mocap truth is kept for the report, not replayed).
inputs: [/camera/image_raw/compressed, /camera/camera_info, /imu/data_raw]
# The trackers' MarkerArrays: every target's pose, state and score per frame.
target_topics: [/markers/targets, /markers/tags/targets, /markerless/objects]
# The fusion's output: T_world_camera.
fused_topic: /fusion/odom
# tracker target name -> mocap body of the scenario
targets:
  marker_7: marker7
  map: map
  tool: tool
# In the study's order. `parameters` {node name: {parameter: value}} override the graph's for one approach
# (here: the markerless tracker's search range, which follows each approach's corridor); `duration_s`
# (optional) cuts an approach short.
approaches:
  straight_in:
    title: straight-in
    scenario: ../../bags/scenarios/straight_in.yaml
    parameters:
      markerless_tracker: {distance_m: [0.5, 3.2]}
  zigzag:
    title: zig-zag
    scenario: ../../bags/scenarios/zigzag.yaml
    parameters:
      # The camera swings across: the tool's motion relative to it changes by up to 2.2 mm and 0.18 deg from
      # one frame to the next (the demo's glide: 0.65 mm and 0.03 deg), which the demo's prior would resist.
      markerless_tracker: {distance_m: [0.5, 3.2], acceleration_sigma_m: 0.005, acceleration_sigma_deg: 0.3}
  boom_straight_in:
    title: boom-occluded straight-in
    scenario: ../../bags/scenarios/boom_straight_in.yaml
    parameters:
      markerless_tracker: {distance_m: [0.5, 3.2]}
  diagonal:
    title: diagonal
    scenario: ../../bags/scenarios/diagonal.yaml
    parameters:
      # 45-51 deg off the vertical, 0.8-3.1 m from the tool.
      markerless_tracker: {distance_m: [0.6, 3.3], longitude_deg: [-60.0, 60.0], latitude_deg: [-60.0, 60.0],
                           roll_deg: [-45.0, 45.0]}
  max_distance:
    title: max-distance
    scenario: ../../bags/scenarios/max_distance.yaml
    parameters:
      # Here marker 7 is 0.5 m wide at (0.55, 0, 0); the tool is 4-6 m away.
      marker_tracker: {default_size_m: 0.5}
      markerless_tracker: {distance_m: [3.5, 6.5]}
      fusion:
        vision_target_poses: [0.55, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
