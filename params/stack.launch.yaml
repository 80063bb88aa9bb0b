# The whole tracking stack: `ar-tracking launch params/stack.launch.yaml [--processes]`.
# camera_capture publishes /camera/image_raw + /camera/camera_info (node-relative names under
# /camera); the other nodes resolve their relative topic names (camera/image_raw, imu/data_raw,
# markers/..., fusion/...) from the root namespace. Parameter files are relative to this file.
nodes:
  - executable: camera_capture
    namespace: /camera
    param_files: [camera_capture.yaml]
    respawn: true            # a camera that drops off the bus comes back
    respawn_delay: 2.0
  - executable: marker_tracker
    param_files: [marker_tracker.yaml]
  - executable: markerless_tracker
    param_files: [markerless_tracker.yaml]
  - executable: imu_ekf
    param_files: [imu_ekf.yaml]
  - executable: fusion
    param_files: [fusion.yaml]
  - executable: overlay
    param_files: [overlay.yaml]
