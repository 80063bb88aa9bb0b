"""A contact sheet of a scenario's frames: what a person looks at before replaying a bag."""
import cv2
import numpy as np

from ar_tracking.sim.scenario import NS, Scenario
from ar_tracking.sim.scene import render_frame

# Same stream id as the bag writer's camera, so the sheet shows the bag's own frames.
_CAMERA = 1


def contact_sheet(scenario: Scenario, seed: int, count: int = 8, columns: int = 4, width_px: int = 320) -> np.ndarray:
    """uint8 BGR grid of ``count`` evenly spaced frames, each labelled with its time."""
    times = scenario.frame_times_ns()
    picks = np.unique(np.linspace(0, len(times) - 1, count).round().astype(int))
    tiles = []
    for k in picks:
        frame = render_frame(scenario, int(times[k]), np.random.default_rng([seed, _CAMERA, int(k)]))
        frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame
        if scenario.imaging.encoding == 'rgb8':
            frame = frame[..., ::-1]
        scale = width_px / frame.shape[1]
        tile = cv2.resize(frame, (width_px, int(round(frame.shape[0] * scale))), interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f't = {times[k] / NS:.2f} s', (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 255), 2)
        tiles.append(tile)
    blank = np.zeros_like(tiles[0])
    while len(tiles) % columns:
        tiles.append(blank)
    rows = [np.hstack(tiles[i:i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)
