"""The marker tracker's per-frame pipeline: detect, carry, group into targets, pose, tools.

The node and the CLI both drive this class; it holds the per-target history used for
disambiguation (``IppeBranches``) and the corner noise used for the covariance.
"""
from dataclasses import dataclass, field

import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.errors import ArTrackingError
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.detect import Detection, as_gray, make_backend
from ar_tracking.markers.dictionaries import resolve_dictionary
from ar_tracking.markers.flow import CornerCarrier
from ar_tracking.markers.maps import MarkerMap, TargetsConfig, load_targets_yaml, locate_map, single_marker
from ar_tracking.markers.pose import (CornerFloor, CornerNoise, CornerShrink, IdealPinhole, IppeBranches,
                                     pose_covariances, refine_poses)
from ar_tracking.markers.tools import ToolTracker
from ar_tracking.targets import TrackedTarget

UNKNOWN_ID_POLICIES = ('ignore', 'report')


class MarkerInputError(ArTrackingError):
    """An image or camera model the tracker cannot use for this frame; ``kind`` says which."""

    def __init__(self, message: str, kind: str = 'image'):
        super().__init__(message)
        self.kind = kind


def single_marker_name(marker_id: int) -> str:
    return f'marker_{marker_id}'


@dataclass
class TrackerConfig:
    dictionary: str = 'DICT_4X4_50'  # OpenCV name, or a custom dictionary YAML
    backend: str = 'aruco'
    corner_refinement: str = 'subpix'  # aruco backend; 'edges' is more accurate, see detect.py
    quad_decimate: float = 1.0  # apriltag backend
    default_size_m: float = 0.1
    sizes_m: dict = field(default_factory=dict)  # marker id -> size, overriding the default
    marker_ids: tuple = ()  # single markers to track; empty: every id not in a map
    unknown_ids: str = 'ignore'
    targets_file: str = ''  # maps, pairs and tools (maps.py format)
    rectified: bool = False  # images are rectified: solve with P, no distortion
    # Frames of reprojection evidence that decide between IPPE's two solutions of a lone marker.
    ambiguity_memory_frames: float = 10.0
    inlier_threshold_px: float = 3.0
    continuity_timeout_s: float = 0.5
    # Corner noise (px) of the covariance: measured for the aruco backend (subpix) on synthetic frames.
    corner_sigma_px: float = 0.2
    # Pool the noise from each target's LM residuals instead (exact for independent corner noise).
    pool_corner_noise: bool = False
    # The inward pull of subpix corners (aruco backend, corner_refinement 'subpix'), bias =
    # offset + inverse / side_px, undone before the pose; sigma: its residual, a radial error
    # common to a marker's corners, added to the covariance. Fitted on the simulator's frames
    # (test_markers_pose.py, calibration sequence: 0.058 px + 7.7 px^2 / side, residual 0.068 px).
    # Off by default: the pull depends on the camera's blur and noise, so it is fitted per
    # camera (CornerShrink.fit on frames with truth) and then given here.
    corner_shrink_offset_px: float = 0.0
    corner_shrink_inverse_px2: float = 0.0
    corner_shrink_sigma_px: float = 0.0
    # Corner error the refinement's own covariance leaves out (every backend and refinement):
    # floor^2 I + (scale + scale_inverse / side_px)^2 u u^T, see pose.CornerFloor. Fitted for
    # 'edges' on the simulator's frames (0.045, 0.02, 1.0: params/demo.launch.yaml); off here.
    corner_floor_sigma_px: float = 0.0
    corner_scale_sigma_px: float = 0.0
    corner_scale_inverse_px2: float = 0.0
    flow_max_frames: int = 3

    def validate(self) -> 'TrackerConfig':
        if self.unknown_ids not in UNKNOWN_ID_POLICIES:
            raise MarkerConfigError(f'unknown_ids {self.unknown_ids!r} is not one of {UNKNOWN_ID_POLICIES}')
        sizes = {'default_size_m': self.default_size_m, **{f'sizes_m[{k}]': v for k, v in self.sizes_m.items()}}
        for key, value in sizes.items():
            if not (np.isfinite(value) and value > 0):
                raise MarkerConfigError(f'marker size {key} = {value} must be a positive length in metres')
        if self.ambiguity_memory_frames < 1.0:
            raise MarkerConfigError(f'ambiguity_memory_frames {self.ambiguity_memory_frames} must be >= 1')
        return self


@dataclass
class FrameResult:
    targets: list  # TrackedTarget
    detections: list  # every decoded or carried Detection, in image pixels
    unknown_ids: list
    outlier_ids: dict  # target name -> marker ids rejected by RANSAC
    pairs: list  # tools.PairReading
    tools_active: dict
    # Every configured target not located in this frame (no pose): 'searching' before its
    # first sight, 'lost' after. targets + unseen is the complete set of the frame.
    unseen: list = field(default_factory=list)

    @property
    def all_targets(self) -> list:
        return self.targets + self.unseen


class MarkerTracker:
    def __init__(self, config: TrackerConfig, targets: TargetsConfig | None = None):
        self.config = config.validate()
        self.dictionary = resolve_dictionary(config.dictionary)
        self.backend = make_backend(self.dictionary, config.backend, corner_refinement=config.corner_refinement,
                                    quad_decimate=config.quad_decimate)
        if targets is None:
            targets = (load_targets_yaml(config.targets_file, self.dictionary) if config.targets_file
                       else TargetsConfig())
        self.targets = targets
        self._map_of_id = {i: m for m in targets.maps for i in m.markers}
        self._singles: dict[int, MarkerMap] = {}
        # Configured targets in a stable order (maps, listed single markers, then singles as
        # they are first seen when marker_ids is empty), and the names seen since the last reset.
        self._configured: dict[str, MarkerMap] = {m.name: m for m in targets.maps}
        for marker_id in config.marker_ids:
            self.target_of(marker_id)
        self._seen: set[str] = set()
        self.tools = ToolTracker(targets.pairs, targets.tools)
        self.carrier = CornerCarrier(config.flow_max_frames)
        subpix = config.backend == 'aruco' and config.corner_refinement == 'subpix'
        self.shrink = CornerShrink(config.corner_shrink_offset_px, config.corner_shrink_inverse_px2,
                                   config.corner_shrink_sigma_px) if subpix else CornerShrink()
        self.floor = CornerFloor(config.corner_floor_sigma_px, config.corner_scale_sigma_px,
                                 config.corner_scale_inverse_px2)
        # Corner noise depends on the marker's scale in the image: pooled per target.
        self._noise: dict[str, CornerNoise] = {}
        self._branches: dict[str, IppeBranches] = {}
        self._last_seen_ns: dict[str, int] = {}
        self._pinhole: IdealPinhole | None = None
        self._pinhole_key = None

    def reset(self) -> None:
        """Forget every target's history (the next image is unrelated to the last)."""
        self.carrier.reset()
        self._noise.clear()
        self._branches.clear()
        self._last_seen_ns.clear()
        self._seen.clear()

    def size_of(self, marker_id: int) -> float:
        return float(self.config.sizes_m.get(marker_id, self.config.default_size_m))

    def target_of(self, marker_id: int) -> MarkerMap | None:
        if marker_id in self._map_of_id:
            return self._map_of_id[marker_id]
        if self.config.marker_ids and marker_id not in self.config.marker_ids:
            return None
        if marker_id not in self._singles:
            single = self._singles[marker_id] = single_marker(single_marker_name(marker_id), marker_id,
                                                              self.size_of(marker_id))
            self._configured[single.name] = single
        return self._singles[marker_id]

    @property
    def pinhole(self) -> IdealPinhole | None:
        """The camera geometry of the last frame."""
        return self._pinhole

    def pinhole_for(self, camera: CameraModel) -> IdealPinhole:
        key = (camera.width, camera.height, camera.K.tobytes(), camera.D.tobytes(), camera.P.tobytes(),
               camera.distortion_model)
        if key != self._pinhole_key:
            try:
                self._pinhole = IdealPinhole(camera, rectified=self.config.rectified)
            except ArTrackingError as exc:
                raise MarkerInputError(f'camera_info refused: {exc}', 'camera_info') from exc
            self._pinhole_key = key
        return self._pinhole

    def detect(self, image: np.ndarray, pinhole: IdealPinhole | None = None) -> tuple[np.ndarray, list[Detection]]:
        gray = as_gray(image)
        return gray, self.backend.detect(gray, pinhole)

    def process(self, image: np.ndarray, camera: CameraModel, stamp_ns: int) -> FrameResult:
        pinhole = self.pinhole_for(camera)
        if image.shape[0] != camera.height or image.shape[1] != camera.width:
            raise MarkerInputError(f'image is {image.shape[1]}x{image.shape[0]} but camera_info says '
                                   f'{camera.width}x{camera.height}')
        gray, detections = self.detect(image, pinhole)
        return self.process_detections(gray, detections, pinhole, stamp_ns)

    def process_detections(self, gray, detections: list[Detection], pinhole: IdealPinhole,
                           stamp_ns: int) -> FrameResult:
        unknown, known = [], []
        for d in detections:
            (known if self.target_of(d.marker_id) is not None else unknown).append(d)
        # Only markers that belong to a target are worth carrying.
        everything = self.carrier.carry(gray, known)
        grouped = {}
        for d in everything:
            target = self.target_of(d.marker_id)
            grouped.setdefault(target.name, (target, {}))[1][d.marker_id] = d

        tracked = self._poses(list(grouped.values()), pinhole, stamp_ns)
        outliers = {t.name: t.extra['outlier_ids'] for t in tracked if t.extra['outlier_ids']}
        pairs, active = self.tools.update({t.name: t.T_camera_target for t in tracked})
        return FrameResult(targets=tracked, detections=everything, unknown_ids=sorted({d.marker_id for d in unknown}),
                           outlier_ids=outliers, pairs=pairs, tools_active=active,
                           unseen=self._unseen(tracked, stamp_ns))

    def _unseen(self, tracked: list[TrackedTarget], stamp_ns: int) -> list[TrackedTarget]:
        located = {t.name for t in tracked}
        self._seen |= located
        return [TrackedTarget(name=name, stamp_ns=stamp_ns, T_camera_target=None,
                              target_id=target.ids[0] if target.kind == 'marker' else -1, size_m=target.size_m,
                              score=0.0, state='lost' if name in self._seen else 'searching')
                for name, target in self._configured.items() if name not in located]

    def _branches_of(self, name: str, stamp_ns: int) -> IppeBranches:
        """The target's IPPE history, forgotten after continuity_timeout_s without it (or a jump back)."""
        branches = self._branches.get(name)
        if branches is None:
            branches = self._branches[name] = IppeBranches(self.config.ambiguity_memory_frames)
        last = self._last_seen_ns.get(name)
        if last is None or stamp_ns - last > self.config.continuity_timeout_s * 1e9 or stamp_ns < last:
            branches.reset()
        self._last_seen_ns[name] = stamp_ns
        return branches

    @staticmethod
    def _corner_covariance(found: dict, inlier_ids: list, noise: CornerNoise, added_cov: dict) -> np.ndarray:
        """Block-diagonal covariance of a target's inlier corners: what the edge fits measured
        (corner_refinement 'edges'), else independent noise sigma^2 I; plus what is left of the
        subpix shrink after its correction and the CornerFloor."""
        blocks = [(noise.sigma_px**2 * np.eye(8) if found[i].corner_covariance is None
                   else found[i].corner_covariance) + added_cov.get(i, 0.0) for i in inlier_ids]
        out = np.zeros((8 * len(blocks), 8 * len(blocks)))
        for k, block in enumerate(blocks):
            out[8 * k:8 * k + 8, 8 * k:8 * k + 8] = block
        return out

    def _poses(self, grouped: list, pinhole: IdealPinhole, stamp_ns: int) -> list[TrackedTarget]:
        """Locate every target, then refine all of them in batches of equal corner count."""
        if not grouped:
            return []
        # One undistortion call for every corner of the frame.
        ids = [(target, marker_id) for target, found in grouped for marker_id in found]
        ideal_all = pinhole.ideal(np.concatenate([found[i].corners_px for (_, found) in grouped for i in found]))
        ideal, added_cov = {}, {}
        for k, (target, marker_id) in enumerate(ids):
            corners = ideal_all[4 * k:4 * k + 4]
            if self.shrink.active:  # on the undistorted corners: the lens barely changes a 0.1-0.4 px pull
                corners, added_cov[marker_id] = self.shrink.correct(corners)
            if self.floor.active:
                added_cov[marker_id] = added_cov.get(marker_id, 0.0) + self.floor.covariance(corners)
            ideal.setdefault(target.name, {})[marker_id] = corners
        located = []
        for target, found in grouped:
            noise = self._noise.get(target.name)
            if noise is None:
                noise = self._noise[target.name] = CornerNoise(self.config.corner_sigma_px,
                                                               pooled=self.config.pool_corner_noise)
            where = locate_map(target, ideal[target.name], pinhole.K, self._branches_of(target.name, stamp_ns),
                               noise.pooled_sigma_px, self.config.inlier_threshold_px)
            if where is not None and np.all(np.isfinite(where.T_camera_target)):
                located.append((target, found, where, noise, *where.points_and_pixels(target, ideal[target.name])))
        by_size = {}
        for entry in located:
            by_size.setdefault(len(entry[4]), []).append(entry)
        tracked = []
        for batch in by_size.values():
            T, residuals, J = refine_poses(np.stack([e[2].T_camera_target for e in batch]),
                                           np.stack([e[4] for e in batch]), np.stack([e[5] for e in batch]),
                                           pinhole.K)
            for (target, found, where, noise, _, _), r in zip(batch, residuals):
                noise.update(r)
            covariances = pose_covariances(J, np.stack([self._corner_covariance(e[1], e[2].inlier_ids, e[3], added_cov)
                                                        for e in batch]))
            for (target, found, where, noise, _, _), T_k, r, cov in zip(batch, T, residuals, covariances):
                tracked.append(TrackedTarget(
                    name=target.name, stamp_ns=stamp_ns, T_camera_target=T_k, covariance=cov,
                    target_id=where.inlier_ids[0] if target.kind == 'marker' else -1, size_m=target.size_m,
                    score=len(where.inlier_ids) / len(target.markers), source='vision',
                    corners_px=np.concatenate([found[i].corners_px for i in where.inlier_ids]),
                    extra={'marker_ids': where.inlier_ids, 'outlier_ids': where.outlier_ids,
                           'ambiguous': where.ambiguous,
                           'carried_ids': [i for i in where.inlier_ids if found[i].source == 'flow'],
                           'rms_px': float(np.sqrt(np.mean(r**2))), 'corner_sigma_px': noise.sigma_px}))
        return tracked
