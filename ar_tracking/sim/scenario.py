"""Scenario YAML -> a validated scene: camera, objects, occluders, sensors and their truth.

Example (render frames in memory, no ROS)::

    from ar_tracking.sim import Scenario, render_frame
    scenario = Scenario.from_yaml('bags/scenarios/straight_in.yaml')
    truth = scenario.truth(2_000_000_000)            # {'camera': T_world_camera, 'marker0': T_world_marker0, ...}
    image = render_frame(scenario, 2_000_000_000, np.random.default_rng(0))   # uint8 (H, W, 3) BGR
    corners = scenario.marker_corners_px(2_000_000_000)   # {(object, id): (4, 2) distorted pixels}

Every error is a ScenarioError naming the file and the key (``objects[1].dictionary``).
"""
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel, CameraModelError, load_camera_yaml
from ar_tracking.errors import ArTrackingError, nearest_name, parse_yaml, read_yaml
from ar_tracking.geometry.transforms import invert_transform, make_transform, matrix_from_rpy, transform_points
from ar_tracking.meshes import Mesh, load_mesh, mesh_from_arrays
from ar_tracking.render.textures import (PlanarTexture, charuco_board, charuco_texture, chessboard_corners_target,
                                         chessboard_texture, image_texture, marker_corners_target, marker_texture)
from ar_tracking.sim.trajectory import ROTATION_KEYS, Trajectory, rotation_from_spec

NS = 1_000_000_000


class ScenarioError(ArTrackingError):
    """A scenario that cannot be simulated; the message names the file and the key."""


class _Section:
    """A mapping read with its key path, so every error can say where it is."""

    def __init__(self, data, path: str, source: str):
        if not isinstance(data, dict):
            raise ScenarioError(f'{source}: {path or "scenario"}: expected a mapping, got {type(data).__name__}')
        self.data, self.path, self.source = data, path, source
        # Every key asked for, present or not, and the sections read from this one: what ``check_keys`` knows.
        self.asked, self.children = set(), []

    def check_keys(self):
        """A ScenarioError at the first key of this section or those read from it that nothing asked for:
        a misspelt key would otherwise leave its default in place without a word."""
        for name in self.data:
            if name not in self.asked:
                self.fail(name, f'unknown key; {nearest_name(name, self.asked, "known here")}')
        for child in self.children:
            child.check_keys()

    def _get(self, name, default=None):
        self.asked.add(name)
        return self.data.get(name, default)

    def key(self, name) -> str:
        return f'{self.path}.{name}' if self.path else str(name)

    def fail(self, name, message):
        raise ScenarioError(f'{self.source}: {self.key(name)}: {message}')

    def has(self, name) -> bool:
        self.asked.add(name)
        return name in self.data

    def raw(self, name, default=None):
        return self._get(name, default)

    def section(self, name, default=None) -> '_Section':
        value = self._get(name, default)
        if value is None:
            self.fail(name, 'missing')
        child = _Section(value, self.key(name), self.source)
        self.children.append(child)
        return child

    def sections(self, name) -> list:
        value = self._get(name, [])
        if not isinstance(value, list):
            self.fail(name, f'expected a list, got {type(value).__name__}')
        children = [_Section(v, f'{self.key(name)}[{k}]', self.source) for k, v in enumerate(value)]
        self.children += children
        return children

    def number(self, name, default=None, low=None, high=None, positive=False, integer=False):
        value = self._get(name, default)
        if value is None:
            self.fail(name, 'missing')
        if isinstance(value, str):
            # PyYAML reads 1e-4 (no dot) as a string.
            try:
                value = float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(name, f'expected a number, got {value!r}')
        if not np.isfinite(value):
            self.fail(name, f'{value} is not finite')
        if integer and int(value) != value:
            self.fail(name, f'expected an integer, got {value}')
        if positive and not value > 0:
            self.fail(name, f'{value} must be positive')
        if (low is not None and value < low) or (high is not None and value > high):
            self.fail(name, f'{value} is outside [{low}, {high}]')
        return int(value) if integer else float(value)

    def vector(self, name, n, default=None):
        value = self._get(name, default)
        if value is None:
            self.fail(name, 'missing')
        try:
            v = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            self.fail(name, f'expected {n} numbers, got {value!r}')
        if v.size != n or not np.all(np.isfinite(v)):
            self.fail(name, f'expected {n} finite numbers, got {value!r}')
        return v

    def text(self, name, default=None, choices=None):
        value = self._get(name, default)
        if value is None:
            self.fail(name, 'missing')
        if not isinstance(value, str):
            self.fail(name, f'expected a string, got {value!r}')
        if choices is not None and value not in choices:
            self.fail(name, f'{value!r} is not one of {list(choices)}')
        return value

    def rotation(self, position) -> np.ndarray:
        """The rotation this section gives by one of ROTATION_KEYS (``rotation_from_spec``)."""
        self.asked.update(ROTATION_KEYS)
        return self.guard('rpy_deg', rotation_from_spec, self.data, position)

    def guard(self, name, func, *args, **kwargs):
        """Call func, turning any ArTrackingError into a ScenarioError at this key."""
        try:
            return func(*args, **kwargs)
        except ScenarioError:
            raise
        except ArTrackingError as exc:
            self.fail(name, str(exc))


def _pose(section: _Section, name: str) -> np.ndarray:
    """A pose mapping {position, rpy_deg | quat_xyzw | look_at} -> 4x4."""
    s = section.section(name)
    position = s.vector('position', 3, default=[0, 0, 0])
    R = s.rotation(position)
    return make_transform(R, position)


def _motion(section: _Section) -> Trajectory:
    """``trajectory: {waypoints: [...]}`` or a fixed ``pose``; identity when neither is given."""
    if section.has('trajectory'):
        traj = section.section('trajectory')
        waypoints = traj.raw('waypoints')
        return traj.guard('waypoints', Trajectory.from_waypoints, waypoints)
    if section.has('pose'):
        return Trajectory.static(_pose(section, 'pose'))
    return Trajectory.static(np.eye(4))


@dataclass
class Quad:
    """A printed planar texture rigidly attached to an object."""
    T_object_quad: np.ndarray
    texture: PlanarTexture


@dataclass
class SceneObject:
    name: str
    kind: str
    trajectory: Trajectory
    quads: list = field(default_factory=list)
    mesh: Mesh | None = None
    color: np.ndarray = field(default_factory=lambda: np.array([0.7, 0.7, 0.7], np.float32))
    cell_m: float = 0.0
    cell_contrast: float = 0.0
    seed: int = 0
    # Truth features: {feature_id: (N, 3) points in the object frame}, e.g. marker id -> 4 corners.
    features: dict = field(default_factory=dict)
    dictionary: str | None = None
    board: object = None


@dataclass
class Boom:
    """A rigid occluder fixed in the camera frame: world position = R_world_camera * offset + p_camera."""
    mesh: Mesh
    T_camera_boom: np.ndarray
    color: np.ndarray


@dataclass
class PatchOccluder:
    """Square patches growing from random points of each target until they cover ``fraction``."""
    targets: list
    fraction: float
    count: int
    start_s: float
    end_s: float
    color: np.ndarray
    # Patch centres per target in the target's frame.
    centres: dict = field(default_factory=dict)

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclass
class Imaging:
    rate_hz: float = 30.0
    encoding: str = 'bgr8'
    frame_id: str = 'camera_optical_frame'
    exposure: float = 1.0
    gain: float = 1.0
    gamma: float = 1.0
    gaussian_sigma: float = 0.0
    shot_full_well: float = 0.0
    blur_exposure_s: float = 0.0
    blur_samples: int = 1
    pixel_samples: int = 1            # per pixel side: a pixel averages pixel_samples^2 points of its area
    jpeg_quality: int = 90
    jpeg_in_raw: bool = False
    ambient: float = 0.35
    diffuse: float = 0.65
    light_direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    light_frame: str = 'camera'
    background: np.ndarray = field(default_factory=lambda: np.array([0.45, 0.45, 0.45], np.float32))
    low_light: float = 1.0
    gradient: tuple | None = None     # (from, to, angle_rad)
    glare: tuple | None = None        # (u, v, radius_px, strength)
    brightness_steps: list = field(default_factory=list)   # [(t_s, factor)], cumulative product


@dataclass
class ImuConfig:
    rate_hz: float
    frame_id: str
    T_camera_imu: np.ndarray
    time_offset_s: float
    gyro_noise_density: float
    gyro_random_walk: float
    accel_noise_density: float
    accel_random_walk: float
    gyro_bias: np.ndarray
    accel_bias: np.ndarray
    gravity_mps2: float = 9.80665


@dataclass
class GpsConfig:
    rate_hz: float
    frame_id: str
    datum: np.ndarray                 # lat_deg, lon_deg, alt_m (ellipsoid)
    T_enu_world: np.ndarray
    lever_arm_m: np.ndarray           # antenna in the IMU frame (camera frame without an IMU)
    sigma_h_m: float
    sigma_v_m: float
    outlier_probability: float
    outlier_m: float
    dropout_probability: float
    dropouts: list                    # [(start_s, end_s)]
    status: int


@dataclass
class MocapConfig:
    rate_hz: float
    frame_id: str
    T_mocap_world: np.ndarray
    time_offset_s: float
    bodies: list


@dataclass
class Scenario:
    name: str
    source: str
    text: str
    duration_s: float
    seed: int
    camera_model: CameraModel
    camera_trajectory: Trajectory
    imaging: Imaging
    objects: list
    booms: list
    patches: list
    imu: ImuConfig | None
    gps: GpsConfig | None
    mocap: MocapConfig | None

    # --- construction -------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path) -> 'Scenario':
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ScenarioError(f'{path}: cannot read scenario ({exc.strerror})') from exc
        except UnicodeDecodeError:
            raise ScenarioError(f'{path}: cannot read scenario (not a text file, so not YAML)') from None
        return cls.from_text(text, base_dir=path.parent, source=str(path))

    @classmethod
    def from_text(cls, text: str, base_dir=None, source: str = '<scenario>', camera_model: CameraModel | None = None):
        """Parse scenario YAML; relative file names resolve against ``base_dir``.

        ``camera_model`` overrides ``camera.info`` (a bag stores its camera_info next to the scenario).
        """
        data = parse_yaml(text, source, ScenarioError)
        root = _Section(data, '', source)
        base = Path(base_dir) if base_dir is not None else Path('.')
        seed = root.number('seed', default=0, integer=True, low=0)
        cam = root.section('camera')
        model = _camera_model(cam, base, camera_model)
        scenario = cls(
            name=root.text('name', default=Path(source).stem), source=source, text=text,
            duration_s=root.number('duration_s', positive=True), seed=seed, camera_model=model,
            camera_trajectory=_motion(cam), imaging=_imaging(cam), objects=[], booms=[], patches=[],
            imu=_imu(root.section('imu')) if root.has('imu') else None,
            gps=_gps(root.section('gps')) if root.has('gps') else None,
            mocap=None)
        names = set()
        for k, obj in enumerate(root.sections('objects')):
            o = _object(obj, base, seed + 101 * k)
            if o.name in names or o.name == 'camera':
                obj.fail('name', f'{o.name!r} is used twice (or is the reserved name "camera")')
            names.add(o.name)
            scenario.objects.append(o)
        rng = np.random.default_rng(seed + 7)
        for k, occ in enumerate(root.sections('occluders')):
            kind = occ.text('type', choices=('boom', 'patches'))
            if kind == 'boom':
                scenario.booms.append(_boom(occ, base))
            else:
                scenario.patches.append(_patches(occ, scenario, rng))
        if root.has('mocap'):
            scenario.mocap = _mocap(root.section('mocap'), ['camera'] + [o.name for o in scenario.objects])
        root.check_keys()
        return scenario

    # --- truth ----------------------------------------------------------------------------
    def frame_times_ns(self) -> np.ndarray:
        """Acquisition stamps of the camera frames (mid-exposure)."""
        n = int(np.floor(self.duration_s * self.imaging.rate_hz + 1e-9))
        return (np.arange(n) * (NS / self.imaging.rate_hz)).round().astype(np.int64)

    def truth(self, t_ns: int) -> dict:
        """{'camera': T_world_camera, <object name>: T_world_object, ...} at t_ns."""
        t_s = t_ns / NS
        out = {'camera': self.camera_trajectory.pose(t_s)}
        for obj in self.objects:
            out[obj.name] = obj.trajectory.pose(t_s)
        return out

    def T_camera_object(self, name: str, t_ns: int) -> np.ndarray:
        truth = self.truth(t_ns)
        return invert_transform(truth['camera']) @ truth[name]

    def object(self, name: str) -> SceneObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise ScenarioError(f'{self.source}: no object named {name!r}')

    def marker_corners_px(self, t_ns: int, in_view_only: bool = True) -> dict:
        """{(object, marker id): (4, 2) truth corners in the camera image, distortion included}.

        Only features in front of the camera (and inside the image with ``in_view_only``).
        Occlusion is not considered: see ``render_frame(..., with_truth=True)`` for visibility.
        """
        truth = self.truth(t_ns)
        T_camera_world = invert_transform(truth['camera'])
        out = {}
        for obj in self.objects:
            T = T_camera_world @ truth[obj.name]
            for fid, pts in obj.features.items():
                p = transform_points(T, pts)
                if np.any(p[:, 2] <= 1e-3):
                    continue
                uv = self.camera_model.project(p)
                if in_view_only and not _inside(uv, self.camera_model):
                    continue
                out[(obj.name, fid)] = uv
        return out


def _inside(uv, model):
    u, v = uv[:, 0], uv[:, 1]
    return bool(np.all((u >= 0) & (u <= model.width - 1) & (v >= 0) & (v <= model.height - 1)))


def _camera_model(cam: _Section, base: Path, override):
    if override is not None:
        # The bag's camera_info is what camera.info at camera.resolution made.
        cam.asked.update(('info', 'resolution'))
        return override.validate()
    info = cam.text('info')
    path = (base / info)
    try:
        model = load_camera_yaml(path)
    except CameraModelError as exc:
        cam.fail('info', str(exc))
    if cam.has('resolution'):
        w, h = cam.vector('resolution', 2)
        model = _scaled_model(model, int(w), int(h))
    return model


def _scaled_model(model: CameraModel, width: int, height: int) -> CameraModel:
    """The same lens at another resolution (intrinsics scaled, distortion unchanged)."""
    sx, sy = width / model.width, height / model.height
    S = np.diag([sx, sy, 1.0])
    K = S @ model.K
    K[0, 2] = (model.K[0, 2] + 0.5) * sx - 0.5
    K[1, 2] = (model.K[1, 2] + 0.5) * sy - 0.5
    P = model.P.copy()
    P[:2] = (S @ P)[:2]
    P[0, 2] = (model.P[0, 2] + 0.5) * sx - 0.5
    P[1, 2] = (model.P[1, 2] + 0.5) * sy - 0.5
    return CameraModel(width, height, K, model.D, model.distortion_model, model.R, P, model.camera_name).validate()


def _imaging(cam: _Section) -> Imaging:
    im = Imaging(
        rate_hz=cam.number('rate_hz', default=30.0, positive=True),
        encoding=cam.text('encoding', default='bgr8', choices=('bgr8', 'mono8', 'rgb8')),
        frame_id=cam.text('frame_id', default='camera_optical_frame'),
        exposure=cam.number('exposure', default=1.0, positive=True),
        gain=cam.number('gain', default=1.0, positive=True),
        gamma=cam.number('gamma', default=1.0, positive=True),
        jpeg_quality=cam.number('jpeg_quality', default=90, integer=True, low=1, high=100),
        jpeg_in_raw=bool(cam.raw('jpeg_in_raw', False)),
        pixel_samples=cam.number('pixel_samples', default=1, integer=True, low=1, high=8),
    )
    if cam.has('noise'):
        n = cam.section('noise')
        im.gaussian_sigma = n.number('gaussian_sigma', default=0.0, low=0.0)
        im.shot_full_well = n.number('shot_full_well', default=0.0, low=0.0)
    if cam.has('motion_blur'):
        b = cam.section('motion_blur')
        im.blur_exposure_s = b.number('exposure_s', positive=True)
        im.blur_samples = b.number('samples', default=4, integer=True, low=1, high=64)
    if cam.has('lighting'):
        light = cam.section('lighting')
        im.ambient = light.number('ambient', default=im.ambient, low=0.0)
        im.diffuse = light.number('diffuse', default=im.diffuse, low=0.0)
        d = light.vector('direction', 3, default=im.light_direction)
        if np.linalg.norm(d) < 1e-9:
            light.fail('direction', 'is the zero vector')
        im.light_direction = d / np.linalg.norm(d)
        im.light_frame = light.text('frame', default='camera', choices=('camera', 'world'))
        bg = light.raw('background', None)
        if bg is not None:
            im.background = (np.full(3, light.number('background', low=0.0, high=1.0), np.float32)
                             if not isinstance(bg, list) else light.vector('background', 3).astype(np.float32))
        im.low_light = light.number('low_light', default=1.0, positive=True)
        if light.has('gradient'):
            g = light.section('gradient')
            im.gradient = (g.number('from', low=0.0), g.number('to', low=0.0),
                           np.radians(g.number('angle_deg', default=0.0)))
        if light.has('glare'):
            g = light.section('glare')
            u, v = g.vector('center_px', 2)
            im.glare = (u, v, g.number('radius_px', positive=True), g.number('strength', positive=True))
        for step in light.sections('brightness_steps'):
            im.brightness_steps.append((step.number('t_s', low=0.0), step.number('factor', positive=True)))
    return im


def _color(section: _Section, name: str, default) -> np.ndarray:
    """BGR albedo in [0, 1]."""
    if not section.has(name):
        return np.asarray(default, np.float32)
    value = section.raw(name)
    if isinstance(value, (int, float)):
        return np.full(3, section.number(name, low=0.0, high=1.0), np.float32)
    c = section.vector(name, 3)
    if np.any(c < 0) or np.any(c > 1):
        section.fail(name, f'colour {c.tolist()} must lie in [0, 1] (B, G, R)')
    return c.astype(np.float32)


def _load_mesh_at(section: _Section, base: Path) -> Mesh:
    if section.has('mesh'):
        name = section.text('mesh')
        scale = section.raw('scale', 1.0)
        if not isinstance(scale, str):
            scale = section.number('scale', default=1.0, positive=True)
        return section.guard('mesh', load_mesh, base / name, scale=scale)
    if section.has('shape'):
        return section.guard('shape', _primitive, section.section('shape'))
    section.fail('mesh', 'missing (give a mesh file or a shape)')


def _primitive(shape: _Section) -> Mesh:
    """Procedural meshes for scenes that need no CAD file: box, cylinder, sphere."""
    import trimesh
    kind = shape.text('type', choices=('box', 'cylinder', 'sphere'))
    if kind == 'box':
        size = shape.vector('size_m', 3)
        if not np.all(size > 0):
            shape.fail('size_m', f'{size.tolist()} must be three positive lengths')
        m = trimesh.creation.box(extents=size)
    elif kind == 'cylinder':
        m = trimesh.creation.cylinder(radius=shape.number('radius_m', positive=True),
                                      height=shape.number('length_m', positive=True),
                                      sections=shape.number('sections', default=32, integer=True, low=3))
    else:
        m = trimesh.creation.icosphere(subdivisions=shape.number('subdivisions', default=3, integer=True, low=0,
                                                                 high=6),
                                       radius=shape.number('radius_m', positive=True))
    return mesh_from_arrays(m.vertices, m.faces, name=kind)


def _object(s: _Section, base: Path, seed: int) -> SceneObject:
    name = s.text('name')
    kind = s.text('type', choices=('marker', 'marker_map', 'chessboard', 'charuco', 'template', 'mesh'))
    obj = SceneObject(name=name, kind=kind, trajectory=_motion(s), seed=seed)
    if kind == 'marker':
        obj.dictionary = s.text('dictionary')
        size = s.number('size_m', positive=True)
        mid = s.number('id', integer=True, low=0)
        margin = s.number('margin_cells', default=1.0, low=0)
        tex = s.guard('dictionary', marker_texture, obj.dictionary, mid, size, margin)
        obj.quads.append(Quad(np.eye(4), tex))
        obj.features[mid] = marker_corners_target(size)
    elif kind == 'marker_map':
        obj.dictionary = s.text('dictionary')
        for m in _map_markers(s, base):
            tex = m.guard('id', marker_texture, obj.dictionary, m.number('id', integer=True, low=0),
                          m.number('size_m', positive=True), m.number('margin_cells', default=1.0, low=0))
            position = m.vector('position', 3)
            T = make_transform(m.rotation(position), position)
            mid = m.number('id', integer=True)
            if mid in obj.features:
                m.fail('id', f'marker {mid} appears twice in the map')
            obj.quads.append(Quad(T, tex))
            obj.features[mid] = transform_points(T, marker_corners_target(m.number('size_m')))
    elif kind == 'chessboard':
        cols, rows = s.number('cols', integer=True, low=2), s.number('rows', integer=True, low=2)
        sq = s.number('square_m', positive=True)
        obj.quads.append(Quad(np.eye(4), s.guard('cols', chessboard_texture, cols, rows, sq)))
        obj.features['corners'] = chessboard_corners_target(cols, rows, sq)
    elif kind == 'charuco':
        obj.dictionary = s.text('dictionary')
        cols, rows = s.number('cols', integer=True, low=2), s.number('rows', integer=True, low=2)
        sq, mk = s.number('square_m', positive=True), s.number('marker_m', positive=True)
        obj.quads.append(Quad(np.eye(4), s.guard('dictionary', charuco_texture, cols, rows, sq, mk, obj.dictionary)))
        obj.board = charuco_board(cols, rows, sq, mk, obj.dictionary)
        obj.features['corners'] = np.asarray(obj.board.getChessboardCorners(), float)
        for mid, pts in zip(np.asarray(obj.board.getIds()).ravel(), obj.board.getObjPoints()):
            obj.features[int(mid)] = np.asarray(pts, float).reshape(4, 3)
    elif kind == 'template':
        path = base / s.text('image')
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            s.fail('image', f'cannot read image {path}')
        tex = s.guard('width_m', image_texture, image, s.number('width_m', positive=True))
        obj.quads.append(Quad(np.eye(4), tex))
        obj.features['corners'] = tex.corners_target()
    else:
        obj.mesh = _load_mesh_at(s, base)
        obj.color = _color(s, 'color', obj.color)
        if s.has('texture'):
            t = s.section('texture')
            obj.cell_m = t.number('cell_m', positive=True)
            obj.cell_contrast = t.number('contrast', default=0.6, low=0.0, high=1.0)
    return obj


def _map_markers(s: _Section, base: Path) -> list:
    """Markers of a map: an explicit list, a file holding the list, or a regular grid."""
    if s.has('map_file'):
        path = base / s.text('map_file')
        try:
            data = read_yaml(path, what='marker map')
        except ArTrackingError as exc:
            s.fail('map_file', str(exc))
        return _Section(data, s.key('map_file'), str(path)).sections('markers')
    if s.has('grid'):
        g = s.section('grid')
        cols, rows = g.number('cols', integer=True, low=1), g.number('rows', integer=True, low=1)
        size, gap = g.number('size_m', positive=True), g.number('gap_m', low=0.0)
        first = g.number('first_id', default=0, integer=True, low=0)
        pitch = size + gap
        markers = []
        for r in range(rows):
            for c in range(cols):
                markers.append({'id': first + r * cols + c, 'size_m': size,
                                'position': [(c - (cols - 1) / 2) * pitch, ((rows - 1) / 2 - r) * pitch, 0.0],
                                'margin_cells': g.number('margin_cells', default=1.0, low=0)})
        return [_Section(m, f'{g.path}[{k}]', s.source) for k, m in enumerate(markers)]
    markers = s.sections('markers')
    if not markers:
        s.fail('markers', 'a marker map needs markers, map_file or grid')
    return markers


def _boom(s: _Section, base: Path) -> Boom:
    offset = s.vector('offset_m', 3)
    T = make_transform(s.rotation(offset), offset)
    return Boom(_load_mesh_at(s, base), T, _color(s, 'color', [0.15, 0.15, 0.18]))


def _patches(s: _Section, scenario: Scenario, rng: np.random.Generator) -> PatchOccluder:
    fraction = s.number('fraction', low=0.0, high=1.0)
    names = s.raw('targets', 'all')
    if names == 'all':
        names = [o.name for o in scenario.objects]
    if not isinstance(names, list) or not names:
        s.fail('targets', f'expected a list of object names or "all", got {names!r}')
    known = {o.name: o for o in scenario.objects}
    for n in names:
        if n not in known:
            s.fail('targets', f'no object named {n!r} (objects: {sorted(known)})')
    occ = PatchOccluder(names, fraction, s.number('count', default=3, integer=True, low=1, high=64),
                        s.number('start_s', default=0.0, low=0.0), s.number('end_s', default=1e9, low=0.0),
                        _color(s, 'color', [0.2, 0.22, 0.25]))
    for n in names:
        obj = known[n]
        if obj.mesh is not None:
            occ.centres[n] = obj.mesh.sample_surface(occ.count, rng)
        else:
            pts = []
            for _ in range(occ.count):
                q = obj.quads[rng.integers(len(obj.quads))]
                corners = q.texture.corners_target()
                a, b = rng.random(2)
                p = corners[0] + a * (corners[1] - corners[0]) + b * (corners[3] - corners[0])
                pts.append(transform_points(q.T_object_quad, p)[0])
            occ.centres[n] = np.asarray(pts)
    return occ


def _imu(s: _Section) -> ImuConfig:
    R = matrix_from_rpy(*np.radians(s.vector('R_CI_rpy_deg', 3, default=[0, 0, 0])))
    return ImuConfig(
        rate_hz=s.number('rate_hz', default=200.0, low=1.0, high=10000.0),
        frame_id=s.text('frame_id', default='imu_link'),
        T_camera_imu=make_transform(R, s.vector('T_CI_m', 3, default=[0, 0, 0])),
        time_offset_s=s.number('time_offset_s', default=0.0),
        gyro_noise_density=s.number('gyro_noise_density', default=0.0, low=0.0),
        gyro_random_walk=s.number('gyro_random_walk', default=0.0, low=0.0),
        accel_noise_density=s.number('accel_noise_density', default=0.0, low=0.0),
        accel_random_walk=s.number('accel_random_walk', default=0.0, low=0.0),
        gyro_bias=s.vector('gyro_bias', 3, default=[0, 0, 0]),
        accel_bias=s.vector('accel_bias', 3, default=[0, 0, 0]),
        gravity_mps2=s.number('gravity_mps2', default=9.80665, positive=True))


def _gps(s: _Section) -> GpsConfig:
    datum = s.vector('datum', 3)
    if not (-90 <= datum[0] <= 90 and -180 <= datum[1] <= 180):
        s.fail('datum', f'latitude/longitude {datum[:2].tolist()} out of range')
    T_enu_world = _pose(s, 'world_in_enu') if s.has('world_in_enu') else np.eye(4)
    dropouts = []
    for d in s.sections('dropouts'):
        a, b = d.number('start_s', low=0.0), d.number('end_s', low=0.0)
        if b <= a:
            d.fail('end_s', f'{b} is not after start_s {a}')
        dropouts.append((a, b))
    return GpsConfig(
        rate_hz=s.number('rate_hz', default=5.0, low=0.1, high=100.0),
        frame_id=s.text('frame_id', default='gps_link'), datum=datum, T_enu_world=T_enu_world,
        lever_arm_m=s.vector('lever_arm_m', 3, default=[0, 0, 0]),
        sigma_h_m=s.number('sigma_h_m', default=0.02, low=0.0),
        sigma_v_m=s.number('sigma_v_m', default=0.04, low=0.0),
        outlier_probability=s.number('outlier_probability', default=0.0, low=0.0, high=1.0),
        outlier_m=s.number('outlier_m', default=10.0, low=0.0),
        dropout_probability=s.number('dropout_probability', default=0.0, low=0.0, high=1.0),
        dropouts=dropouts, status=s.number('status', default=2, integer=True, low=-1, high=2))


def _mocap(s: _Section, names: list) -> MocapConfig:
    bodies = s.raw('bodies', names)
    if not isinstance(bodies, list) or any(b not in names for b in bodies):
        s.fail('bodies', f'expected names among {names}, got {bodies!r}')
    return MocapConfig(
        rate_hz=s.number('rate_hz', default=100.0, positive=True),
        frame_id=s.text('frame_id', default='mocap'),
        T_mocap_world=_pose(s, 'world_in_mocap') if s.has('world_in_mocap') else np.eye(4),
        time_offset_s=s.number('time_offset_s', default=0.0), bodies=bodies)
