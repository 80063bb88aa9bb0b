marker_tracker:
  ros__parameters:
    dictionary: DICT_4X4_50
    backend: aruco                 # or apriltag (AprilTag dictionaries only)
    corner_refinement: subpix      # or edges (more accurate, see the README), contour, apriltag, none
    quad_decimate: 1.0
    default_size_m: 0.1
    marker_sizes: ""               # e.g. "3:0.05,7:0.2"
    marker_ids: ""                 # empty: every id not in a map
    unknown_ids: ignore            # or report
    targets_file: ""               # e.g. params/markers/example_map.yaml
    image_is_rectified: false
    image_transport: raw           # or compressed
    image_best_effort: false       # true: best-effort image subscription
    ambiguity_memory_frames: 10.0
    inlier_threshold_px: 3.0
    continuity_timeout_s: 0.5
    corner_sigma_px: 0.2
    pool_corner_noise: false
    corner_shrink_offset_px: 0.0   # subpix inward pull = offset + inverse / side_px, undone before the pose;
    corner_shrink_inverse_px2: 0.0 #   fit per camera (CornerShrink.fit); simulator: 0.058, 7.7, 0.068
    corner_shrink_sigma_px: 0.0
    corner_floor_sigma_px: 0.0     # corner error the refinement's covariance leaves out: floor^2 I +
    corner_scale_sigma_px: 0.0     #   (scale + scale_inverse / side_px)^2 radial; simulator, edges: 0.045,
    corner_scale_inverse_px2: 0.0  #   0.02, 1.0 (see the README)
    edge_offset_sigma_px: 0.0      # edge-line corner model (corner_refinement edges), 0: off
    edge_offset_aligned_px: 0.0
    edge_end_sigma_px: 0.0
    edge_end_aligned_px: 0.0
    flow_max_frames: 3
    sync_slop_ms: 0.0
    sync_max_wait_ms: 200.0
    publish_debug_image: false
    diagnostics_period_s: 1.0
