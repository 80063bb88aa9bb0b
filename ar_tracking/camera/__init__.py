"""Camera model (pinhole + distortion) and the ROS calibration YAML format."""
from ar_tracking.camera.model import CameraModel, CameraModelError, load_camera_yaml, save_camera_yaml  # noqa: F401
