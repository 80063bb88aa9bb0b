# The stack the demo replays its bag through (`ar-tracking demo`); also runnable live with
# `ar-tracking launch params/demo.launch.yaml --processes` next to `ar-tracking bag play bags/demo --rate 0.3`
# (at the recorded rate the stack needs more than 2 cores: README).
# Two marker trackers because the scene prints two dictionaries: a 4x4 ArUco marker and an
# AprilTag 36h11 map.
nodes:
  - executable: marker_tracker
    param_files: [marker_tracker.yaml]
    # The edge fits' covariance leaves out their bias on this camera's blurred JPEG frames: the
    # CornerFloor fitted on the simulator's straight-in frames (README, marker tracker).
    parameters: {dictionary: DICT_4X4_50, marker_ids: '7', default_size_m: 0.1, corner_refinement: edges,
                 corner_floor_sigma_px: 0.045, corner_scale_sigma_px: 0.02, corner_scale_inverse_px2: 1.0,
                 image_transport: compressed}
  - executable: marker_tracker
    name: tag_tracker
    # No param_files: marker_tracker.yaml's section is for a node named marker_tracker, and rcl would hand
    # none of it to this one.
    # AprilTag's corners on these frames: 0.12-0.3 px each and a 0.1-0.35 px radial error common to a
    # tag, correlated across the map's four tags: more than corner_sigma_px alone (README, marker tracker).
    parameters: {dictionary: DICT_APRILTAG_36h11, backend: apriltag, targets_file: $(dirname)/demo/tags_map.yaml,
                 corner_floor_sigma_px: 0.3, corner_scale_sigma_px: 0.4, image_transport: compressed}
    remaps: {markers/targets: markers/tags/targets}
  # The tool stands on the floor and the camera looks down on it, upright: the search covers views within
  # 35 deg of straight above (model z towards the camera), a camera roll of +-30 deg and 0.45-1.8 m.
  - executable: markerless_tracker
    param_files: [markerless_tracker.yaml]
    parameters:
      model_files: ['$(dirname)/../bags/meshes/tool.stl']
      model_names: [tool]
      reference_rpy_deg: [180.0, 0.0, 0.0]
      longitude_deg: [-35.0, 35.0]
      latitude_deg: [-35.0, 35.0]
      roll_deg: [-30.0, 30.0]
      distance_m: [0.45, 1.8]
      # Detection on every untracked frame, 3 of a search's candidates each (~0.06 s CPU; the frame a search
      # begins on also pays its template stages, ~0.15 s), the next frame going on with the rest: the small
      # tool, next to a marker map that outscores it at every template stage, is found from 1.8 m and again
      # after the outage without stalling a frame for a whole search. detect_min_score 0.75 with the default
      # detect_max_false_alarm (1e-8): whole searches on every 6th frame of the demo gave 27 poses in 75
      # frames, every one on the tool (24 within 2 % of the distance, 3 at 2.3-2.8 %), at false alarms of
      # 4e-10 and less; the next frame's refinement must confirm.
      detect_effort: fast
      detect_every_n_frames: 1
      detect_budget: 3
      detect_min_score: 0.75
      # The tool turns at most 0.72 deg a frame relative to the camera in this scenario (median 0.44), and that
      # turn changes by at most 0.03 deg from one frame to the next (its reference point's motion by 0.65 mm):
      # the camera glides. The prior's velocity, learnt while the base shows, carries the turn about the axis
      # through the end-on view, where the edges barely fix it.
      motion_sigma_deg: 1.0
      acceleration_sigma_m: 0.002
      acceleration_sigma_deg: 0.1
      image_transport: compressed
  - executable: imu_ekf
    param_files: [imu_ekf.yaml]
  - executable: fusion
    param_files: [fusion.yaml]
    parameters:
      vision_topics: ['/markers/marker_7/pose', '/markers/map/pose']
      vision_target_poses: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
  - executable: overlay
    param_files: [overlay.yaml]
    parameters:
      image_transport: compressed
      target_topics: ['/markers/targets', '/markers/tags/targets', '/markerless/objects']
      # Where the scene's targets are (as fusion knows them), drawn through the fused pose when unseen.
      # (size 0: axes and name only, for the CAD tool)
      world_targets: [marker_7, map, tool]
      world_target_poses: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                           -0.22, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
      world_target_sizes_m: [0.1, 0.18, 0.0]
