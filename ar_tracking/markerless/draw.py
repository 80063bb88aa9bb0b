"""Superimpose the tracked models on the camera image (visible edges, coloured by state)."""
import cv2
import numpy as np

from ar_tracking.markerless.edges import visible_edges

STATE_BGR = {'tracking': (0, 220, 0), 'lost': (0, 0, 255), 'searching': (0, 200, 255)}


def draw_states(image: np.ndarray, states: list, models: list, camera) -> np.ndarray:
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    for row, (state, model) in enumerate(zip(states, models)):
        colour = STATE_BGR[state.state]
        cv2.putText(out, f'{state.name} {state.state} {state.score:.2f}', (8, 20 + 18 * row),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
        if state.T_camera_model is None:
            continue
        T = state.T_camera_model
        seg = model.edge_points[visible_edges(model, T)]
        if len(seg) == 0:
            continue
        P = seg.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]
        uv = camera.project(P).reshape(-1, 2, 2)
        for a, b in uv:
            cv2.line(out, tuple(np.rint(a).astype(int)), tuple(np.rint(b).astype(int)), colour, 1, cv2.LINE_AA)
    return out
