rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    ar_tracking.camera_info: "image_width: 640\nimage_height: 480\ncamera_name: sim_640x480\n\
      camera_matrix:\n  rows: 3\n  cols: 3\n  data: [525.0, 0.0, 319.5, 0.0, 525.0,
      239.5, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n\
      \  rows: 1\n  cols: 5\n  data: [-0.12, 0.05, 0.0005, -0.0003, 0.0]\nrectification_matrix:\n\
      \  rows: 3\n  cols: 3\n  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n\
      projection_matrix:\n  rows: 3\n  cols: 4\n  data: [525.0, 0.0, 319.5, 0.0, 0.0,
      525.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]\n"
    ar_tracking.scenario: "# Approach 1 of the aerial-refuelling study: straight in
      along the target's normal, 3 m -> 0.6 m.\nname: straight_in\nduration_s: 10\n\
      seed: 1\ncamera:\n  info: ../cameras/sim_640x480.yaml\n  rate_hz: 15\n  noise:
      {gaussian_sigma: 0.006, shot_full_well: 4000}\n  trajectory:\n    waypoints:\n\
      \      - {t_s: 0, position: [0.0, 0.0, 3.0], look_at: [0, 0, 0], up: [0, 1,
      0]}\n      - {t_s: 10, position: [0.0, 0.0, 0.6], look_at: [0, 0, 0], up: [0,
      1, 0]}\nobjects: &targets\n  - name: map\n    type: marker_map\n    dictionary:
      DICT_APRILTAG_36h11\n    grid: {cols: 2, rows: 2, size_m: 0.08, gap_m: 0.02}\n\
      \  - {name: marker7, type: marker, dictionary: DICT_4X4_50, id: 7, size_m: 0.1,
      pose: {position: [0.2, 0.0, 0.0]}}\n  - name: tool\n    type: mesh\n    mesh:
      ../meshes/tool.stl\n    color: [0.75, 0.45, 0.25]\n    texture: {cell_m: 0.015,
      contrast: 0.5}\n    pose: {position: [-0.22, 0.0, 0.0]}\nimu: {rate_hz: 200,
      T_CI_m: [0.03, 0.0, -0.02], R_CI_rpy_deg: [0, 0, 90],\n      gyro_noise_density:
      1.7e-4, gyro_random_walk: 2.0e-5, accel_noise_density: 2.0e-3, accel_random_walk:
      3.0e-3}\nmocap: {rate_hz: 100}\n"
    ar_tracking.scenario_file: straight_in.yaml
    ar_tracking.seed: '1'
  duration:
    nanoseconds: 9995000000
  files:
  - duration:
      nanoseconds: 9995000000
    message_count: 6300
    path: straight_in.db3
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 6300
  relative_file_paths:
  - straight_in.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 150
    topic_metadata:
      name: /camera/image_raw/compressed
      offered_qos_profiles: ''
      serialization_format: cdr
      type: sensor_msgs/msg/CompressedImage
      type_description_hash: 
        RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a
  - message_count: 150
    topic_metadata:
      name: /camera/camera_info
      offered_qos_profiles: ''
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 2000
    topic_metadata:
      name: /imu/data_raw
      offered_qos_profiles: ''
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 1000
    topic_metadata:
      name: /mocap/camera/pose
      offered_qos_profiles: ''
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 1000
    topic_metadata:
      name: /mocap/map/pose
      offered_qos_profiles: ''
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 1000
    topic_metadata:
      name: /mocap/marker7/pose
      offered_qos_profiles: ''
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 1000
    topic_metadata:
      name: /mocap/tool/pose
      offered_qos_profiles: ''
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  version: 8
