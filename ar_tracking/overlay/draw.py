"""Drawing primitives for the operator overlay, in OpenCV pixel coordinates.

Everything projects through the CameraModel (distortion included), so a drawn outline lies
where the camera saw the object, not where an undistorted pinhole would put it.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.camera import CameraModel
from ar_tracking.geometry import rpy_from_matrix, transform_points

# BGR colours chosen to stay readable on dark, low-contrast remote-handling footage.
GREEN = (60, 220, 60)
AMBER = (0, 190, 255)
RED = (40, 40, 240)
CYAN = (230, 220, 40)
WHITE = (255, 255, 255)
AXIS_COLOURS = ((0, 0, 255), (0, 255, 0), (255, 0, 0))     # x red, y green, z blue
STATE_COLOURS = {'tracking': GREEN, 'searching': AMBER, 'lost': RED}
# Subpixel drawing: cv2 line/poly coordinates are fixed point with this many fractional bits.
SHIFT = 4
_SCALE = 1 << SHIFT


def fixed_point(points) -> np.ndarray:
    """Pixel coordinates in cv2's fixed point (SHIFT fractional bits), for subpixel drawing."""
    return np.round(np.asarray(points, dtype=float) * _SCALE).astype(np.int32)


def to_bgr(image: np.ndarray) -> np.ndarray:
    """A drawable 8-bit BGR copy of a mono, BGR or 16-bit frame."""
    if image.dtype != np.uint8:
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    return image.copy()


def enhance_low_light(image_bgr: np.ndarray, clip_limit: float = 3.0, tiles: int = 8) -> np.ndarray:
    """CLAHE on the luminance only, so colours of the drawn overlay (added after) stay true."""
    lab = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2LAB)
    clahe = cv2.createCLAHE(clipLimit=clip_limit, tileGridSize=(tiles, tiles))
    lab[:, :, 0] = clahe.apply(lab[:, :, 0])
    return cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)


def draw_polyline(image, points_px, colour, thickness=2, closed=True, dashed=False, dash_px=8.0) -> None:
    points_px = np.asarray(points_px, dtype=float).reshape(-1, 2)
    if len(points_px) < 2 or not np.all(np.isfinite(points_px)):
        return
    if not dashed:
        cv2.polylines(image, [fixed_point(points_px)], closed, colour, thickness, cv2.LINE_AA, SHIFT)
        return
    vertices = np.vstack([points_px, points_px[:1]]) if closed else points_px
    dashes = []
    for a, b in zip(vertices[:-1], vertices[1:]):
        n = max(int(np.linalg.norm(b - a) / dash_px), 1)
        k = np.arange(0, n, 2)
        dashes.append(np.stack([a + np.outer(k / n, b - a), a + np.outer(np.minimum(k + 1, n) / n, b - a)], axis=1))
    cv2.polylines(image, list(fixed_point(np.concatenate(dashes))), False, colour, thickness, cv2.LINE_AA, SHIFT)


def draw_marker_outline(image, corners_px, label: str, colour=GREEN, thickness=2, dashed=False) -> None:
    """Outline in corner order; the first corner (top-left as printed) gets a dot, so flips are visible."""
    corners_px = np.asarray(corners_px, dtype=float).reshape(-1, 2)
    draw_polyline(image, corners_px, colour, thickness, dashed=dashed)
    cv2.circle(image, fixed_point(corners_px[0]).tolist(), 4 * _SCALE, colour, -1, cv2.LINE_AA, SHIFT)
    anchor = corners_px[0] + np.array([4.0, -6.0])
    put_text(image, label, anchor, colour)


def draw_axes(image, camera: CameraModel, T_camera_frame: np.ndarray, length_m: float, thickness=2) -> None:
    """x red, y green, z blue, from the frame's origin; nothing behind the camera is drawn."""
    pts = transform_points(T_camera_frame, np.vstack([np.zeros(3), np.eye(3) * length_m]))
    if np.any(pts[:, 2] <= 1e-3):
        return
    origin, *tips = fixed_point(camera.project(pts)).tolist()
    for tip, colour in zip(tips, AXIS_COLOURS):
        cv2.line(image, origin, tip, colour, thickness, cv2.LINE_AA, SHIFT)


def put_text(image, text: str, origin_px, colour=WHITE, scale=0.5) -> None:
    """Text with a dark halo, legible on any background.

    The halo is the same thin text shifted by a pixel: Hershey glyphs drawn thicker also
    advance further, so a thick halo drifts off the letters along the line.
    """
    x, y = (int(round(v)) for v in origin_px)
    for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1), (1, 1)):
        cv2.putText(image, text, (x + dx, y + dy), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


@dataclass
class PanelLine:
    text: str
    colour: tuple = WHITE


def pose_lines(name: str, T_camera_target: np.ndarray, score: float, state: str, source: str) -> list:
    """The thesis' read-out: position in mm and orientation in degrees, with score, state and source."""
    x, y, z = T_camera_target[:3, 3] * 1000.0
    roll, pitch, yaw = np.degrees(rpy_from_matrix(T_camera_target[:3, :3]))
    colour = STATE_COLOURS.get(state, WHITE)
    return [PanelLine(f'{name} [{state}/{source}] {score:.2f}  x {x:.1f} y {y:.1f} z {z:.1f} mm', colour),
            PanelLine(f'    roll {roll:.1f} pitch {pitch:.1f} yaw {yaw:.1f} deg', colour)]


PANEL_SCALE = 0.4
PANEL_LINE_PX = 14


def draw_panel(image, lines: list, margin_px=6, alpha=0.65) -> None:
    """A translucent box of text lines in the bottom-left corner, out of the way of a centred scene.

    The box darkens what is behind it, so its lines need no halo: a haloed line costs six
    putText calls, and the panel's lines were most of an overlay frame's drawing time.
    """
    if not lines:
        return
    width = max(cv2.getTextSize(line.text, cv2.FONT_HERSHEY_SIMPLEX, PANEL_SCALE, 1)[0][0] for line in lines) + 10
    height = PANEL_LINE_PX * len(lines) + 6
    x0 = margin_px
    y0 = max(image.shape[0] - margin_px - height, 0)
    x1, y1 = min(x0 + width, image.shape[1] - 1), min(y0 + height, image.shape[0] - 1)
    roi = image[y0:y1, x0:x1]
    roi[:] = (roi * (1 - alpha)).astype(image.dtype)
    for k, line in enumerate(lines):
        cv2.putText(image, line.text, (x0 + 5, y0 + PANEL_LINE_PX * (k + 1)), cv2.FONT_HERSHEY_SIMPLEX, PANEL_SCALE,
                    line.colour, 1, cv2.LINE_AA)


def draw_measurement(image, camera: CameraModel, p_camera_a, p_camera_b, label: str, colour=CYAN) -> None:
    """A line between two reference points with its length written at the middle."""
    pts = np.array([p_camera_a, p_camera_b], dtype=float)
    if np.any(pts[:, 2] <= 1e-3):
        return
    uv = camera.project(pts)
    a, b = fixed_point(uv).tolist()
    cv2.line(image, a, b, colour, 2, cv2.LINE_AA, SHIFT)
    for p in (a, b):
        cv2.circle(image, p, 3 * _SCALE, colour, -1, cv2.LINE_AA, SHIFT)
    put_text(image, label, uv.mean(axis=0) + np.array([6.0, -6.0]), colour)


def draw_alerts(image, messages: list) -> None:
    """Problems (no camera_info, a missing mesh, ...) written at the top of the frame."""
    for k, text in enumerate(messages):
        put_text(image, text, (8, 20 + 18 * k), RED, 0.5)
