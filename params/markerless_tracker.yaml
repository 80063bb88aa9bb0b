markerless_tracker:
  ros__parameters:
    model_files: ['bags/meshes/tool.stl', 'bags/meshes/slot.ply']
    model_names: ['tool', 'slot']
    units: m
    scale: 1.0
    template_width_m: 0.0
    min_score: 0.5
    detect_min_score: 0.75
    max_false_alarm: 0.001
    detect_max_false_alarm: 1.0e-08
    turn_check_every_n_frames: 15
    detect_every_n_frames: 20
    detect_budget: 0
    detect_effort: fast
    motion_sigma_m: 0.02
    motion_sigma_deg: 2.0
    acceleration_sigma_m: 0.005
    acceleration_sigma_deg: 0.5
    longitude_deg: [-30.0, 30.0]
    latitude_deg: [-30.0, 30.0]
    roll_deg: [-180.0, 180.0]
    distance_m: [0.8, 2.5]
    reference_rpy_deg: [0.0, 0.0, 0.0]
    view_step_deg: 20.0
    cache_dir: ''
    sync_slop_ms: 0.0
    sync_max_wait_ms: 200.0
    publish_debug_image: false
    image_transport: raw
    image_best_effort: false
    diagnostics_period_s: 1.0
