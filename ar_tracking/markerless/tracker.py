"""Frame-to-frame tracking of several models, re-detection when the score drops, and measurements."""
from dataclasses import dataclass, field

import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import invert_transform, make_transform, rotation_angle_deg, rotvec_to_matrix
from ar_tracking.markerless.detect import Detector
from ar_tracking.markerless.model import ModelError, ObjectModel
from ar_tracking.markerless.refine import EdgePyramid, PosePrior, covariance_at_point, edge_pyramid, refine_pose

# The score (fraction of the model's edge samples matched) a tracked pose must keep; under it the object is
# detected again.
MIN_SCORE = 0.5
# The false-alarm probability a tracked pose may have at most: the prior backs it, and on a small object
# seen from afar (the tool at 1.5 m, a few dozen edge samples) a true pose reaches 1e-5..1e-6 now and then.
MAX_FALSE_ALARM = 1e-3
# The turn about the line of sight a tracked pose is tried at (``ObjectTracker._turned``), both ways, the
# passes that refine it, and how many times less likely by chance (false alarm) the turned pose must be to
# replace the tracked one: the support, which counts matched samples, hardly changes with a turn that hides
# some edges and shows others.
TURN_CHECK_DEG = 25.0
# ... once in this many tracked frames (0: never), when the turn is that uncertain (one sigma, degrees): on the
# demo's tool end-on 6.7-7.6 deg, once its base shows 0.2-0.7.
TURN_CHECK_EVERY_N_FRAMES = 15
TURN_CHECK_SIGMA_DEG = 2.0
TURN_CHECK_SCHEDULE = ((1, 4), (0, 3), (0, 2))
TURN_CHECK_MARGIN = 1e-6
# The motion prior's defaults (``ObjectTracker``): a frame's motion before the velocity is known, and how much
# the velocity changes from one frame to the next (one sigma each; of the reference point, and of the rotation).
MOTION_SIGMA_M = 0.02
MOTION_SIGMA_DEG = 2.0
ACCELERATION_SIGMA_M = 0.005
ACCELERATION_SIGMA_DEG = 0.5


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

    A tracked pose is kept while its score reaches ``min_score`` and its false alarm (the chance that
    the clutter around it matches as many edge samples, ``refine.RefineResult.false_alarm``) is at
    most ``max_false_alarm``. A detection must pass the detector's stricter ``Detector.accepts``: its
    pose is the best of many refined candidates, so a wrong one can reach a score by chance. The
    refinements of the next ``confirm_frames`` frames, each on its own image, must then keep it as
    tracking would (one test each, not the best of many) before the object is reported tracked.

    From one tracked frame to the next the pose moves at a constant velocity (the per-frame motion
    of T_camera_model, a left increment as in ``refine``), which changes by ``acceleration_sigma_m``
    (of the reference point) and ``acceleration_sigma_deg`` a frame (one sigma): a Kalman filter of
    pose and velocity whose prediction, pose and covariance, is the refinement's start and prior
    (``refine.PosePrior``). A direction the edges barely fix (the turn of a symmetric part about its
    axis) thus goes on turning as it did while it was seen, where a constant pose would fall behind
    the camera's motion. The velocity starts at zero with ``motion_sigma_m`` and ``motion_sigma_deg``
    (the motion a frame may bring) from the first tracked pose that has a covariance; after a
    detection or ``init_pose`` there is no prior (their poses' errors are not known), and a lost
    object starts afresh.

    Once in ``turn_check_every_n_frames`` tracked frames, if the turn about the line of sight is uncertain
    (TURN_CHECK_SIGMA_DEG), the pose is also tried turned about it (``_turned``) and replaced if that is far
    less likely by chance: the turn of a part that is round seen end-on is not known until its detail shows,
    and the refinement does not leave the wrong one.
    """

    def __init__(self, model: ObjectModel, camera: CameraModel, detector: Detector | None = None,
                 min_score: float = MIN_SCORE, search_range_px: int = 6, detect_every_n_frames: int = 1,
                 confirm_frames: int = 1, detect_budget: int | None = None, motion_sigma_m: float = MOTION_SIGMA_M,
                 motion_sigma_deg: float = MOTION_SIGMA_DEG, acceleration_sigma_m: float = ACCELERATION_SIGMA_M,
                 acceleration_sigma_deg: float = ACCELERATION_SIGMA_DEG, max_false_alarm: float = MAX_FALSE_ALARM,
                 turn_check_every_n_frames: int = TURN_CHECK_EVERY_N_FRAMES):
        if (detect_every_n_frames < 1 or confirm_frames < 0 or turn_check_every_n_frames < 0
                or (detect_budget is not None and detect_budget < 1)):
            raise ModelError(f'{model.path}: detect_every_n_frames and detect_budget must be at least 1, '
                             f'confirm_frames and turn_check_every_n_frames at least 0, got {detect_every_n_frames}, '
                             f'{detect_budget}, {confirm_frames} and {turn_check_every_n_frames}')
        if min(motion_sigma_m, motion_sigma_deg, acceleration_sigma_m, acceleration_sigma_deg) <= 0:
            raise ModelError(f'{model.path}: motion_sigma_m, motion_sigma_deg, acceleration_sigma_m and '
                             f'acceleration_sigma_deg must be positive, got {motion_sigma_m}, {motion_sigma_deg}, '
                             f'{acceleration_sigma_m} and {acceleration_sigma_deg}')
        self.model, self.camera, self.detector = model, camera, detector
        self.min_score = min_score
        self.max_false_alarm = max_false_alarm
        self.turn_check_every_n_frames = int(turn_check_every_n_frames)
        self.search_range_px = search_range_px
        self.detect_every_n_frames = int(detect_every_n_frames)
        self.confirm_frames = int(confirm_frames)
        self.detect_budget = detect_budget
        self._motion = np.diag([motion_sigma_m ** 2] * 3 + [np.radians(motion_sigma_deg) ** 2] * 3)
        self._acceleration = np.diag([acceleration_sigma_m ** 2] * 3 + [np.radians(acceleration_sigma_deg) ** 2] * 3)
        # While the pose comes from tracking: its velocity (6,) and the 12x12 covariance of pose and velocity
        # (refine's parametrisation); else None.
        self._velocity = None
        self._covariance = None
        self._search = None
        # Whether the pose tracked came from the detector, whose range it must then stay in.
        self._in_range_only = False
        self.T_camera_model: np.ndarray | None = None
        self.state = 'searching'
        self.detection_attempts = 0
        self._untracked_frames = 0
        self._tracked_frames = 0
        self._to_confirm = 0

    def init_pose(self, T_camera_model: np.ndarray) -> None:
        self.T_camera_model = np.asarray(T_camera_model, float)
        self._velocity = self._covariance = None
        self._to_confirm = 0
        self._in_range_only = False

    def _at_camera_origin(self, covariance: np.ndarray, T: np.ndarray) -> np.ndarray:
        """A motion of the reference point, at the camera origin, which the rotation turns about in refine's
        parametrisation: dt = dp + [p]x dw, covariance_at_point to -p."""
        return covariance_at_point(covariance, -(T[:3, :3] @ self.model.reference_point + T[:3, 3]))

    def _predict(self) -> tuple[PosePrior, np.ndarray] | None:
        """The pose one frame on (pose + velocity, velocity + acceleration) as a prior, and the 12x12 covariance."""
        if self._covariance is None:
            return None
        v = self._velocity
        T = make_transform(rotvec_to_matrix(v[3:]), v[:3]) @ self.T_camera_model
        F = np.eye(12)
        F[:6, 6:] = np.eye(6)
        P = F @ self._covariance @ F.T
        P[6:, 6:] += self._at_camera_origin(self._acceleration, T)
        return PosePrior(T, P[:6, :6]), P

    def _filter(self, result, predicted) -> None:
        """Pose and velocity after the refinement, whose pose and covariance are the posterior of the pose alone:
        the velocity follows through its covariance with the pose, p(v | z) = E[p(v | pose)] under the posterior."""
        covariance = result.covariance
        if not np.all(np.isfinite(covariance)):
            # No edge matched at the end: nothing known to carry on.
            self._velocity = self._covariance = None
        elif predicted is None:
            self._velocity = np.zeros(6)
            self._covariance = np.zeros((12, 12))
            self._covariance[:6, :6] = covariance
            self._covariance[6:, 6:] = self._at_camera_origin(self._motion, result.T_camera_model)
        else:
            prior, P = predicted
            gain = np.linalg.solve(P[:6, :6], P[:6, 6:]).T
            self._velocity = self._velocity + gain @ prior.offset(result.T_camera_model)
            cross = gain @ covariance
            self._covariance = np.block([[covariance, cross.T],
                                         [cross, P[6:, 6:] - gain @ P[:6, 6:] + cross @ gain.T]])

    def believed(self, result) -> bool:
        """Whether a refinement keeps the track: ``min_score`` reached, false alarm at most ``max_false_alarm``."""
        return (result is not None and result.score >= self.min_score
                and result.false_alarm <= self.max_false_alarm)

    def _turn_sigma_deg(self, result) -> float:
        """One sigma of a refined pose's turn about the line of sight through its reference point, degrees
        (infinite when no edge matched)."""
        T = result.T_camera_model
        ray = T[:3, :3] @ self.model.reference_point + T[:3, 3]
        ray /= np.linalg.norm(ray)
        variance = float(ray @ result.covariance[3:, 3:] @ ray)
        return float(np.degrees(np.sqrt(variance))) if np.isfinite(variance) else np.inf

    def _turned(self, pyramid: EdgePyramid, result):
        """The tracked pose turned by +-TURN_CHECK_DEG about the line of sight through its reference point and
        refined, the less likely by chance if it keeps the track and its false alarm is at most TURN_CHECK_MARGIN
        times that of ``result``; else None.

        Seen end-on, a part that is round but for a detail (the demo's tool: a flange hiding all but the
        corners of a square base) is tracked at whatever turn it was found with; once the detail shows, the
        refinement sits in the local minimum half a symmetry away and does not leave it.
        """
        T = result.T_camera_model
        ray = T[:3, :3] @ self.model.reference_point + T[:3, 3]
        best = None
        for sign in (1.0, -1.0):
            start = self.model.turned_about_reference(T, sign * np.radians(TURN_CHECK_DEG) * ray / np.linalg.norm(ray))
            turned = refine_pose(self.model, self.camera, pyramid, start, schedule=TURN_CHECK_SCHEDULE)
            if (self.believed(turned) and turned.false_alarm < TURN_CHECK_MARGIN * result.false_alarm
                    and (best is None or turned.false_alarm < best.false_alarm)
                    and not (self._in_range_only and not self.detector.in_range(turned.T_camera_model))):
                best = turned
        return best

    def update(self, pyramid: EdgePyramid) -> ObjectState:
        result = predicted = None
        if self.T_camera_model is not None:
            # Beyond a few pixels of motion per frame, start one pyramid level up.
            first = (0, self.search_range_px) if self.search_range_px <= 6 else (1, -(-self.search_range_px // 2))
            predicted = self._predict()
            start = self.T_camera_model if predicted is None else predicted[0].T_camera_model
            result = refine_pose(self.model, self.camera, pyramid, start, schedule=(first, (0, 3)),
                                 prior=None if predicted is None else predicted[0])
            # A detected pose that drifts out of the detector's range is one the object is known not to have
            # (the turn of a symmetric part that the edges barely pin): it is dropped and searched for again.
            # A pose given by init_pose is the caller's to vouch for.
            if not self.believed(result) or (
                    self._in_range_only and not self.detector.in_range(result.T_camera_model)):
                result, self._to_confirm = None, 0
            elif self._to_confirm:
                self._to_confirm -= 1
            elif (self.turn_check_every_n_frames and self._tracked_frames % self.turn_check_every_n_frames == 0
                  and self._turn_sigma_deg(result) > TURN_CHECK_SIGMA_DEG):
                turned = self._turned(pyramid, result)
                if turned is not None:
                    # A pose the motion did not bring: the velocity starts afresh from it.
                    result, predicted = turned, None
        if result is None and self.detector is not None:
            if self._untracked_frames % self.detect_every_n_frames == 0:
                self.detection_attempts += 1
                if self._search is None or self._search.done:
                    self._search = self.detector.search(pyramid)
                result = self._search.step(pyramid, self.detect_budget)
                self._to_confirm = self.confirm_frames if result is not None else 0
                self._in_range_only = True
            self._untracked_frames += 1
            self._velocity = self._covariance = None
        elif result is not None:
            self._filter(result, predicted)
        # 'searching' until a first match; once tracked, a frame without a match, or with a detection not
        # confirmed yet, is 'lost'.
        unconfirmed = 'searching' if self.state == 'searching' and self.detector is not None else 'lost'
        if result is None:
            self.state = unconfirmed
            self.T_camera_model = None
            self._velocity = self._covariance = None
            return ObjectState(self.model.name, self.state)
        self.T_camera_model = result.T_camera_model
        if self._to_confirm:
            self.state = unconfirmed
            return ObjectState(self.model.name, self.state)
        self.state = 'tracking'
        self._tracked_frames += 1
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
