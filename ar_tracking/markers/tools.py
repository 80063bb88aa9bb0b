"""Tangible tools: measuring pairs (distance and relative pose) and active/inactive tools."""
from dataclasses import dataclass

import numpy as np

from ar_tracking.geometry.transforms import invert_transform
from ar_tracking.markers.maps import PairConfig, ToolConfig


@dataclass
class PairReading:
    name: str
    distance_m: float
    T_from_to: np.ndarray  # pose of the 'to' target in the 'from' target's frame


class ToolTracker:
    """Turns the targets seen in one frame into pair readings and tool states."""

    def __init__(self, pairs: list[PairConfig], tools: list[ToolConfig]):
        self.pairs = list(pairs)
        self.tools = list(tools)
        self._missed = {t.name: None for t in self.tools}  # None: never seen

    def update(self, poses: dict) -> tuple[list[PairReading], dict]:
        """poses: target name -> T_camera_target of the targets seen now.

        Returns the readings of the pairs whose two targets are both seen, and every tool's
        active state (a tool stays active ``hold_frames`` frames after its target is lost).
        """
        readings = []
        for pair in self.pairs:
            if pair.from_target in poses and pair.to_target in poses:
                T_from_to = invert_transform(poses[pair.from_target]) @ poses[pair.to_target]
                readings.append(PairReading(pair.name, float(np.linalg.norm(T_from_to[:3, 3])), T_from_to))
        active = {}
        for tool in self.tools:
            if tool.target in poses:
                self._missed[tool.name] = 0
            elif self._missed[tool.name] is not None:
                self._missed[tool.name] += 1
            missed = self._missed[tool.name]
            active[tool.name] = missed is not None and missed <= tool.hold_frames
        return readings, active
