"""Detection over a HALCON-style pose range: trained edge templates matched by gradient orientation.

Training renders the model's visible edges for views on a sphere around a reference pose
(longitude x latitude, VIEW_SUBDIVIDE times finer than ``view_step_deg``), at the centre of
the image and the geometric-mean distance of the range, through the calibrated camera.
Camera roll and distance are not rendered: a roll is a rotation of the template about the
principal point, a distance change a scaling, both applied when the search runs. The trained
views are cached on disk.

Matching is LINE-2D-like: image gradient orientations are quantised into 8 bins over
180 degrees (polarity-free), spread over a neighbourhood at a weight falling with the
distance, and turned into 8 response maps of |cos| between a template point's orientation
and the best orientation near each pixel. A template's score at a position is the mean
response over its points: the fraction of model edge points that find an agreeing edge,
insensitive to any monotonic grey-level change. Each distance step runs, for the views of the
``view_step_deg`` grid, on the pyramid level that keeps its templates ~7 px in radius, all
templates of a level in one compiled pass over the response maps shifted by each distinct
template offset, which keeps only the best matches (``_best_matches``). The best coarse
matches are scored again one level finer on thinned edges (tighter spread, a third of a step
either way in roll and distance, nearby positions); the best distinct ones once more a level finer still, without
spread, against the trained views around theirs (the coarse view step is too coarse a start
for the refinement). From the finer check on, a match's score is taken relative to what the
clutter around it gives any template by chance (``Detector._chance``), so a marker's dense
pattern does not outrank a small plain object. The best distinct poses of those, and the best
of other places, become candidates (``Search``): each is refined by ``refine.refine_pose``
within the pose range, the best by support refined again at full resolution (after trying it
tilted), and the best of those must reach ``min_score`` with a false alarm of at most
``max_false_alarm``. Everything that does not depend on the image (the finer check's points of
every template as offsets into flattened response maps) is built once per detector, so the
finer checks are table look-ups; ``SearchEffort`` sets the grid step and how many matches are
checked and refined.
"""
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
from numba import njit

from ar_tracking.camera.model import CameraModel
from ar_tracking.errors import ArTrackingError
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, rotvec_to_matrix
from ar_tracking.markerless.edges import sample_visible, self_occlusion_map
from ar_tracking.markerless.model import ObjectModel
from ar_tracking.markerless.refine import EdgeImage, RefineResult, refine_pose

CACHE_VERSION = 5
N_BINS = 8
# Template radius (pixels) wanted at the pyramid level the coarse search runs on.
SEARCH_RADIUS_PX = 7.0
# Spread of the orientation maps (pixels at the search level): a template point finds its edge within it,
# at a weight falling with the distance.
SPREAD_PX = 2
SPREAD_WEIGHTS = (1.0, 0.75, 0.5)
# Gradient magnitude (grey levels per pixel) an image point needs to vote, at most (see VOTE_PERCENTILE).
VOTE_GRADIENT = 15.0
MIN_VOTE_GRADIENT = 5.0
# Percentile of the gradient magnitudes that sets the vote threshold between those two.
VOTE_PERCENTILE = 60
MAX_POINTS = 32
# How far (finer-level px) around each coarse match the finer check looks.
# Coarse positions kept per template: near the object many tie.
POSITIONS_PER_TEMPLATE = 4
# Fraction of a template-sized window that must hold voting edges for the window to be searched.
MIN_EDGE_DENSITY = 0.1
VERIFY_SHIFT_PX = 3
TEMPLATES_PER_POSITION = 2
PLACE_RADIUS_PX = 40.0
# Views are trained this many times finer than view_step_deg: the coarse search takes every
# VIEW_SUBDIVIDE-th, the last check before refinement the neighbours of the view it found.
VIEW_SUBDIVIDE = 2
# How far (pixels at its level) the last check looks around a verified match; it scores on thin edges
# without spread, where a view 10 degrees off no longer matches as well as the right one.
DESCEND_SHIFT_PX = 1
# Passes of the final refinement (level, search range): many short ones at full resolution, where a
# thin tool's depth is decided by a fraction of a pixel, the first two wide enough for a start a degree
# or two off.
FINAL_SCHEDULE = ((0, 3), (0, 3), (0, 2), (0, 1), (0, 1))
FINAL_ITERATIONS = 12
# Tilts of a quick result tried before the final refinement (degrees), each aligned by these passes.
TILT_DEG = 10.0
TILT_SCHEDULE = ((1, 3),)


# The false-alarm probability (``refine.RefineResult.false_alarm``) a detection may have at most. No prior
# backs it and a search refines tens of candidates a frame: on the scenarios' frames the tool's outline laid
# over marker 7's pattern reached 1e-2..1e-7 at scores up to 0.79, the true tool's detections from 1.5 m
# 1e-10 and less.
DETECT_MAX_FALSE_ALARM = 1e-8
# The score a detection must reach in the node and the CLI (and the bench's main figures), stricter than
# tracking's MIN_SCORE: no prior backs a detection. ``Detector``'s own default stays at 0.5, which tests use.
DETECT_MIN_SCORE = 0.75


class DetectionError(ArTrackingError):
    """A pose range or model that cannot be searched, naming the file and the reason."""


@dataclass(frozen=True)
class SearchEffort:
    """How hard detection looks (HALCON's greediness, the other way round).

    ``grid_step_px``: step of the coarse search grid at the search level (a match is at most
    step/2 px off a grid point; the spread is 2). The best ``verify_count`` coarse matches and
    the best ``verify_per_place`` of every PLACE_RADIUS_PX cell are checked one level finer;
    the best ``descend_count`` distinct poses of those plus the best of ``descend_places`` cells
    the best missed are checked again against the neighbouring views, the ``max_candidates``
    best of that last check plus the best of ``extra_candidates`` other cells are refined with
    ``quick_schedule`` and the ``final_candidates`` best of those with FINAL_SCHEDULE.
    """
    grid_step_px: int
    verify_count: int
    verify_per_place: int
    descend_count: int
    descend_places: int
    max_candidates: int
    extra_candidates: int
    quick_schedule: tuple
    final_candidates: int


# 'fast' is sized for the 0.3 s target over +-30 deg / full roll / 0.8-2.5 m (bench/bench_markerless.py: the
# box within it, the tool at its margin); 'thorough', about twice as slow, keeps twice the matches at every
# stage, for scenes where clutter outscores the object at the template stages. The quick refinement aligns a
# candidate in the image plane and depth at level 1, then frees the tilts only at full resolution: at level 1
# a thin part's tilt and depth are barely fixed by its blurred edges and a 6-DoF pass there slides along them
# (from the true pose of the bench's tool, by more than 1 % of the distance in about half the poses), which
# also left the support that ranks the candidates to a pose that was not yet at its best.
EFFORTS = {
    'fast': SearchEffort(3, 150, 2, 20, 8, 8, 2, ((1, 6, 4), (0, 3)), 2),
    'thorough': SearchEffort(2, 300, 3, 40, 24, 12, 4, ((1, 6, 4), (0, 4), (0, 3)), 3),
}


def search_effort(name: str, where: str) -> SearchEffort:
    """EFFORTS[name], or a DetectionError naming ``where`` the name came from."""
    if name not in EFFORTS:
        raise DetectionError(f'{where} {name!r} is not one of {sorted(EFFORTS)}')
    return EFFORTS[name]


@dataclass
class PoseRange:
    """Views around a reference pose, as HALCON's create_shape_model_3d takes them.

    The reference orientation ``reference_rpy_deg`` is T_camera_model's rotation at
    longitude = latitude = roll = 0 (REP 103 roll/pitch/yaw about the camera axes).
    Longitude turns the object about the camera's y axis, latitude about its x axis,
    roll about the optical axis; distance is the reference point's depth.
    """
    longitude_deg: tuple = (-30.0, 30.0)
    latitude_deg: tuple = (-30.0, 30.0)
    roll_deg: tuple = (-180.0, 180.0)
    distance_m: tuple = (0.8, 2.5)
    reference_rpy_deg: tuple = (0.0, 0.0, 0.0)
    view_step_deg: float = 20.0

    def view_angles(self, subdivide: int = 1) -> list:
        """(longitude, latitude) of the views, degrees, on the grid of ``view_step_deg`` cut ``subdivide`` times finer."""
        return [(lon, lat) for lon in _steps(self.longitude_deg, self.view_step_deg, subdivide)
                for lat in _steps(self.latitude_deg, self.view_step_deg, subdivide)]

    def view_rotations(self, subdivide: int = 1) -> list:
        R_ref = matrix_from_rpy(*np.radians(self.reference_rpy_deg))
        out = []
        for lon, lat in self.view_angles(subdivide):
            out.append(((lon, lat), rotvec_to_matrix([np.radians(lat), 0, 0])
                        @ rotvec_to_matrix([0, np.radians(lon), 0]) @ R_ref))
        return out

    def validate(self) -> 'PoseRange':
        """Self, or a DetectionError naming the first bad field: ranges are (low, high) with low <= high, the
        distances positive, the latitudes within +-90 deg, the view step positive."""
        for name in ('longitude_deg', 'latitude_deg', 'roll_deg', 'distance_m'):
            bounds = getattr(self, name)
            if len(bounds) != 2 or not all(np.isfinite(bounds)) or bounds[0] > bounds[1]:
                raise DetectionError(f'pose range: {name} {list(bounds)} must be two finite numbers, low <= high')
        if self.distance_m[0] <= 0:
            raise DetectionError(f'pose range: distance_m {list(self.distance_m)} must be positive')
        if self.latitude_deg[0] < -90 or self.latitude_deg[1] > 90:
            raise DetectionError(f'pose range: latitude_deg {list(self.latitude_deg)} must lie within -90..90')
        if len(self.reference_rpy_deg) != 3 or not all(np.isfinite(self.reference_rpy_deg)):
            raise DetectionError(f'pose range: reference_rpy_deg {list(self.reference_rpy_deg)} must be three numbers')
        if not self.view_step_deg > 0:
            raise DetectionError(f'pose range: view_step_deg {self.view_step_deg} must be positive')
        return self

    @classmethod
    def from_dict(cls, data: dict) -> 'PoseRange':
        fields = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in data.items()}
        return cls(**fields)


def _steps(bounds, step_deg, subdivide: int = 1):
    """Angles from bounds[0] to bounds[1] at most ``step_deg`` apart, each interval cut in ``subdivide``."""
    lo, hi = float(bounds[0]), float(bounds[1])
    n = max(1, int(np.ceil((hi - lo) / step_deg - 1e-9)) + 1) if hi > lo else 1
    return np.linspace(lo, hi, subdivide * (n - 1) + 1) if n > 1 else np.array([0.5 * (lo + hi)])


@dataclass
class View:
    angles_deg: tuple
    R_camera_model: np.ndarray
    offsets_px: np.ndarray      # (N, 2) edge points relative to the reference point's pixel, at distance_m
    orientation: np.ndarray     # (N,) normal angle in [0, pi)


@dataclass
class ShapeModel:
    """The trained views of one model for one camera and pose range."""
    views: list
    distance_m: float
    pose_range: PoseRange


def _cache_key(model: ObjectModel, camera: CameraModel, pose_range: PoseRange) -> str:
    h = hashlib.sha1()
    for array in (model.vertices, model.faces, model.edge_points, model.reference_point, camera.K, camera.D):
        h.update(np.ascontiguousarray(array, dtype=float).tobytes())
    h.update(json.dumps([CACHE_VERSION, camera.width, camera.height, asdict(pose_range)], default=list).encode())
    return h.hexdigest()[:20]


def train(model: ObjectModel, camera: CameraModel, pose_range: PoseRange, cache_dir=None,
          progress: bool = True) -> ShapeModel:
    """Render the views of the pose range (cached in ``cache_dir`` when given) with a progress bar."""
    from tqdm import tqdm

    try:
        pose_range.validate()
    except DetectionError as exc:
        raise DetectionError(f'{model.path}: {exc}') from exc
    d_lo, d_hi = pose_range.distance_m
    distance = float(np.sqrt(d_lo * d_hi))
    cache_file = None
    if cache_dir is not None:
        cache_file = Path(cache_dir) / f'{Path(model.path).stem}-{_cache_key(model, camera, pose_range)}.npz'
        if cache_file.is_file():
            return _load_cache(cache_file, pose_range)
    centred = np.array([0.0, 0.0, distance])
    views = []
    for angles, R in tqdm(pose_range.view_rotations(VIEW_SUBDIVIDE), desc=f'training {model.name}', unit='view',
                          disable=not progress, leave=False):
        T = make_transform(R, centred - R @ model.reference_point)
        samples = sample_visible(model, camera, T, step_px=3.0, max_samples=400)
        if len(samples) < 12:
            continue
        ref_px = camera.project((T[:3, :3] @ model.reference_point + T[:3, 3])[None])[0]
        orientation = np.mod(np.arctan2(samples.normals[:, 1], samples.normals[:, 0]), np.pi)
        views.append(View(tuple(angles), R, samples.pixels - ref_px, orientation))
    if not views:
        raise DetectionError(f'{model.path}: no view of the pose range shows the model '
                             f'(longitude {pose_range.longitude_deg}, latitude {pose_range.latitude_deg} deg, '
                             f'distance {pose_range.distance_m} m)')
    extent = max(float(np.ptp(v.offsets_px, axis=0).max()) for v in views) * distance / d_lo
    if extent > max(camera.width, camera.height):
        raise DetectionError(f'{model.path}: at {d_lo:g} m the model spans {extent:.0f} px, larger than the '
                             f'{camera.width}x{camera.height} image: raise the minimum distance')
    shape = ShapeModel(views, distance, pose_range)
    if cache_file is not None:
        _save_cache(cache_file, shape)
    return shape


def _save_cache(path: Path, shape: ShapeModel) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DetectionError(f'{path.parent}: cannot make the cache folder of trained views ({exc.strerror})') from exc
    tmp = path.with_suffix('.tmp.npz')
    arrays = {'distance_m': np.array(shape.distance_m), 'count': np.array(len(shape.views))}
    for k, v in enumerate(shape.views):
        arrays[f'a{k}'] = np.array(v.angles_deg)
        arrays[f'R{k}'] = v.R_camera_model
        arrays[f'p{k}'] = v.offsets_px
        arrays[f'o{k}'] = v.orientation
    np.savez(tmp, **arrays)
    tmp.replace(path)


def _load_cache(path: Path, pose_range: PoseRange) -> ShapeModel:
    with np.load(path) as data:
        views = [View(tuple(data[f'a{k}']), data[f'R{k}'], data[f'p{k}'], data[f'o{k}'])
                 for k in range(int(data['count']))]
        return ShapeModel(views, float(data['distance_m']), pose_range)


def _ridge(mag: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Where the gradient magnitude is a maximum across the edge (the gradient direction, to 45 degrees)."""
    padded = np.pad(mag, 1)
    H, W = mag.shape
    direction = np.rint(angle / (np.pi / 4)).astype(np.int32) % 4
    out = np.zeros(mag.shape, bool)
    for k, (dx, dy) in enumerate([(1, 0), (1, 1), (0, 1), (-1, 1)]):
        ahead = padded[1 + dy:1 + dy + H, 1 + dx:1 + dx + W]
        behind = padded[1 - dy:1 - dy + H, 1 - dx:1 - dx + W]
        out |= (direction == k) & (mag >= ahead) & (mag > behind)
    return out


def _orientation_votes(level: EdgeImage, thin: bool = False) -> list:
    """Per bin, uint8 1 where an image point of that orientation bin votes.

    A dull object on a plain floor has weak edges, a textured scene strong ones everywhere: the
    threshold follows the image, between MIN_VOTE_GRADIENT and VOTE_GRADIENT. ``thin`` keeps only
    the edges' ridges: a blurred edge votes over several pixels across, which lets a template a
    pixel or two off (a neighbouring view) match as well as the right one.
    """
    mag, angle = cv2.cartToPolar(level.gx, level.gy)
    angle = np.mod(angle, np.pi)
    bins = np.minimum((angle / np.pi * N_BINS).astype(np.int32), N_BINS - 1)
    strong = mag >= np.clip(np.percentile(mag, VOTE_PERCENTILE), MIN_VOTE_GRADIENT, VOTE_GRADIENT)
    if thin:
        strong &= _ridge(mag, angle)
    return [((bins == b) & strong).astype(np.uint8) for b in range(N_BINS)]


def _orientation_responses(votes: list, spread_px: int = SPREAD_PX) -> np.ndarray:
    """(N_BINS, H, W) uint8: 255 x the best |cos| between each bin and the spread voting orientations
    (``_orientation_votes``), an orientation r pixels away counting SPREAD_WEIGHTS[r] as much as one in
    place (bytes: the finer checks gather millions of them, cheaper than floats).

    Without the fall-off, near the object (or any dense clutter) every template would score
    ~1 within the spread and the right one could not outrank its neighbours in view and roll.
    """
    out = None
    for radius in range(spread_px + 1):
        kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
        mask = np.zeros(votes[0].shape, np.uint8)
        for b in range(N_BINS):
            mask |= (cv2.dilate(votes[b], kernel) if radius else votes[b]) << b
        response = np.take(_RESPONSE_LUTS[radius], mask, axis=1)
        out = response if out is None else np.maximum(out, response, out=out)
    return out


def _bin_lut() -> np.ndarray:
    """(N_BINS, 256): best |cos| between each bin and the bins present in a bit mask."""
    centres = (np.arange(N_BINS) + 0.5) * np.pi / N_BINS
    lut = np.zeros((N_BINS, 256), np.float32)
    for m in range(1, 256):
        present = [b for b in range(N_BINS) if m >> b & 1]
        lut[:, m] = np.abs(np.cos(centres[:, None] - centres[present][None, :])).max(axis=1)
    return lut


# Per spread radius: the bytes a bit mask of bins gives each bin, the weight of that radius included.
_RESPONSE_LUTS = [np.rint(255 * weight * _bin_lut()).astype(np.uint8) for weight in SPREAD_WEIGHTS]


@dataclass
class Candidate:
    coarse_score: float
    T_camera_model: np.ndarray


def _place(pixel) -> tuple:
    """The cell of the image (PLACE_RADIUS_PX square, full resolution) a pixel falls in."""
    return int(pixel[0] // PLACE_RADIUS_PX), int(pixel[1] // PLACE_RADIUS_PX)


_COS_10_DEG = np.cos(np.radians(10.0))


def _near_any(T: np.ndarray, poses: list, distance_m: float) -> bool:
    """Whether T is within 2 % of the distance and 10 degrees of one of ``poses``."""
    if not poses:
        return False
    others = np.array(poses)
    near = np.linalg.norm(others[:, :3, 3] - T[:3, 3], axis=1) < 0.02 * distance_m
    # The angle of T_R^T R: its trace is the sum of T_R * R, elementwise.
    cos_angle = 0.5 * (np.einsum('ij,nij->n', T[:3, :3], others[:, :3, :3]) - 1)
    return bool(np.any(near & (cos_angle > _COS_10_DEG)))


def _best_per_place(score: np.ndarray, pixels: np.ndarray, per_place: int) -> np.ndarray:
    """Indices of the best ``per_place`` matches of every place (full-resolution ``pixels`` (E, 2))."""
    cells = (pixels // PLACE_RADIUS_PX).astype(np.int64)
    cell = cells[:, 0] * 100003 + cells[:, 1]
    order = np.lexsort((-score, cell))
    sorted_cell = cell[order]
    first = np.r_[0, np.nonzero(np.diff(sorted_cell))[0] + 1]
    rank = np.arange(len(order)) - np.repeat(first, np.diff(np.r_[first, len(order)]))
    return order[rank < per_place]


@njit(cache=True, nogil=True)
def _keep_if_better(values, indices, v, index):
    """Insert (v, index) into ``values`` (sorted best first) and ``indices`` if v beats the last, which drops out."""
    i = values.size - 1
    if v > values[i]:
        while i > 0 and v > values[i - 1]:
            values[i], indices[i] = values[i - 1], indices[i - 1]
            i -= 1
        values[i], indices[i] = v, index


@njit(cache=True, nogil=True)
def _best_matches(indptr, indices, multiplicity, counts, shifted, busy, k, m):
    """Every template's score at every position, kept only as the k best positions of every template and
    the m best templates of every position, as (indices, scores) each, best first (ties: the first).

    A template (row t of a CSR matrix: ``indices`` into the rows of ``shifted``, each its ``multiplicity``
    times, ``counts[t]`` points in all) scores the mean of its points' response bytes (``shifted`` (K, P),
    uint8) at each position; positions not ``busy`` score 0. One template's scores at a time, summed in
    integers from bytes: a float matrix of every template at every position is most of detection's
    memory traffic.
    """
    n_t, n_p = indptr.size - 1, shifted.shape[1]
    best = np.zeros((n_t, k), np.int64)
    best_score = np.full((n_t, k), -np.inf, np.float32)
    own = np.zeros((n_p, m), np.int64)
    own_score = np.full((n_p, m), -np.inf, np.float32)
    total = np.empty(n_p, np.int32)
    for t in range(n_t):
        total[:] = 0
        for j in range(indptr[t], indptr[t + 1]):
            row, w = shifted[indices[j]], multiplicity[j]
            for p in range(n_p):
                total[p] += w * row[p]
        scale = 1.0 / (255.0 * counts[t])
        for p in range(n_p):
            v = np.float32(total[p] * scale) if busy[p] else np.float32(0.0)
            _keep_if_better(best_score[t], best[t], v, p)
            _keep_if_better(own_score[p], own[p], v, t)
    return best, best_score, own, own_score


def _shifted_responses(response: np.ndarray, keys: np.ndarray, pad: int, grid_shape: tuple,
                       step: int) -> np.ndarray:
    """(K, h*w): row k = response map keys[k, 0] shifted by keys[k, 1:] (padded), on a grid of ``step``.

    On a grid of step s every shift is one contiguous block of one of the s^2 phase images:
    block copies instead of a (K, h*w) index array.
    """
    _, H, W = response.shape
    h, w = grid_shape
    padded = np.zeros((N_BINS, H + 2 * pad + step, W + 2 * pad + step), response.dtype)
    padded[:, pad:pad + H, pad:pad + W] = response
    out = np.empty((len(keys), h, w), response.dtype)
    for py in range(step):
        for px in range(step):
            group = np.nonzero((keys[:, 1] % step == py) & (keys[:, 2] % step == px))[0]
            if group.size:
                phase = np.ascontiguousarray(padded[:, py::step, px::step])
                windows = np.lib.stride_tricks.sliding_window_view(phase, (h, w), axis=(1, 2))
                out[group] = windows[keys[group, 0], keys[group, 1] // step, keys[group, 2] // step]
    return out.reshape(len(keys), h * w)


def _best_shifted_mean(flat: np.ndarray, index: np.ndarray, width: int, radius: int) -> np.ndarray:
    """Mean of ``flat[index]`` (response bytes, as |cos| in [0, 1]) over the last axis for every
    shift within +-radius pixels (row width ``width``): shape index.shape[:-1] + ((2 radius + 1)^2,),
    shifts row-major from (-radius, -radius)."""
    side = 2 * radius + 1
    dy, dx = np.divmod(np.arange(side * side), side)
    shifts = (dy - radius) * width + dx - radius
    sums = _shifted_sums(flat, index.reshape(-1, index.shape[-1]), shifts)
    means = sums.astype(np.float32) * np.float32(1.0 / (255 * index.shape[-1]))
    return means.reshape(index.shape[:-1] + (side * side,))


@njit(cache=True, nogil=True)
def _shifted_sums(flat, index, shifts):
    """(R, S) int32: per row of ``index`` (R, N), the sum of ``flat`` at its points moved by each of ``shifts``.
    Compiled: a shift's points are a scattered gather, but a point's shifts are a few short runs of one
    neighbourhood, which a loop reads from cache."""
    out = np.zeros((index.shape[0], shifts.size), np.int32)
    for row in range(index.shape[0]):
        for n in range(index.shape[1]):
            base = index[row, n]
            for k in range(shifts.size):
                out[row, k] += flat[base + shifts[k]]
    return out


def _thin_votes(pyramid, level: int, cache: dict) -> list:
    """The thinned votes of a pyramid level, kept in ``cache``: a level's finer check and last check share them."""
    key = ('votes', level)
    if key not in cache:
        cache[key] = _orientation_votes(pyramid[level], thin=True)
    return cache[key]


def _above_chance(score, chance):
    """A template score rescaled from what the clutter around it gives by chance (0) to a perfect match (1)."""
    return (score - chance) / (1 - chance)


def _padded_flat(response: np.ndarray, pad: int) -> tuple:
    """The response maps zero-padded by ``pad`` and flattened, with the padded (H, W)."""
    n, H, W = response.shape
    padded = np.zeros((n, H + 2 * pad, W + 2 * pad), response.dtype)
    padded[:, pad:pad + H, pad:pad + W] = response
    return padded.reshape(-1), padded.shape[1:]


class Detector:
    """Searches one trained model in whole images."""

    def __init__(self, model: ObjectModel, camera: CameraModel, shape: ShapeModel, min_score: float = 0.5,
                 coarse_min_score: float = 0.6, effort: str = 'fast',
                 max_false_alarm: float = DETECT_MAX_FALSE_ALARM):
        self.model, self.camera, self.shape = model, camera, shape
        self.min_score = min_score
        self.max_false_alarm = max_false_alarm
        self.coarse_min_score = coarse_min_score
        self.effort = search_effort(effort, f'{model.path}: detection effort')
        self._coarse_views, self._children = self._view_tree()
        # Every view's edge points for the finer checks (more than the coarse templates keep).
        keep = [np.linspace(0, len(v.offsets_px) - 1, 2 * MAX_POINTS).astype(int) for v in shape.views]
        self._points = np.stack([v.offsets_px[k] for v, k in zip(shape.views, keep)])         # (V, N, 2)
        self._orient = np.stack([v.orientation[k] for v, k in zip(shape.views, keep)])        # (V, N)
        self._templates = self._build_templates()
        self._sparse = {level: self._sparse_level(templates) for level, templates in self._templates.items()}
        self._fine = {level: self._fine_level(level, templates) for level, templates in self._templates.items()}
        self._flat_cache = {}
        # Zero margin of the finer response maps: no finer-check point or shift falls outside them.
        self._fine_pad = 1 + VERIFY_SHIFT_PX + max(int(max(np.abs(f[0]).max(), np.abs(f[1]).max()))
                                                   for f in self._fine.values())
        # ... nor any point of the last check, a level finer still and up to a distance step nearer.
        radius0 = float(np.linalg.norm(self._points, axis=-1).max())
        for level, (*_, params, _pad) in self._sparse.items():
            scale = shape.distance_m / params[:, 2].min() * params[:, 4].max() / 2 ** max(level - 2, 0)
            self._fine_pad = max(self._fine_pad, int(np.ceil(radius0 * scale)) + DESCEND_SHIFT_PX + 2)

    def _view_tree(self) -> tuple:
        """Indices of the views the coarse search uses (the view_step_deg grid), and per view the trained
        views within half a coarse step of it (itself included): where the last check looks."""
        pr = self.shape.pose_range
        angles = np.array([v.angles_deg for v in self.shape.views], float)
        on_grid = np.array(pr.view_angles(), float)
        coarse = [k for k, a in enumerate(angles) if np.abs(on_grid - a).max(axis=1).min() < 1e-6]
        half = np.array([0.5 * np.diff(_steps(b, pr.view_step_deg)).max(initial=0.0)
                         for b in (pr.longitude_deg, pr.latitude_deg)])
        children = [np.nonzero(np.all(np.abs(angles - a) <= half + 1e-6, axis=1))[0] for a in angles]
        return coarse, children

    def _fine_level(self, level: int, templates: list) -> tuple:
        """Each template of a level one pyramid level finer, with a third of a step either way in roll and
        distance (9 variants, the template itself in the middle): integer point offsets (T, 9, N) from the
        finer level's pixel of the coarse position, orientation bins, and each variant's roll and distance.

        None of it depends on the image, so the finer checks are table look-ups.
        """
        fine = max(level - 1, 0)
        step = 2 ** (level - fine)
        thirds = np.array([-1.0, 0.0, 1.0]) / 3
        params = np.array([t[2:] for t in templates], float)          # view, roll, d, roll step, ratio
        rolls = (params[:, 1:2] + params[:, 3:4] * thirds[None, :])[:, None, :].repeat(3, axis=1).reshape(-1, 9)
        dists = (params[:, 2:3] * params[:, 4:5] ** thirds[None, :])[:, :, None].repeat(3, axis=2).reshape(-1, 9)
        views = params[:, 0].astype(int)
        points, orient = self._points[views], self._orient[views]                                # (T, N, 2), (T, N)
        scale = self.shape.distance_m / dists / 2 ** fine                                        # (T, 9)
        c, sn = np.cos(rolls)[..., None], np.sin(rolls)[..., None]
        # The coarse pixel x maps to step * x + (step - 1) / 2 at the finer level.
        centre = 0.5 * (step - 1)
        x = (points[:, None, :, 0] * c - points[:, None, :, 1] * sn) * scale[..., None] + centre
        y = (points[:, None, :, 0] * sn + points[:, None, :, 1] * c) * scale[..., None] + centre
        bins = (np.mod(orient[:, None, :] + rolls[..., None], np.pi) / np.pi * N_BINS).astype(np.int64) % N_BINS
        return np.rint(x).astype(np.int64), np.rint(y).astype(np.int64), bins, rolls, dists, fine, step

    def _flat_offsets(self, level: int, padded_shape: tuple, pad: int) -> np.ndarray:
        """The level's finer-check points as offsets into flattened padded response maps, (T, 9, N)."""
        key = (level, padded_shape, pad)
        if key not in self._flat_cache:
            x, y, bins, *_ = self._fine[level]
            Hp, Wp = padded_shape
            self._flat_cache[key] = bins * (Hp * Wp) + (y + pad) * Wp + x + pad
        return self._flat_cache[key]

    @staticmethod
    def _sparse_level(templates):
        """All templates of a level as one sparse (templates x distinct (bin, dy, dx)) matrix of how many of
        a template's points have each (bin, offset), with each template's number of points.

        A template's score at a position is then the mean over its points of the response maps shifted
        by each distinct offset (``_best_matches``).
        """
        from scipy.sparse import csr_matrix

        triplets = np.concatenate([np.column_stack([bins, q[:, 1], q[:, 0]]) for q, bins, *_ in templates])
        pad = int(np.abs(triplets[:, 1:]).max()) + 1
        keys, inverse = np.unique(triplets, axis=0, return_inverse=True)
        counts = np.array([len(bins) for _, bins, *_ in templates])
        row = np.repeat(np.arange(len(templates)), counts)
        # Duplicate (bin, offset) pairs in one template (rounding) add up, as they should.
        matrix = csr_matrix((np.ones(len(row), np.int32), (row, inverse.reshape(-1))),
                            shape=(len(templates), len(keys)))
        keys = keys + [0, pad, pad]
        params = np.array([t[2:] for t in templates], float)
        return keys, matrix, counts, params, pad

    def _build_templates(self):
        """Per pyramid level: (point offsets (T, N, 2) int at that level, bins (T, N), pose parameters)."""
        d_lo, d_hi = self.shape.pose_range.distance_m
        r_lo, r_hi = np.radians(self.shape.pose_range.roll_deg)
        radius0 = max(float(np.linalg.norm(v.offsets_px, axis=1).max()) for v in self.shape.views)
        by_level = {}
        d = d_lo
        while True:
            radius = radius0 * self.shape.distance_m / d
            level = int(np.clip(np.floor(np.log2(max(radius / SEARCH_RADIUS_PX, 1.0))), 0, 3))
            radius_level = radius / 2 ** level
            # Distance step: the outermost template point moves by 1.5 spreads.
            ratio = 1 + 1.5 * SPREAD_PX / radius_level
            n_roll = max(1, int(np.ceil((r_hi - r_lo) / (1.5 * SPREAD_PX / radius_level))))
            full_turn = r_hi - r_lo >= 2 * np.pi - 1e-9
            rolls = r_lo + (r_hi - r_lo) * (np.arange(n_roll) / n_roll if full_turn
                                            else np.linspace(0, 1, n_roll) if n_roll > 1 else np.array([0.5]))
            for view_index in self._coarse_views:
                view = self.shape.views[view_index]
                keep = np.linspace(0, len(view.offsets_px) - 1, min(MAX_POINTS, len(view.offsets_px))).astype(int)
                p = view.offsets_px[keep] * (self.shape.distance_m / d) / 2 ** level
                o = view.orientation[keep]
                for roll in rolls:
                    c, s = np.cos(roll), np.sin(roll)
                    q = p @ np.array([[c, s], [-s, c]])
                    bins = (np.mod(o + roll, np.pi) / np.pi * N_BINS).astype(np.int32) % N_BINS
                    by_level.setdefault(level, []).append((np.rint(q).astype(np.int32), bins, view_index, roll, d,
                                                           (r_hi - r_lo) / n_roll, ratio))
            if d >= d_hi:
                break
            d = min(d * ratio, d_hi)
        return by_level

    @property
    def n_templates(self) -> int:
        return sum(len(v) for v in self._templates.values())

    def candidates(self, pyramid: list) -> list:
        """Coarse matches as 6-DoF poses, best first."""
        fine_responses = {}
        found = []   # per level: (finer score, full-resolution pixel, level, template, position at the finer level)
        for level, (keys, rows, counts, params, pad) in self._sparse.items():
            response = _orientation_responses(_orientation_votes(pyramid[level]))
            _, H, W = response.shape
            ys, xs = np.mgrid[0:H:self.effort.grid_step_px, 0:W:self.effort.grid_step_px]
            # Only where edges are dense enough for a template to land: most of the image is background.
            radius = int(SEARCH_RADIUS_PX)
            density = cv2.blur((response.max(axis=0) > 0.9 * 255).astype(np.float32), (2 * radius + 1, 2 * radius + 1))
            busy = (density[ys, xs] >= MIN_EDGE_DENSITY).reshape(-1)
            if not busy.any():
                continue
            shifted = _shifted_responses(response, keys, pad, ys.shape, self.effort.grid_step_px)
            xs, ys = xs.reshape(-1), ys.reshape(-1)
            n_t, n_p = len(counts), len(xs)
            # Near the object the coarse scores saturate: keep a few positions per template, not just one.
            # Clutter elsewhere can take every template's best positions: each position also keeps its
            # own best templates, so the object is among the matches wherever it is.
            best, best_score, own, own_score = _best_matches(rows.indptr, rows.indices, rows.data, counts, shifted,
                                                             busy, min(POSITIONS_PER_TEMPLATE, n_p),
                                                             min(TEMPLATES_PER_POSITION, n_t))
            t, j = np.nonzero(best_score >= self.coarse_min_score)
            position = best[t, j]
            p2, t2 = np.repeat(np.arange(n_p), own.shape[1]), own.reshape(-1)
            keep = own_score.reshape(-1) >= self.coarse_min_score
            pairs = np.unique(np.concatenate([t * n_p + position, t2[keep] * n_p + p2[keep]]))
            t, position = pairs // n_p, pairs % n_p
            *_, fine, step = self._fine[level]
            if fine not in fine_responses:
                fine_responses[fine] = _padded_flat(_orientation_responses(_thin_votes(pyramid, fine, fine_responses),
                                                                           spread_px=1), self._fine_pad)
            flat, padded_shape = fine_responses[fine]
            offsets = self._flat_offsets(level, padded_shape, self._fine_pad)
            base = step * (ys[position] * padded_shape[1] + xs[position])
            score = _best_shifted_mean(flat, offsets[t, 4] + base[:, None], padded_shape[1], 1).max(axis=1)
            chance = self._chance(fine_responses, fine)[base + self._fine_pad * (padded_shape[1] + 1)]
            score = _above_chance(score, chance)
            pixels = (np.column_stack([xs[position], ys[position]]) + 0.5) * 2 ** level
            found.append((score, pixels, np.full(len(t), level), t, base))
        if not found:
            return []
        score, pixels, levels, templates, bases = (np.concatenate(c) for c in zip(*found))
        # Dense clutter (a marker map) makes every template score high there and can take every slot: the
        # best matches are joined by the best of each other place, so the object elsewhere is tried too.
        order = np.argsort(-score, kind='stable')
        chosen = np.union1d(order[:self.effort.verify_count],
                            _best_per_place(score, pixels, self.effort.verify_per_place))
        verified = []
        for level in np.unique(levels[chosen]):
            rows_ = chosen[levels[chosen] == level]
            verified += self._verify(int(level), fine_responses, templates[rows_], bases[rows_])
        verified.sort(key=lambda f: -f[0])
        chosen, poses, places = [], [], set()
        for match in verified:
            T = self._pose(*match[1:5])
            if _near_any(T, poses, match[4]):
                continue
            chosen.append(match)
            poses.append(T)
            places.add(_place(match[1]))
            if len(chosen) >= self.effort.descend_count:
                break
        for match in verified:
            if len(chosen) >= self.effort.descend_count + self.effort.descend_places:
                break
            if _place(match[1]) not in places:
                chosen.append(match)
                places.add(_place(match[1]))
        # Distinct matches can descend onto the same pose: each pose is refined once, which leaves its slot to
        # another.
        descended, poses = [], []
        for match in sorted(self._descend(pyramid, fine_responses, chosen), key=lambda f: -f[0]):
            T = self._pose(*match[1:5])
            if not _near_any(T, poses, match[4]):
                descended.append((match, T))
                poses.append(T)
        # Clutter can outscore the object here too: the best of each other place stays in.
        kept = descended[:self.effort.max_candidates]
        places = {_place(match[1]) for match, _ in kept}
        for match, T in descended[self.effort.max_candidates:]:
            if len(kept) >= self.effort.max_candidates + self.effort.extra_candidates:
                break
            if _place(match[1]) not in places:
                kept.append((match, T))
                places.add(_place(match[1]))
        return [Candidate(match[0], T) for match, T in kept]

    def _chance(self, responses: dict, key) -> np.ndarray:
        """The flattened padded map of how much more a template scores by chance around each pixel of the
        finer-check maps ``responses[key]`` than in the image's typical clutter.

        By chance is the mean response over bins, averaged over a template-sized box. In a marker's
        dense pattern every orientation is near everywhere and any template scores high there; on a
        plain floor only the object's own edges are. The image's median is taken off: where a texture
        covers the whole image, object and clutter get the same chance, and rescaling by all of it
        would only count the object's own edges against it.
        """
        if ('chance', key) not in responses:
            flat, (Hp, Wp) = responses[key]
            mean = flat.reshape(N_BINS, Hp, Wp).mean(axis=0, dtype=np.float32) * np.float32(1 / 255)
            side = 2 * int(2 * SEARCH_RADIUS_PX) + 1
            chance = cv2.blur(mean, (side, side))
            pad = self._fine_pad
            typical = float(np.median(chance[pad:Hp - pad, pad:Wp - pad]))
            responses[('chance', key)] = np.maximum(chance - typical, 0).reshape(-1)
        return responses[('chance', key)]

    def _descend(self, pyramid, responses: dict, matches: list) -> list:
        """Verified matches checked a level finer again, each against the trained views around its view (half
        a view step either way), a sixth of a step either way in roll and distance and nearby positions
        (+-DESCEND_SHIFT_PX): the view step of the coarse search is too coarse a start for refinement.
        Returns (score, full-resolution pixel, view, roll, distance) per match, in their order."""
        out = [None] * len(matches)
        fines = np.array([m[7] for m in matches])
        side = 2 * DESCEND_SHIFT_PX + 1
        sixths = np.array([-1.0, 0.0, 1.0]) / 6
        for fine in np.unique(fines):
            group = np.nonzero(fines == fine)[0]
            level = max(int(fine) - 1, 0)
            key = ('descend', level)
            if key not in responses:
                responses[key] = _padded_flat(_orientation_responses(_thin_votes(pyramid, level, responses),
                                                                     spread_px=0), self._fine_pad)
            flat, (Hp, Wp) = responses[key]
            _, u, view_index, roll, d, roll_step, ratio, _ = (np.array(c) for c in zip(*(matches[i] for i in group)))
            # Matches near the range's edge have fewer neighbouring views: the first stands in for the missing,
            # after the others, so the best is the same.
            children = [self._children[v] for v in view_index]
            width = max(len(c) for c in children)
            views = np.array([np.r_[c, np.repeat(c[:1], width - len(c))] for c in children])            # (G, C)
            rolls = np.repeat((roll[:, None] + roll_step[:, None] * sixths), 3, axis=1)                   # (G, 9)
            dists = np.tile(d[:, None] * ratio[:, None] ** sixths, (1, 3))
            c, sn = np.cos(rolls)[:, None, :, None], np.sin(rolls)[:, None, :, None]                     # (G, 1, 9, 1)
            scale = (self.shape.distance_m / dists / 2 ** level)[:, None, :, None]
            p, o = self._points[views][:, :, None], self._orient[views][:, :, None]     # (G, C, 1, N, 2), (G, C, 1, N)
            centre = (u + 0.5) / 2 ** level - 0.5                                                         # (G, 2)
            x = np.rint((p[..., 0] * c - p[..., 1] * sn) * scale + centre[:, 0, None, None, None]).astype(np.int64)
            y = np.rint((p[..., 0] * sn + p[..., 1] * c) * scale + centre[:, 1, None, None, None]).astype(np.int64)
            bins = (np.mod(o + rolls[:, None, :, None], np.pi) / np.pi * N_BINS).astype(np.int64) % N_BINS
            index = bins * (Hp * Wp) + (y + self._fine_pad) * Wp + x + self._fine_pad                    # (G, C, 9, N)
            score = _best_shifted_mean(flat, index, Wp, DESCEND_SHIFT_PX)                               # (G, C, 9, S)
            k_view, k_variant, k_shift = np.unravel_index(score.reshape(len(group), -1).argmax(axis=1),
                                                          score.shape[1:])
            shift = np.column_stack([k_shift % side, k_shift // side]).astype(float) - DESCEND_SHIFT_PX
            pixel = (centre + shift + 0.5) * 2 ** level - 0.5
            # A match centred off the image (an object partly out of view) takes the chance at the border.
            cxy = np.clip(np.rint(centre + shift).astype(int) + self._fine_pad, 0, [Wp - 1, Hp - 1])
            rows = np.arange(len(group))
            best = _above_chance(score[rows, k_view, k_variant, k_shift],
                                 self._chance(responses, key)[cxy[:, 1] * Wp + cxy[:, 0]])
            for j, i in enumerate(group):
                out[i] = (float(best[j]), pixel[j], int(views[j, k_view[j]]), float(rolls[j, k_variant[j]]),
                          float(dists[j, k_variant[j]]))
        return out

    def _verify(self, level: int, fine_responses: dict, templates: np.ndarray, bases: np.ndarray) -> list:
        """Score coarse matches of one level again one level finer, with a tighter spread, nearby positions
        (+-VERIFY_SHIFT_PX) and a third of a step either way in roll and distance.

        The coarse level only says where something of the right size and orientations is;
        at twice the template size the shape itself must agree. Returns (score, full-resolution
        pixel, view, roll, distance, roll step, distance ratio, finer level) per match.
        """
        *_, rolls, dists, fine, step = self._fine[level]
        flat, padded_shape = fine_responses[fine]
        Wp = padded_shape[1]
        offsets = self._flat_offsets(level, padded_shape, self._fine_pad)
        out = []
        for chunk in range(0, len(templates), 128):
            t, base = templates[chunk:chunk + 128], bases[chunk:chunk + 128]
            score = _best_shifted_mean(flat, offsets[t] + base[:, None, None], Wp, VERIFY_SHIFT_PX)   # (M, 9, S)
            best = score.reshape(len(t), -1).argmax(axis=1)
            combo, shift = np.unravel_index(best, score.shape[1:])
            side = 2 * VERIFY_SHIFT_PX + 1
            dy, dx = shift // side - VERIFY_SHIFT_PX, shift % side - VERIFY_SHIFT_PX
            best_score = _above_chance(score.reshape(len(t), -1)[np.arange(len(t)), best],
                                       self._chance(fine_responses, fine)[base + (dy + self._fine_pad) * Wp + dx
                                                                          + self._fine_pad])
            # Finer-level pixel of the match: step * coarse + (step - 1) / 2, moved by the best shift.
            cy, cx = np.divmod(base // step, Wp)
            pixels = (np.column_stack([step * cx + dx, step * cy + dy]).astype(float) + 0.5 * step) * 2 ** fine - 0.5
            params = self._sparse[level][3][t]
            out += [(float(best_score[i]), pixels[i], int(params[i, 0]), float(rolls[t[i], combo[i]]),
                     float(dists[t[i], combo[i]]), params[i, 3], params[i, 4], fine) for i in range(len(t))]
        return out

    def in_range(self, T_camera_model: np.ndarray) -> bool:
        """Whether a refined pose lies in the searched range (margin: one view step in longitude, latitude
        and roll, 10 % of distance).

        A pose outside it is a false match, e.g. one face of a box taken for the whole box
        seen head-on: every model edge of that view matches, so its score alone cannot tell;
        or a symmetric object turned onto itself (a square head a quarter turn round), which
        only the range tells from the pose it was set to find.
        """
        pr = self.shape.pose_range
        R = T_camera_model[:3, :3]
        ref = R @ self.model.reference_point + T_camera_model[:3, 3]
        if not 0.9 * pr.distance_m[0] <= ref[2] <= 1.1 * pr.distance_m[1]:
            return False
        # The direction to the camera in the reference orientation's axes gives longitude and latitude.
        R_ref = matrix_from_rpy(*np.radians(pr.reference_rpy_deg))
        ray = ref / np.linalg.norm(ref)
        c = R_ref @ R.T @ -ray
        lat = -np.arcsin(np.clip(c[1], -1, 1))
        lon = np.arctan2(c[0], -c[2])
        margin = pr.view_step_deg
        if not (pr.longitude_deg[0] - margin <= np.degrees(lon) <= pr.longitude_deg[1] + margin
                and pr.latitude_deg[0] - margin <= np.degrees(lat) <= pr.latitude_deg[1] + margin):
            return False
        if pr.roll_deg[1] - pr.roll_deg[0] >= 360 - 2 * margin:
            return True
        # What is left of the rotation once the ray and the view are taken out is the roll (see _pose).
        M = _ray_rotation(ray).T @ R @ R_ref.T @ (rotvec_to_matrix([lat, 0, 0]) @ rotvec_to_matrix([0, lon, 0])).T
        roll = np.degrees(np.arctan2(M[1, 0], M[0, 0]))
        centre = 0.5 * (pr.roll_deg[0] + pr.roll_deg[1])
        offset = (roll - centre + 180) % 360 - 180
        return bool(abs(offset) <= 0.5 * (pr.roll_deg[1] - pr.roll_deg[0]) + margin)

    def _pose(self, pixel, view_index, roll, distance) -> np.ndarray:
        ideal = self.camera.undistort_pixels(pixel[None])[0]
        ray = np.array([(ideal[0] - self.camera.cx) / self.camera.fx, (ideal[1] - self.camera.cy) / self.camera.fy, 1])
        R = (_ray_rotation(ray / np.linalg.norm(ray)) @ rotvec_to_matrix([0, 0, roll])
             @ self.shape.views[view_index].R_camera_model)
        return make_transform(R, ray * distance - R @ self.model.reference_point)

    def accepts(self, result: RefineResult) -> bool:
        """Whether a refined pose is believed without a prior: its score reaches ``min_score`` and its
        false-alarm probability (``RefineResult.false_alarm``) is at most ``max_false_alarm``."""
        return result.score >= self.min_score and result.false_alarm <= self.max_false_alarm

    def detect(self, pyramid: list) -> RefineResult | None:
        """The best refined candidate that the detector ``accepts``, or None."""
        return self.search(pyramid).step(pyramid)

    def search(self, pyramid: list) -> 'Search':
        """A detection on this image's candidates that can go on over the next images (``Search.step``)."""
        return Search(self, self.candidates(pyramid))

    def _quick(self, pyramid, T_camera_model: np.ndarray) -> RefineResult | None:
        result = refine_pose(self.model, self.camera, pyramid, T_camera_model, schedule=self.effort.quick_schedule,
                             iterations=6, max_samples=200)
        return result if result is not None and self.in_range(result.T_camera_model) else None

    def _final(self, pyramid, start: RefineResult, tilts: bool) -> RefineResult | None:
        """Full-resolution refinement of a quick result; with ``tilts``, from the best (by support) of it and
        its tilts.

        The quick passes leave out-of-plane rotation errors of 10-30 degrees (two views a coarse step
        apart look alike to the templates), which the full-resolution passes, a few pixels wide, cannot
        undo: the start is tilted by +-TILT_DEG about the camera's x and y axes through the reference
        point, each tilt aligned at level 1, and the best goes on.
        """
        starts = [start]
        # The tilts and the final passes stay within a view step of the start: its self-occlusion serves them all.
        occlusion = None if self.model.convex else self_occlusion_map(self.model, self.camera, start.T_camera_model)
        axes = np.radians(TILT_DEG) * np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])
        for axis in axes if tilts else ():
            T = self.model.turned_about_reference(start.T_camera_model, axis)
            tilted = refine_pose(self.model, self.camera, pyramid, T, schedule=TILT_SCHEDULE, iterations=6,
                                 max_samples=200, occlusion=occlusion)
            if tilted is not None:
                starts.append(tilted)
        best = max(starts, key=lambda r: r.support)
        result = refine_pose(self.model, self.camera, pyramid, best.T_camera_model, schedule=FINAL_SCHEDULE,
                             iterations=FINAL_ITERATIONS, occlusion=occlusion)
        return result if result is not None and self.in_range(result.T_camera_model) else None


def _ray_rotation(ray: np.ndarray) -> np.ndarray:
    """The rotation turning the optical axis onto the unit ``ray`` about their common normal."""
    axis = np.array([-ray[1], ray[0], 0.0])   # z x ray
    angle = np.arctan2(np.linalg.norm(axis), ray[2])
    return rotvec_to_matrix(axis / max(np.linalg.norm(axis), 1e-12) * angle)


class Search:
    """A detection's candidates, refined a batch at a time, each batch on the image of its own step.

    Coarse scores saturate near the object; a quick refinement of each candidate ranks them. The rank is
    the support (matched edge samples weighted by their closeness), not the fraction matched: a box face
    taken for a whole box seen head-on matches all of its few edges, the true pose more of them, and a
    wrong pose's matches on texture lie anywhere within the score's distance, a true pose's on its edges.
    A tracker that gives each frame a few candidates (``step(pyramid, budget)``) spreads one detection's
    cost over frames; the candidates of a slowly moving camera stay within the quick refinement's reach.
    """

    def __init__(self, detector: Detector, candidates: list):
        self.detector = detector
        self.pending = list(candidates)

    @property
    def done(self) -> bool:
        return not self.pending

    def step(self, pyramid, budget: int | None = None) -> RefineResult | None:
        """Refine the next ``budget`` candidates (all when None) on this image; the best if the detector
        ``accepts`` it, or None."""
        n = len(self.pending) if budget is None else max(1, int(budget))
        batch, self.pending = self.pending[:n], self.pending[n:]
        detector = self.detector
        quick = [r for r in (detector._quick(pyramid, c.T_camera_model) for c in batch) if r is not None]
        quick.sort(key=lambda r: -r.support)
        best = None
        # Only the best gets the tilts: the others are there for a best that is a wrong place altogether.
        for k, start in enumerate(quick[:detector.effort.final_candidates]):
            result = detector._final(pyramid, start, tilts=k == 0)
            if result is not None and (best is None or result.support > best.support):
                best = result
        return best if best is not None and detector.accepts(best) else None
