bag_recorder:
  ros__parameters:
    out: ''                     # required: bag folder to create
    topics: ['/camera/image_raw/compressed', '/camera/camera_info', '/imu/data_raw', '/gps/fix']
    storage: sqlite3            # or mcap
    discovery_period_s: 0.1
    diagnostics_period_s: 1.0
