"""The marker tracker's per-frame pipeline: detect, carry, group into targets, pose, tools.

The node and the CLI both drive this class; it holds the per-target history used for
disambiguation (``IppeBranches``) and the corner noise used for the covariance.
"""
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.errors import ArTrackingError
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.detect import Detection, as_gray, make_backend
from ar_tracking.markers.dictionaries import resolve_dictionary
from ar_tracking.markers.flow import CornerCarrier
from ar_tracking.markers.maps import MarkerMap, TargetsConfig, load_targets_yaml, locate_map, single_marker
from ar_tracking.markers.pose import (CornerFloor, CornerNoise, CornerShrink, EdgeLineNoise, IdealPinhole,
                                     IppeBranches, lone_marker_poses, pose_covariances, refine_poses)
from ar_tracking.markers.tools import ToolTracker
from ar_tracking.targets import TrackedTarget

UNKNOWN_ID_POLICIES = ('ignore', 'report')
_EYE8 = np.eye(8)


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
    # The corner covariance from errors of each marker's edge lines, in place of the edge fits'
    # own covariance, see pose.EdgeLineNoise: fitted per camera with the CornerFloor
    # (pose.fit_corner_noise on frames with truth; test_markers_pose.py fits it for the
    # simulator's 640x480 camera, 'edges'). Off here.
    edge_offset_sigma_px: float = 0.0
    edge_offset_aligned_px: float = 0.0
    edge_end_sigma_px: float = 0.0
    edge_end_aligned_px: float = 0.0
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
    # Ids decoded more than once in the frame, which no target takes: which of the markers is the target's?
    duplicate_ids: list = field(default_factory=list)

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
        self.edge_noise = EdgeLineNoise(config.edge_offset_sigma_px, config.edge_offset_aligned_px,
                                        config.edge_end_sigma_px, config.edge_end_aligned_px)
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
        unknown, known, grouped = [], [], {}
        seen = Counter(d.marker_id for d in detections)
        duplicates = sorted(i for i, n in seen.items() if n > 1)
        for d in detections:
            target = self.target_of(d.marker_id)
            if seen[d.marker_id] > 1:
                continue
            if target is None:
                unknown.append(d)
            else:
                known.append(d)
                grouped.setdefault(target.name, (target, {}))[1][d.marker_id] = d
        # Only markers that belong to a target are worth carrying.
        everything = self.carrier.carry(gray, known)
        for d in everything[len(known):]:
            target = self.target_of(d.marker_id)
            grouped.setdefault(target.name, (target, {}))[1][d.marker_id] = d

        tracked = self._poses(list(grouped.values()), pinhole, stamp_ns)
        outliers = {t.name: t.extra['outlier_ids'] for t in tracked if t.extra['outlier_ids']}
        pairs, active = self.tools.update({t.name: t.T_camera_target for t in tracked})
        return FrameResult(targets=tracked, detections=everything, unknown_ids=sorted({d.marker_id for d in unknown}),
                           outlier_ids=outliers, pairs=pairs, tools_active=active,
                           unseen=self._unseen(tracked, stamp_ns), duplicate_ids=duplicates)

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

    def _corner_covariances(self, batch: list, detections: list, lines, added) -> np.ndarray:
        """(B, 2N, 2N) covariance of each target's inlier corners, block-diagonal by marker: the
        EdgeLineNoise model ``lines`` (P, 8, 8) per marker of the frame where it is set, else what
        the edge fits measured (corner_refinement 'edges'), else independent noise sigma^2 I; plus
        ``added`` (P, 8, 8), what is left of the subpix shrink after its correction and the
        CornerFloor."""
        rows = [row for entry in batch for row in entry.rows]
        if lines is not None:
            blocks = lines[rows]
        else:
            sigma = [entry.noise.sigma_px for entry in batch for _ in entry.rows]
            if added is None and len(rows) == len(batch) and all(detections[r].corner_covariance is None
                                                                 for r in rows):
                return np.array([s * s for s in sigma])  # independent noise: pose_covariances takes the variances
            blocks = np.array(sigma)[:, None, None] ** 2 * _EYE8
            for k, row in enumerate(rows):
                if detections[row].corner_covariance is not None:
                    blocks[k] = detections[row].corner_covariance
        if added is not None:
            blocks = blocks + added[rows]
        if len(rows) == len(batch):
            return blocks
        markers = len(batch[0].rows)
        out = np.zeros((len(batch), 8 * markers, 8 * markers))
        for j in range(markers):
            out[:, 8 * j:8 * j + 8, 8 * j:8 * j + 8] = blocks[j::markers]
        return out

    def _poses(self, grouped: list, pinhole: IdealPinhole, stamp_ns: int) -> list[TrackedTarget]:
        """Locate every target, then refine all of them in batches of equal corner count."""
        if not grouped:
            return []
        detections = [d for _, found in grouped for d in found.values()]
        # One undistortion call for every corner of the frame, one call for each corner model.
        ideal = pinhole.ideal(detections[0].corners_px if len(detections) == 1
                              else np.concatenate([d.corners_px for d in detections])).reshape(-1, 4, 2)
        added = None
        if self.shrink.active:  # on the undistorted corners: the lens barely changes a 0.1-0.4 px pull
            ideal, added = self.shrink.correct(ideal)
        if self.floor.active:
            floor = self.floor.covariance(ideal)
            added = floor if added is None else added + floor
        lines = (self.edge_noise.covariance(ideal, np.array([d.corners_px for d in detections]))
                 if self.edge_noise.active else None)
        # Lone markers' inputs gathered in the one pass: targets, IPPE's inputs and their rows.
        lone, points, branches, sigmas, squares, rows, maps, row = [], [], [], [], [], [], {}, 0
        for target, found in grouped:
            noise = self._noise.get(target.name)
            if noise is None:
                noise = self._noise[target.name] = CornerNoise(self.config.corner_sigma_px,
                                                               pooled=self.config.pool_corner_noise)
            if len(found) == 1:
                marker_id = next(iter(found))
                lone.append((target, found, noise, marker_id))
                points.append(target.markers[marker_id])
                branches.append(self._branches_of(target.name, stamp_ns))
                sigmas.append(noise.pooled_sigma_px)
                squares.append(bool(target.plain_square_size_m))
                rows.append(row)
            else:
                row_of = dict(zip(found, range(row, row + len(found))))
                corners = {i: ideal[r] for i, r in row_of.items()}
                where = locate_map(target, corners, pinhole.K, self._branches_of(target.name, stamp_ns),
                                   noise.pooled_sigma_px, self.config.inlier_threshold_px)
                if where is not None and np.isfinite(where.T_camera_target).all():
                    maps.setdefault(len(where.inlier_ids), []).append(
                        (_Located(target, found, noise, where.inlier_ids, where.outlier_ids, where.ambiguous,
                                  [row_of[i] for i in where.inlier_ids]),
                         cv2.Rodrigues(np.ascontiguousarray(where.T_camera_target[:3, :3]))[0].ravel(),
                         where.T_camera_target[:3, 3], *where.points_and_pixels(target, corners)))
            row += len(found)
        batches = []  # (targets, start rvecs, tvecs, points, ideal pixels): arrays or sequences, B of each
        if lone:
            # Targets with one marker in view, located together (maps.locate_map does the same for one).
            pixels = ideal if len(rows) == len(ideal) else ideal[rows]
            rvecs, tvecs, ambiguous, finite = lone_marker_poses(points, pixels, pinhole.K, branches, sigmas, squares)
            entries = [_Located(target, found, noise, [i], [], a, [r])
                       for (target, found, noise, i), a, r in zip(lone, ambiguous, rows)]
            if not all(finite):
                entries, rvecs, tvecs, points, pixels = (
                    [x for x, ok in zip(seq, finite) if ok] for seq in (entries, rvecs, tvecs, points, pixels))
            if entries:
                batches.append((entries, rvecs, tvecs, points, pixels))
        for located in maps.values():
            entries, *arrays = zip(*located)
            batches.append((list(entries), *(np.array(a) for a in arrays)))
        tracked = []
        for batch, rvecs, tvecs, points, pixels in batches:
            T, residuals, J, sum_sq = refine_poses(rvecs, tvecs, points, pixels, pinhole.K)
            values = residuals[0].size
            sum_sq = sum_sq.tolist()
            for entry, ss in zip(batch, sum_sq):
                entry.noise.update(ss, values)
            covariances = pose_covariances(J, self._corner_covariances(batch, detections, lines, added))
            for e, T_k, cov, ss in zip(batch, T, covariances, sum_sq):
                inliers = e.inlier_ids
                tracked.append(TrackedTarget(
                    name=e.target.name, stamp_ns=stamp_ns, T_camera_target=T_k, covariance=cov,
                    target_id=inliers[0] if e.target.kind == 'marker' else -1, size_m=e.target.size_m,
                    score=len(inliers) / len(e.target.markers), source='vision',
                    corners_px=(e.found[inliers[0]].corners_px if len(inliers) == 1
                                else np.concatenate([e.found[i].corners_px for i in inliers])),
                    extra={'marker_ids': inliers, 'outlier_ids': e.outlier_ids, 'ambiguous': e.ambiguous,
                           'carried_ids': [i for i in inliers if e.found[i].source == 'flow'],
                           'rms_px': math.sqrt(ss / values), 'corner_sigma_px': e.noise.sigma_px}))
        return tracked


class _Located(NamedTuple):
    """One target of the frame between its location and the joint refinement."""
    target: MarkerMap
    found: dict  # marker id -> Detection
    noise: CornerNoise
    inlier_ids: list
    outlier_ids: list
    ambiguous: bool
    rows: list  # the inliers' rows in the frame's corner arrays
