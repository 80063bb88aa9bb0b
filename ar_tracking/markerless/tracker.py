"""Frame-to-frame tracking of several models, re-detection when the score drops, and measurements."""
from dataclasses import dataclass, field

import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import invert_transform, make_transform, rotation_angle_deg
from ar_tracking.markerless.detect import Detector
from ar_tracking.markerless.model import ModelError, ObjectModel
from ar_tracking.markerless.refine import EdgePyramid, PosePrior, covariance_at_point, edge_pyramid, refine_pose


@dataclass
class ObjectState:
    """One object in one frame. ``T_camera_model`` is None unless the state is 'tracking'."""
    name: str
    state: str                          # searching / tracking / lost
    score: float = 0.0
    T_camera_model: np.ndarray | None = None
    reference_point_camera: np.ndarray | None = None
    covariance: np.ndarray | None = None   # 6x6 at the reference point, ROS order, camera axes

    @property
    def T_camera_reference(self) -> np.ndarray | None:
        """The pose at the reference point (the model's axes, moved to the reference point)."""
        if self.T_camera_model is None:
            return None
        return make_transform(self.T_camera_model[:3, :3], self.reference_point_camera)


class ObjectTracker:
    """Tracks one model: refine from the last pose; below ``min_score`` detect again (if a detector is set).

    A detection costs hundreds of milliseconds, a refinement tens: while the object is not
    tracked, detection runs on one frame in ``detect_every_n_frames`` (the first untracked
    frame included) and the frames between report 'searching' or 'lost' at once, so a live
    stream is not stalled frame after frame. With ``detect_budget``, an attempt refines only
    that many of a detection's candidates, on its own frame, and the next attempt goes on with
    the rest (``detect.Search``): a new search, on the frame it starts, only once the last one
    is used up.

    A detection's score is the best of many refined candidates, so a wrong pose can reach it
    by chance; the refinements of the next ``confirm_frames`` frames, each on its own image,
    must reach the detector's ``min_score`` as well before the object is reported tracked.

    From one tracked frame to the next, the last pose and its covariance, grown by the motion a
    frame may bring (``motion_sigma_m`` of the reference point, ``motion_sigma_deg`` of
    rotation, one sigma each), are the refinement's prior (``refine.PosePrior``). After a
    detection or ``init_pose`` there is none: their poses' errors are not known.
    """

    def __init__(self, model: ObjectModel, camera: CameraModel, detector: Detector | None = None,
                 min_score: float = 0.5, search_range_px: int = 6, detect_every_n_frames: int = 1,
                 confirm_frames: int = 1, detect_budget: int | None = None, motion_sigma_m: float = 0.02,
                 motion_sigma_deg: float = 2.0):
        if detect_every_n_frames < 1 or confirm_frames < 0 or (detect_budget is not None and detect_budget < 1):
            raise ModelError(f'{model.path}: detect_every_n_frames and detect_budget must be at least 1 and '
                             f'confirm_frames at least 0, got {detect_every_n_frames}, {detect_budget} and '
                             f'{confirm_frames}')
        if motion_sigma_m <= 0 or motion_sigma_deg <= 0:
            raise ModelError(f'{model.path}: motion_sigma_m and motion_sigma_deg must be positive, got '
                             f'{motion_sigma_m} and {motion_sigma_deg}')
        self.model, self.camera, self.detector = model, camera, detector
        self.min_score = min_score
        self.search_range_px = search_range_px
        self.detect_every_n_frames = int(detect_every_n_frames)
        self.confirm_frames = int(confirm_frames)
        self.detect_budget = detect_budget
        self._motion = np.diag([motion_sigma_m ** 2] * 3 + [np.radians(motion_sigma_deg) ** 2] * 3)
        # Covariance of T_camera_model (refine's parametrisation) while it comes from tracking, else None.
        self._covariance = None
        self._search = None
        # Whether the pose tracked came from the detector, whose range it must then stay in.
        self._in_range_only = False
        self.T_camera_model: np.ndarray | None = None
        self.state = 'searching'
        self.detection_attempts = 0
        self._untracked_frames = 0
        self._to_confirm = 0

    def init_pose(self, T_camera_model: np.ndarray) -> None:
        self.T_camera_model = np.asarray(T_camera_model, float)
        self._covariance = None
        self._to_confirm = 0
        self._in_range_only = False

    def _prior(self) -> PosePrior | None:
        if self._covariance is None:
            return None
        T = self.T_camera_model
        reference = T[:3, :3] @ self.model.reference_point + T[:3, 3]
        # The motion is the reference point's; at the camera origin, which the rotation turns about in
        # refine's parametrisation, it is dt = dp + [p]x dw: covariance_at_point to -p.
        return PosePrior(T, self._covariance + covariance_at_point(self._motion, -reference))

    def update(self, pyramid: EdgePyramid) -> ObjectState:
        result = None
        if self.T_camera_model is not None:
            # Beyond a few pixels of motion per frame, start one pyramid level up.
            first = (0, self.search_range_px) if self.search_range_px <= 6 else (1, -(-self.search_range_px // 2))
            result = refine_pose(self.model, self.camera, pyramid, self.T_camera_model, schedule=(first, (0, 3)),
                                 prior=self._prior())
            threshold = self.detector.min_score if self._to_confirm else self.min_score
            # A detected pose that drifts out of the detector's range is one the object is known not to have
            # (the turn of a symmetric part that the edges barely pin): it is dropped and searched for again.
            # A pose given by init_pose is the caller's to vouch for.
            if result is None or result.score < threshold or (
                    self._in_range_only and not self.detector.in_range(result.T_camera_model)):
                result, self._to_confirm = None, 0
            elif self._to_confirm:
                self._to_confirm -= 1
        if result is None and self.detector is not None:
            if self._untracked_frames % self.detect_every_n_frames == 0:
                self.detection_attempts += 1
                if self._search is None or self._search.done:
                    self._search = self.detector.search(pyramid)
                result = self._search.step(pyramid, self.detect_budget)
                self._to_confirm = self.confirm_frames if result is not None else 0
                self._in_range_only = True
            self._untracked_frames += 1
            self._covariance = None
        elif result is not None:
            # No edge matched at the end (NaN): nothing known to carry on.
            self._covariance = result.covariance if np.all(np.isfinite(result.covariance)) else None
        # 'searching' until a first match; once tracked, a frame without a match, or with a detection not
        # confirmed yet, is 'lost'.
        unconfirmed = 'searching' if self.state == 'searching' and self.detector is not None else 'lost'
        if result is None:
            self.state = unconfirmed
            self.T_camera_model = None
            self._covariance = None
            return ObjectState(self.model.name, self.state)
        self.T_camera_model = result.T_camera_model
        if self._to_confirm:
            self.state = unconfirmed
            return ObjectState(self.model.name, self.state)
        self.state = 'tracking'
        self._untracked_frames = 0
        self._search = None
        ref = result.T_camera_model[:3, :3] @ self.model.reference_point + result.T_camera_model[:3, 3]
        return ObjectState(self.model.name, 'tracking', result.score, result.T_camera_model.copy(), ref,
                           covariance_at_point(result.covariance, ref))


class MultiTracker:
    """Several objects in the same images; the gradient pyramid is computed once per frame."""

    def __init__(self, trackers: list):
        names = [t.model.name for t in trackers]
        if len(set(names)) != len(names):
            raise ModelError(f'two models share a name: {names}; give each a distinct name')
        self.trackers = trackers

    def update(self, gray: np.ndarray) -> list:
        pyramid = edge_pyramid(gray, levels=4)
        return [t.update(pyramid) for t in self.trackers]


@dataclass
class PairMeasurement:
    """What the operator needs before an insertion: all go to zero when b sits in a."""
    name_a: str
    name_b: str
    distance_m: float               # between the reference points
    rotation_deg: float             # angle of the relative rotation
    T_a_b: np.ndarray               # pose of b's reference frame in a's
    offset_in_a: np.ndarray = field(default=None)   # b's reference point in a's reference frame


def measure_pair(a: ObjectState, b: ObjectState) -> PairMeasurement | None:
    if a.T_camera_model is None or b.T_camera_model is None:
        return None
    T_a_b = invert_transform(a.T_camera_reference) @ b.T_camera_reference
    return PairMeasurement(a.name, b.name, float(np.linalg.norm(b.reference_point_camera - a.reference_point_camera)),
                           rotation_angle_deg(T_a_b[:3, :3]), T_a_b, T_a_b[:3, 3].copy())


def distance_from_camera_m(state: ObjectState) -> float | None:
    return None if state.reference_point_camera is None else float(np.linalg.norm(state.reference_point_camera))
