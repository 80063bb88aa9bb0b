# camera_capture: frames from a device, a video file or an image folder as image_raw + camera_info.
/**:
  ros__parameters:
    source: "0"                          # device index or /dev/videoN, video file, image folder or glob
    source_kind: auto                    # auto | device | video | images
    fps: 30.0                            # requested rate (device setting and publish timer)
    width: 640                           # device frame size; 0 keeps the driver default
    height: 480
    pixel_format: MJPG                   # device FourCC (MJPG, YUYV); empty keeps the default
    loop: false                          # restart a video file or image folder at its end
    encoding: bgr8                       # bgr8 | rgb8 | mono8
    frame_id: camera_optical_frame       # REP 103 optical frame
    camera_name: camera
    camera_info_url: ""                  # file:///path.yaml or package://pkg/path.yaml; empty: $ROS_HOME/camera_info/<camera_name>.yaml
    reliable: false                      # true: reliable QoS instead of sensor-data best effort
    qos_depth: 5
    publish_rect: false                  # also publish image_rect
    publish_compressed: false            # also publish image_raw/compressed (JPEG)
    jpeg_quality: 90
    hil_model_url: ""                    # file:// HIL model (calibrate hil): publish image_hil
    reconnect_initial_s: 0.1             # backoff before the first reopen of a lost source, doubling ...
    reconnect_max_s: 5.0                 # ... up to this
    diagnostics_period_s: 1.0
