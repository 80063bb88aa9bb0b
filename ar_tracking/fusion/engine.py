"""The fusion engine: stamp-ordered measurements around the fusion filter.

Every input becomes an event; events are applied in stamp order. One that arrives late
(older than the newest but inside ``history_s``) is inserted where it belongs and the
filter is re-run from the snapshot just before it. One older than the history is refused;
one far before the newest (a bag played in a loop) or far after it resets the filter.

GPS enters through an alignment to the camera world, fitted online from the fixes received
while vision tracks. While vision is good, the offset between the vision-tracked position
and each aligned fix is recorded; during an outage the aligned GPS (the aid subsystem)
carries the pose with the IMU, each fix corrected by that offset as predicted by a Gaussian
process. When vision returns, the output converges back with a time constant instead of
jumping by the difference.
"""
import bisect
from dataclasses import dataclass, field

import numpy as np

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.alignment import OnlineGpsAlignment
from ar_tracking.fusion.checks import checked_covariance, finite_vector, rotation_matrix
from ar_tracking.fusion.filter import FilterNoise, FusionFilter
from ar_tracking.fusion.gps import Datum, check_fix
from ar_tracking.fusion.imu_ekf import gravity_orientation
from ar_tracking.fusion.outage import OffsetPredictor
from ar_tracking.geometry.transforms import invert_transform, make_transform, skew

# What the pose rests on: vision alone, vision + IMU, aligned GPS + IMU, or the IMU alone.
SOURCES = ('vision', 'hybrid', 'gps_imu', 'dead_reckoning')


@dataclass
class EngineConfig:
    noise: FilterNoise = field(default_factory=FilterNoise)
    imu_rate_hz: float = 200.0
    history_s: float = 1.0              # late measurements up to this much older than the newest are re-filtered
    reset_jump_s: float = 3.0           # a stamp this far before the newest (or after) resets the filter
    vision_timeout_s: float = 0.25      # vision counts as tracking while its last update is this recent
    relock_after_s: float = 1.0         # vision gated without a break this long re-seeds the pose from it
    gps_timeout_s: float = 3.0
    T_body_imu: np.ndarray = field(default_factory=lambda: np.eye(4))
    T_body_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    gps_lever_arm_body: np.ndarray = field(default_factory=lambda: np.zeros(3))
    output_frame: str = 'body'          # 'body' or 'camera'
    initial_position: np.ndarray | None = None   # known start position; else the first vision pose / GPS fix
    datum: Datum | None = None          # None: the first good fix
    gps_world: str = 'align'            # 'align': GPS -> world fitted online from vision pairs; 'enu': world is ENU
    gps_yaw_only: bool = True
    gps_in_main: str = 'outage'         # 'outage' | 'always' | 'never'
    outage_correction: bool = True      # the Gaussian-process offset during vision outages
    rejoin_time_constant_s: float = 1.0
    floor_variance: float = 1e-8        # singular measurement covariances are raised to this

    def validate(self):
        for name in ('imu_rate_hz', 'history_s', 'reset_jump_s', 'vision_timeout_s', 'relock_after_s',
                     'gps_timeout_s', 'rejoin_time_constant_s', 'floor_variance'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise FusionInputError(f'fusion config: {name} must be > 0, got {value}')
        choices = {'output_frame': ('body', 'camera'), 'gps_world': ('align', 'enu'),
                   'gps_in_main': ('outage', 'always', 'never')}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise FusionInputError(f'fusion config: {name} must be one of {allowed}, got {getattr(self, name)!r}')
        if self.history_s >= self.reset_jump_s:
            raise FusionInputError('fusion config: history_s must be shorter than reset_jump_s')
        return self


@dataclass
class FusedOutput:
    stamp_ns: int
    T_world_output: np.ndarray      # pose of the output frame (body or camera) in the world
    covariance: np.ndarray          # 6x6, ROS order, world axes
    velocity_world: np.ndarray
    angular_velocity_body: np.ndarray
    source: str
    rejoin_offset: np.ndarray       # what the rejoin blend adds to the filter position after an outage


class _Track:
    """The filter plus what it needs to be snapshotted and re-run."""

    def __init__(self, noise: FilterNoise):
        self.filter = FusionFilter(noise)
        self.t_ns = None
        self.last_imu = None
        self.position_set = False
        self.orientation_set = False
        self.gated_since_ns = None    # the first of the vision updates gated since the last accepted one

    def snapshot(self):
        return (self.filter.state.shallow(), self.t_ns, self.last_imu, self.position_set, self.orientation_set,
                self.gated_since_ns)

    def restore(self, snap):
        state, self.t_ns, self.last_imu, self.position_set, self.orientation_set, self.gated_since_ns = snap
        self.filter.state = state.copy()

    def advance(self, t_ns: int):
        if self.t_ns is not None and t_ns > self.t_ns:
            dt = (t_ns - self.t_ns) * 1e-9
            if self.last_imu is None:
                self.filter.predict(dt)
            else:
                self.filter.predict(dt, *self.last_imu)
        self.t_ns = t_ns if self.t_ns is None else max(self.t_ns, t_ns)

    def set_position(self, p, cov):
        self.filter.state.p = np.asarray(p, float).copy()
        self._restart_block(slice(0, 3), cov)
        self.position_set = True

    def forget_velocity(self, sigma_mps: float = 1.0):
        self._restart_block(slice(3, 6), np.eye(3) * sigma_mps**2)

    def set_orientation(self, R, cov_world):
        s = self.filter.state
        s.R = np.asarray(R, float).copy()
        self._restart_block(slice(6, 9), R.T @ cov_world @ R)
        self.orientation_set = True

    def _restart_block(self, block: slice, cov):
        """A state block known afresh: its covariance ``cov``, uncorrelated with the rest."""
        s = self.filter.state
        s.P = s.P.copy()      # snapshots share the arrays: never write into them
        s.P[block, :] = 0.0
        s.P[:, block] = 0.0
        s.P[block, block] = cov


@dataclass
class _Event:
    stamp_ns: int
    seq: int
    kind: str
    data: tuple
    snapshot: tuple = ()

    @property
    def key(self):
        return (self.stamp_ns, self.seq)


class FusionEngine:
    """Feed ``add_*``; each returns a FusedOutput when it advanced the newest state (IMU rate), else None.

    ``counts`` holds what was applied, gated, refused or re-filtered; ``source`` the current
    source of the pose. Bad samples raise FusionInputError before touching any state.
    """

    def __init__(self, config: EngineConfig | None = None):
        self.config = (config or EngineConfig()).validate()
        c = self.config
        self.datum = c.datum
        self.gps_alignment = OnlineGpsAlignment(yaw_only=c.gps_yaw_only)
        self.offsets = OffsetPredictor()
        self.T_camera_body = invert_transform(c.T_body_camera)
        self.counts = {}
        self._seq = 0
        self._dt_mean = None
        self._reset_state()

    # --- bookkeeping --------------------------------------------------------------------------
    def _count(self, key: str, n: int = 1):
        self.counts[key] = self.counts.get(key, 0) + n

    def _reset_state(self):
        self._reset_track_to_initial()
        self._events: list[_Event] = []
        self._base = None
        self._newest_ns = None
        self._last_vision_ns = None
        self._last_gps_ns = None
        self._seen_imu = False
        self._last_imu_ns = None
        self._in_outage = False
        self._rejoin = None          # (stamp_ns, offset) at the end of an outage
        self._last_output = None
        self.offsets.clear()

    @property
    def source(self) -> str:
        now = self._newest_ns
        vision = self._recent(self._last_vision_ns, now, self.config.vision_timeout_s)
        if vision:
            return 'hybrid' if self._seen_imu else 'vision'
        if self._recent(self._last_gps_ns, now, self.config.gps_timeout_s) and self.gps_usable:
            return 'gps_imu'
        return 'dead_reckoning'

    @staticmethod
    def _recent(stamp_ns, now_ns, timeout_s) -> bool:
        return stamp_ns is not None and now_ns is not None and now_ns - stamp_ns <= timeout_s * 1e9

    @property
    def gps_usable(self) -> bool:
        return self.config.gps_world == 'enu' or self.gps_alignment.alignment is not None

    # --- inputs -------------------------------------------------------------------------------
    def add_imu(self, stamp_ns: int, gyro, accel):
        gyro = finite_vector('imu angular_velocity', gyro, 3)
        accel = finite_vector('imu linear_acceleration', accel, 3)
        R_bi = self.config.T_body_imu[:3, :3]
        return self._add(stamp_ns, 'imu', (R_bi @ gyro, R_bi @ accel))

    def add_vision_camera(self, stamp_ns: int, T_world_camera, covariance6_world):
        """The camera's pose in the world from a tracker; covariance 6x6 about the world axes."""
        T = np.asarray(T_world_camera, float).reshape(4, 4)
        rotation_matrix('vision pose', T[:3, :3])
        finite_vector('vision position', T[:3, 3], 3)
        cov, floored = checked_covariance('vision pose', covariance6_world, 6, self.config.floor_variance)
        if floored:
            self._count('floored_vision_covariance')
        T_world_body = T @ self.T_camera_body
        # The body sits at a lever arm from the camera: camera rotation errors move it.
        J = np.eye(6)
        J[:3, 3:] = -skew(T_world_body[:3, 3] - T[:3, 3])
        return self._add(stamp_ns, 'vision', (T_world_body, J @ cov @ J.T))

    def add_vision_target(self, stamp_ns: int, T_world_target, T_camera_target, covariance6_camera):
        """A tracker's T_camera_target (covariance about the camera axes) and the target's known world pose."""
        T_ct = np.asarray(T_camera_target, float).reshape(4, 4)
        rotation_matrix('vision pose', T_ct[:3, :3])
        finite_vector('vision position', T_ct[:3, 3], 3)
        cov, _ = checked_covariance('vision pose', covariance6_camera, 6, self.config.floor_variance)
        T_world_camera = np.asarray(T_world_target, float) @ invert_transform(T_ct)
        R_wc = T_world_camera[:3, :3]
        # First order: a camera-frame error (dt, dphi) of T_camera_target moves the camera in the
        # world by -R_wc (dt + [t]x dphi) and turns it by -R_wc dphi.
        J = np.zeros((6, 6))
        J[:3, :3] = -R_wc
        J[:3, 3:] = -R_wc @ skew(T_ct[:3, 3])
        J[3:, 3:] = -R_wc
        return self.add_vision_camera(stamp_ns, T_world_camera, J @ cov @ J.T)

    def add_gps(self, stamp_ns: int, status: int, latitude_deg, longitude_deg, altitude_m, covariance3):
        cov = check_fix(status, latitude_deg, longitude_deg, altitude_m, covariance3)
        if self.datum is None:
            self.datum = Datum(float(latitude_deg), float(longitude_deg), float(altitude_m))
        p_enu = self.datum.to_enu(latitude_deg, longitude_deg, altitude_m)
        return self._add(stamp_ns, 'gps', (p_enu, cov))

    def add_body_velocity(self, stamp_ns: int, v_body, covariance3):
        v = finite_vector('odometry twist linear', v_body, 3)
        cov, floored = checked_covariance('odometry twist', covariance3, 3, self.config.floor_variance)
        if floored:
            self._count('floored_odometry_covariance')
        return self._add(stamp_ns, 'odom', (v, cov))

    def add_imu_orientation(self, stamp_ns: int, R_world_imu, covariance3_world):
        """An absolute IMU orientation (a driver's own filter, or imu_ekf's /imu/data)."""
        R = rotation_matrix('imu orientation', R_world_imu)
        cov, floored = checked_covariance('imu orientation', covariance3_world, 3, self.config.floor_variance)
        if floored:
            self._count('floored_orientation_covariance')
        return self._add(stamp_ns, 'orientation', (R @ self.config.T_body_imu[:3, :3].T, cov))

    # --- ordering -----------------------------------------------------------------------------
    def _add(self, stamp_ns: int, kind: str, data: tuple):
        stamp_ns = int(stamp_ns)
        c = self.config
        if self._newest_ns is not None:
            if abs(stamp_ns - self._newest_ns) > c.reset_jump_s * 1e9:
                self._count('resets')
                self._reset_state()
            elif stamp_ns < self._newest_ns - c.history_s * 1e9:
                raise FusionInputError(f'{kind}: stamp {(self._newest_ns - stamp_ns) * 1e-9:.3f} s older than '
                                       f'the newest, beyond the {c.history_s} s re-filter history')
        event = _Event(stamp_ns, self._seq, kind, data)
        self._seq += 1
        idx = bisect.bisect_left([e.key for e in self._events], event.key) if self._events and \
            stamp_ns < self._events[-1].stamp_ns else len(self._events)
        for e in self._events[max(0, idx - 8):idx + 8]:
            # Several targets seen in one frame share its stamp: for vision only a repeat of the
            # same measurement is a duplicate.
            if e.stamp_ns == stamp_ns and e.kind == kind and (kind != 'vision' or _same(e.data, data)):
                raise FusionInputError(f'{kind}: duplicated stamp {stamp_ns}')
        if kind == 'imu':
            self._track_rate(stamp_ns)
        self._count(kind)
        if idx == len(self._events):
            self._process(event, first=True)
            self._events.append(event)
        else:
            self._count('refiltered')
            snap = self._events[idx - 1].snapshot if idx > 0 else self._base
            if snap is None:
                self._reset_track_to_initial()
            else:
                self.main.restore(snap)
            self._events.insert(idx, event)
            for e in self._events[idx:]:
                self._process(e, first=e is event)
        self._trim()
        if kind == 'imu' or (not self._seen_imu and event is self._events[-1]):
            # At the IMU rate, stamped as the sample: a late sample gets its re-filtered state.
            return self._output(stamp_ns, event.snapshot)
        return None

    def _reset_track_to_initial(self):
        self.main = _Track(self.config.noise)
        if self.config.initial_position is not None:
            self.main.set_position(self.config.initial_position, np.eye(3) * 1e-9)

    def _trim(self):
        horizon = self._events[-1].stamp_ns - self.config.history_s * 1e9
        drop = 0
        while drop < len(self._events) - 1 and self._events[drop].stamp_ns < horizon:
            drop += 1
        if drop:
            self._base = self._events[drop - 1].snapshot
            del self._events[:drop]

    def _track_rate(self, stamp_ns: int):
        if self._last_imu_ns is not None and stamp_ns > self._last_imu_ns:
            dt = (stamp_ns - self._last_imu_ns) * 1e-9
            self._dt_mean = dt if self._dt_mean is None else 0.98 * self._dt_mean + 0.02 * dt
            if self.counts.get('imu', 0) > 50 and abs(self._dt_mean * self.config.imu_rate_hz - 1.0) > 0.3:
                # Handled (the filter integrates the real dt) but worth a diagnostics warning.
                self.counts['imu_rate_mismatch'] = self.counts.get('imu_rate_mismatch', 0) + 1
        self._last_imu_ns = stamp_ns if self._last_imu_ns is None else max(stamp_ns, self._last_imu_ns)

    @property
    def measured_imu_rate_hz(self) -> float | None:
        return None if not self._dt_mean else 1.0 / self._dt_mean

    # --- processing ---------------------------------------------------------------------------
    def _process(self, e: _Event, first: bool):
        t = e.stamp_ns
        self.main.advance(t)
        handler = getattr(self, f'_apply_{e.kind}')
        handler(t, e.data, first)
        e.snapshot = self.main.snapshot()
        if first:
            self._newest_ns = t if self._newest_ns is None else max(self._newest_ns, t)

    def _result(self, kind: str, result, first: bool):
        if first:
            self._count(f'applied_{kind}' if result.accepted else f'gated_{kind}')

    def _apply_imu(self, t, data, first):
        gyro, accel = data
        m = self.main
        if m.last_imu is None and not m.orientation_set:
            m.filter.state.R = gravity_orientation(accel)
        m.last_imu = (gyro, accel)
        self._seen_imu = True

    def _apply_orientation(self, t, data, first):
        R, cov = data
        if not self.main.orientation_set:
            self.main.set_orientation(R, cov)
        else:
            self._result('orientation', self.main.filter.update_orientation(R, cov), first)

    def _apply_odom(self, t, data, first):
        v, cov = data
        self._result('odom', self.main.filter.update_body_velocity(v, cov), first)

    def _apply_vision(self, t, data, first):
        T, cov = data
        m = self.main
        if not (m.position_set and m.orientation_set):
            m.set_position(T[:3, 3], cov[:3, :3])
            m.set_orientation(T[:3, :3], cov[3:, 3:])
            accepted = True
        else:
            accepted = m.filter.update_pose(T, cov).accepted
            if first:
                self._count('applied_vision' if accepted else 'gated_vision')
            if not accepted and m.gated_since_ns is not None and t - m.gated_since_ns >= self.config.relock_after_s * 1e9:
                # Every target's pose refused for so long says the filter is lost, not the cameras: a gate
                # that only admits what agrees with a drifting estimate never lets it back. Re-seed the
                # pose from vision; the velocity, integrated through the drift, is no longer known either.
                m.set_position(T[:3, 3], cov[:3, :3])
                m.set_orientation(T[:3, :3], cov[3:, 3:])
                m.forget_velocity()
                accepted = True
                if first:
                    self._count('vision_relocks')
        m.gated_since_ns = None if accepted else (t if m.gated_since_ns is None else m.gated_since_ns)
        if accepted and first:
            self._last_vision_ns = t if self._last_vision_ns is None else max(self._last_vision_ns, t)

    def _apply_gps(self, t, data, first):
        p_enu, cov = data
        c = self.config
        m = self.main
        s = m.filter.state
        vision_tracking = self._recent(self._last_vision_ns, t, c.vision_timeout_s)
        if first and vision_tracking and m.position_set:
            p_antenna = s.p + s.R @ c.gps_lever_arm_body
            if c.gps_world == 'align':
                self.gps_alignment.add(p_enu, p_antenna, float(np.sqrt(max(cov[0, 0], cov[1, 1]))), t * 1e-9)
            self.offsets.record(t * 1e-9, p_enu, p_antenna)
        if c.gps_world == 'enu':
            to_world, R_align = (lambda p: p), np.eye(3)
        elif self.gps_alignment.alignment is not None:
            to_world, R_align = self.gps_alignment.alignment.apply, self.gps_alignment.alignment.R
        else:
            return
        if first:
            self._last_gps_ns = t
        if not (c.gps_in_main == 'always' or (c.gps_in_main == 'outage' and not vision_tracking)):
            return
        p_world, cov_world = to_world(p_enu), R_align @ cov @ R_align.T
        if not vision_tracking and c.outage_correction and self._last_vision_ns is not None and self.offsets.ready:
            if not self.offsets.fitted:
                self.offsets.fit(to_world)
            p_world = p_world + self.offsets.predict(t * 1e-9)
            if first:
                self._count('gps_offset_corrected')
        if not m.position_set:
            m.set_position(p_world - s.R @ c.gps_lever_arm_body, cov_world)
        else:
            self._result('gps', m.filter.update_position(p_world, cov_world, c.gps_lever_arm_body), first)

    # --- output -------------------------------------------------------------------------------
    def _output(self, stamp_ns: int, snapshot) -> FusedOutput | None:
        c = self.config
        s, _, last_imu, position_set = snapshot[:4]
        if not position_set:
            # No vision, GPS or configured start yet: a pose at the origin would be made up.
            self._count('outputs_before_fix')
            return None
        source = self.source
        T_world_body = make_transform(s.R, s.p)
        correction = np.zeros(3)
        vision_tracking = source in ('vision', 'hybrid')
        if not vision_tracking and self._last_vision_ns is not None:
            self._in_outage = True
        elif vision_tracking and self._in_outage:
            # Vision is back: start from where the output was and decay to the filter.
            self._in_outage = False
            if self._last_output is not None:
                p_last = (self._last_output.T_world_output @ self.T_camera_body)[:3, 3] \
                    if c.output_frame == 'camera' else self._last_output.T_world_output[:3, 3]
                self._rejoin = (stamp_ns, p_last - s.p)
        if vision_tracking and self._rejoin is not None:
            t0, offset = self._rejoin
            decay = np.exp(-(stamp_ns - t0) * 1e-9 / c.rejoin_time_constant_s)
            correction = offset * decay
            if decay < 1e-3:
                self._rejoin = None
        T_world_body[:3, 3] = s.p + correction
        T = T_world_body @ c.T_body_camera if c.output_frame == 'camera' else T_world_body
        M = np.zeros((6, 6))
        M[:3, :3] = s.P[0:3, 0:3]
        M[:3, 3:] = s.P[0:3, 6:9] @ s.R.T
        M[3:, :3] = M[:3, 3:].T
        M[3:, 3:] = s.R @ s.P[6:9, 6:9] @ s.R.T
        if c.output_frame == 'camera':
            # The camera sits at a lever arm from the body: body rotation errors move it.
            J = np.eye(6)
            J[:3, 3:] = -skew(s.R @ c.T_body_camera[:3, 3])
            M = J @ M @ J.T
        omega = np.zeros(3) if last_imu is None else last_imu[0] - s.bg
        out = FusedOutput(stamp_ns, T, M, s.v.copy(), omega, source, correction)
        if not np.all(np.isfinite(T)) or not np.all(np.isfinite(M)):
            # Never publish a NaN: start over and say so.
            self._count('diverged_resets')
            self._reset_state()
            raise FusionInputError('fusion filter diverged (non-finite state); reset')
        self._last_output = out
        return out


def _same(a: tuple, b: tuple) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b))
