# overlay: burns the trackers' targets, CAD wireframes, measurements and status into the frames.
overlay:
  ros__parameters:
    image_topic: /camera/image_raw
    camera_info_topic: /camera/camera_info
    image_transport: raw             # or compressed (subscribes <image_topic>/compressed)
    target_topics: ['/markers/targets', '/markerless/objects']
    fused_topic: /fusion/odom
    max_wait_ms: 200.0
    jpeg_quality: 90
    low_light_assist: false
    axes_length_m: 0.05
    show_hidden_edges: true
    measure_pairs: ['']              # e.g. ['tool:slot']
    world_targets: ['']              # targets with a known world pose, drawn through the fused pose
    world_target_poses: [0.0]        #   x y z qx qy qz qw per world target
    world_target_sizes_m: [0.0]      #   outline size per world target
    fused_max_age_ms: 50.0
    diagnostics_period_s: 1.0
