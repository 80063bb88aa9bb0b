"""The debug picture: marker outlines (carried ones in orange), ids and target axes."""
import cv2
import numpy as np

from ar_tracking.markers.pose import IdealPinhole

DETECTED_BGR = (0, 220, 0)
CARRIED_BGR = (0, 140, 255)


def draw_frame(image: np.ndarray, detections, targets, pinhole: IdealPinhole) -> np.ndarray:
    """A BGR copy of the frame with what the tracker found drawn on it."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    for d in detections:
        color = CARRIED_BGR if d.source == 'flow' else DETECTED_BGR
        corners = np.round(d.corners_px).astype(np.int32)
        cv2.polylines(out, [corners], True, color, 1, cv2.LINE_AA)
        cv2.circle(out, tuple(corners[0]), 3, color, -1)
        cv2.putText(out, str(d.marker_id), tuple(corners.mean(0).astype(int)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, color)
    for target in targets:
        length = 0.5 * target.size_m
        axes = pinhole.project_image(target.T_camera_target, np.array(
            [[0, 0, 0], [length, 0, 0], [0, length, 0], [0, 0, length]], float))
        if not np.all(np.isfinite(axes)) or np.any(np.abs(axes) > 1e5):
            continue
        origin = tuple(np.round(axes[0]).astype(int))
        for end, color in zip(axes[1:], ((0, 0, 255), (0, 255, 0), (255, 0, 0))):
            cv2.line(out, origin, tuple(np.round(end).astype(int)), color, 2, cv2.LINE_AA)
    return out
