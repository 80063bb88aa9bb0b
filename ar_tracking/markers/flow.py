"""Carry the corners of a marker that failed to decode by optical flow, for a few frames.

A marker seen in the last frame but not decoded in this one (blur, a finger over a bit)
keeps its corners by pyramidal Lucas-Kanade, checked forward-backward, for at most
``max_frames`` consecutive frames; such detections are flagged ``source='flow'``.
"""
from dataclasses import replace

import cv2
import numpy as np

from ar_tracking.markers.detect import Detection


class CornerCarrier:
    def __init__(self, max_frames: int = 3, window_px: int = 21, pyramid_levels: int = 3,
                 max_forward_backward_px: float = 0.5):
        self.max_frames = int(max_frames)
        self.max_forward_backward_px = float(max_forward_backward_px)
        self._lk = dict(winSize=(window_px, window_px), maxLevel=pyramid_levels,
                        criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        self._previous_gray = None
        self._previous: dict[int, Detection] = {}

    def reset(self) -> None:
        self._previous_gray = None
        self._previous = {}

    def carry(self, gray: np.ndarray, detections: list[Detection]) -> list[Detection]:
        """The detections plus the carried ones; remembers this frame for the next call."""
        out = list(detections)
        if self.max_frames > 0 and self._previous_gray is not None and self._previous_gray.shape == gray.shape:
            seen = {d.marker_id for d in detections}
            missing = [d for i, d in self._previous.items() if i not in seen and d.carried_frames < self.max_frames]
            if missing:
                out.extend(self._track(gray, missing))
        self._previous_gray = gray if self.max_frames > 0 else None
        self._previous = {d.marker_id: d for d in out}
        return out

    def _track(self, gray, missing: list[Detection]) -> list[Detection]:
        start = np.concatenate([d.corners_px for d in missing]).astype(np.float32).reshape(-1, 1, 2)
        forward, ok_f, _ = cv2.calcOpticalFlowPyrLK(self._previous_gray, gray, start, None, **self._lk)
        back, ok_b, _ = cv2.calcOpticalFlowPyrLK(gray, self._previous_gray, forward, None, **self._lk)
        error = np.linalg.norm((back - start).reshape(-1, 2), axis=1)
        good = (ok_f.ravel() == 1) & (ok_b.ravel() == 1) & (error < self.max_forward_backward_px)
        carried = []
        for k, d in enumerate(missing):
            if np.all(good[4 * k:4 * k + 4]):
                carried.append(replace(d, corners_px=forward[4 * k:4 * k + 4].reshape(4, 2).astype(np.float64),
                                       source='flow', carried_frames=d.carried_frames + 1,
                                       corner_covariance=None))
        return carried
