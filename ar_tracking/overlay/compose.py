"""One overlay frame from one camera frame and everything known about that instant."""
from dataclasses import dataclass, field

import numpy as np

from ar_tracking.camera import CameraModel
from ar_tracking.geometry import transform_points
from ar_tracking.overlay.draw import (
    AMBER, CYAN, GREEN, STATE_COLOURS, PanelLine, draw_alerts, draw_axes, draw_marker_outline, draw_measurement,
    draw_panel, enhance_low_light, pose_lines, put_text, to_bgr,
)
from ar_tracking.overlay.wireframe import draw_wireframe
from ar_tracking.targets import TrackedTarget


@dataclass
class Measurement:
    label: str
    p_camera_a: np.ndarray
    p_camera_b: np.ndarray


@dataclass
class OverlayOptions:
    low_light_assist: bool = False
    axes_length_m: float = 0.05
    show_hidden_edges: bool = True


@dataclass
class OverlayFrame:
    image: np.ndarray
    camera: CameraModel | None
    targets: list = field(default_factory=list)          # TrackedTarget
    # Targets placed through the fused camera pose (world targets the trackers do not see now).
    predicted: list = field(default_factory=list)        # TrackedTarget
    models: dict = field(default_factory=dict)           # target name -> (EdgeGraph, T_target_model)
    measurements: list = field(default_factory=list)     # Measurement
    status: list = field(default_factory=list)           # extra panel lines (str)
    alerts: list = field(default_factory=list)           # problems to write on the frame (str)


def marker_corners_camera(T_camera_marker: np.ndarray, size_m: float) -> np.ndarray:
    """The four corners of a square marker in OpenCV's order (top-left, top-right, bottom-right,
    bottom-left as printed), with the marker's x right, y up and z out of the marker, as cv2.aruco."""
    h = size_m / 2.0
    corners = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    return transform_points(T_camera_marker, corners)


def compose(frame: OverlayFrame, options: OverlayOptions = OverlayOptions()) -> np.ndarray:
    """The plain image when nothing can be drawn, with the reason written on it."""
    image = to_bgr(frame.image)
    if options.low_light_assist:
        image = enhance_low_light(image)
    lines = []
    camera = frame.camera
    placed = {t.name for t in frame.predicted}
    for target in frame.targets:
        if target.T_camera_target is None or target.state == 'lost':
            if target.name in placed:
                continue           # its line says it is placed by the fused pose instead
            lines.append(PanelLine(f'{target.name}  [{target.state}]', STATE_COLOURS.get(target.state, AMBER)))
            continue
        lines += pose_lines(target.name, target.T_camera_target, target.score, target.state, target.source)
        if camera is None:
            continue
        colour = STATE_COLOURS.get(target.state, GREEN)
        if target.name in frame.models:
            graph, T_target_model = frame.models[target.name]
            draw_wireframe(image, graph, camera, target.T_camera_target @ T_target_model, colour,
                           hidden_colour=AMBER if options.show_hidden_edges else None)
            _label_at_origin(image, camera, target.T_camera_target, target.name, colour)
        elif target.size_m > 0 and target.T_camera_target[2, 3] > 0:
            corners = camera.project(marker_corners_camera(target.T_camera_target, target.size_m))
            draw_marker_outline(image, corners, f'{target.name}', colour)
        draw_axes(image, camera, target.T_camera_target, options.axes_length_m)
    for target in frame.predicted:
        lines.append(PanelLine(f'{target.name}  [not seen: placed by {target.source}]', AMBER))
        if camera is not None and target.T_camera_target[2, 3] > 0:
            label = f'{target.name} ({target.source})'
            if target.size_m > 0:
                corners = camera.project(marker_corners_camera(target.T_camera_target, target.size_m))
                draw_marker_outline(image, corners, label, AMBER, dashed=True)
            else:
                _label_at_origin(image, camera, target.T_camera_target, label, AMBER)
            draw_axes(image, camera, target.T_camera_target, options.axes_length_m, thickness=1)
    if camera is not None:
        for m in frame.measurements:
            draw_measurement(image, camera, m.p_camera_a, m.p_camera_b, m.label, CYAN)
    lines += [PanelLine(text) for text in frame.status]
    draw_panel(image, lines)
    alerts = list(frame.alerts)
    if camera is None:
        alerts.append('no camera_info: poses shown as text only')
    draw_alerts(image, alerts)
    return image


def _label_at_origin(image, camera: CameraModel, T_camera_frame: np.ndarray, text: str, colour) -> None:
    if T_camera_frame[2, 3] > 0:
        put_text(image, text, camera.project(T_camera_frame[:3, 3][None])[0] + np.array([8.0, -8.0]), colour)


def relative_measurement(a: TrackedTarget, b: TrackedTarget) -> Measurement | None:
    """Distance between the reference points of two tracked targets, written in mm."""
    if a.T_camera_target is None or b.T_camera_target is None:
        return None
    pa, pb = a.T_camera_target[:3, 3], b.T_camera_target[:3, 3]
    return Measurement(f'{a.name}-{b.name} {np.linalg.norm(pa - pb) * 1000:.1f} mm', pa, pb)

