"""What a tracker says about one target in one frame; the overlay, fusion and evaluation read it."""
from dataclasses import dataclass, field

import numpy as np

TRACKING_STATES = ('searching', 'tracking', 'lost')


@dataclass
class TrackedTarget:
    """One target (a marker, a marker map, a CAD object) seen in one camera frame.

    ``T_camera_target`` is the pose of the target's reference frame in the camera optical
    frame (metres). ``covariance`` is 6x6 in ROS order (x, y, z, rot_x, rot_y, rot_z), the
    rotation part as a small rotation about the camera axes, or None when unknown.
    """
    name: str
    stamp_ns: int
    T_camera_target: np.ndarray | None
    covariance: np.ndarray | None = None
    target_id: int = -1
    size_m: float = 0.0
    score: float = 1.0
    state: str = 'tracking'
    source: str = 'vision'
    # Pixel outline (N, 2) where the tracker has one (marker corners, in OpenCV order and convention).
    corners_px: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.state not in TRACKING_STATES:
            raise ValueError(f'target {self.name!r}: state {self.state!r} is not one of {TRACKING_STATES}')
