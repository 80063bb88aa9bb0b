"""Marker detection backends behind one interface and one corner convention.

Every backend returns corners in OpenCV's pixel convention (centre of the top-left pixel at
(0, 0)) and OpenCV's order (top-left, top-right, bottom-right, bottom-left of the marker as
printed). AprilTag 3 reports pixel centres at +0.5 px and the corners of a tag as OpenCV's
[c1, c0, c3, c2]; ``apriltag_to_opencv_corners`` is the one place that maps them.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.dictionaries import APRILTAG_FAMILIES, MarkerDictionary
from ar_tracking.markers.pose import line_corner_motions

BACKENDS = ('aruco', 'apriltag')
# 'edges': subpix, then the four outer edges located and intersected (refine_corners_on_edges).
CORNER_REFINEMENTS = {
    'none': cv2.aruco.CORNER_REFINE_NONE,
    'subpix': cv2.aruco.CORNER_REFINE_SUBPIX,
    'contour': cv2.aruco.CORNER_REFINE_CONTOUR,
    'apriltag': cv2.aruco.CORNER_REFINE_APRILTAG,
    'edges': cv2.aruco.CORNER_REFINE_SUBPIX,
}
EDGE_SAMPLES = 16      # points located along each edge
EDGE_PROFILE = 21      # samples across an edge
MIN_EDGE_CONTRAST = 10.0  # grey levels between the black border and the white margin
# AprilTag corner k is OpenCV corner APRILTAG_ORDER[k] (the mapping is its own inverse).
APRILTAG_ORDER = (1, 0, 3, 2)
APRILTAG_PIXEL_OFFSET = 0.5


@dataclass
class Detection:
    """One decoded marker in one image."""
    marker_id: int
    corners_px: np.ndarray  # (4, 2) float64, OpenCV order and convention
    margin: float | None = None  # decoder confidence where the backend gives one
    hamming: int = 0
    # 'detected', or 'flow' when the corners were carried from the last frame by optical flow.
    source: str = 'detected'
    carried_frames: int = 0
    # (8, 8) covariance of the corners (x0, y0, ... y3) in ideal pixels, where the refinement
    # measured it (edges); None: independent corner noise of the tracker's corner_sigma_px.
    corner_covariance: np.ndarray | None = None


def apriltag_to_opencv_corners(corners) -> np.ndarray:
    return np.asarray(corners, dtype=np.float64)[list(APRILTAG_ORDER)] - APRILTAG_PIXEL_OFFSET


def opencv_to_apriltag_corners(corners) -> np.ndarray:
    return np.asarray(corners, dtype=np.float64)[list(APRILTAG_ORDER)] + APRILTAG_PIXEL_OFFSET


def as_gray(image: np.ndarray) -> np.ndarray:
    """uint8 mono from mono or BGR (what image_to_bgr gives)."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise MarkerConfigError(f'marker detection needs an 8-bit image, got {image.dtype}')
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    raise MarkerConfigError(f'marker detection needs a mono or BGR image, got shape {image.shape}')


class ArucoBackend:
    """cv2.aruco: every predefined and custom dictionary, subpixel corner refinement."""
    name = 'aruco'

    def __init__(self, dictionary: MarkerDictionary, corner_refinement: str = 'subpix'):
        if corner_refinement not in CORNER_REFINEMENTS:
            raise MarkerConfigError(f'corner refinement {corner_refinement!r} is not one of '
                                    f'{sorted(CORNER_REFINEMENTS)}')
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = CORNER_REFINEMENTS[corner_refinement]
        params.markerBorderBits = dictionary.border_bits
        self.dictionary = dictionary
        self.on_edges = corner_refinement == 'edges'
        self._detector = cv2.aruco.ArucoDetector(dictionary.cv_dictionary, params)

    def detect(self, gray: np.ndarray, geometry=None) -> list[Detection]:
        """``geometry`` (a pose.IdealPinhole) lets the edge refinement fit straight lines where
        they are straight: in the undistorted image."""
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return []
        # One conversion of the (1, 4, 2) float32 arrays: np.asarray on the tuple converts them one by one.
        corners = np.concatenate(corners).astype(np.float64)
        user_ids = self.dictionary.ids
        found = [int(user_ids[i]) for i in ids.ravel().tolist()]
        if not self.on_edges:
            return [Detection(marker_id=i, corners_px=c) for c, i in zip(corners, found)]
        cells = self.dictionary.marker_size_bits + 2 * self.dictionary.border_bits
        corners, covariances = refine_corners_on_edges(gray, corners, cells, geometry)
        return [Detection(marker_id=i, corners_px=c, corner_covariance=cov if np.all(np.isfinite(cov)) else None)
                for c, i, cov in zip(corners, found, covariances)]


def refine_corners_on_edges(gray: np.ndarray, corners: np.ndarray, cells: int, geometry=None) -> np.ndarray:
    """Corners (M, 4, 2) as the intersections of the four outer edges of each marker.

    cornerSubPix is made for chessboard X-corners; on the L-corners of a black square it is
    pulled inwards, 0.15 px on an 80 px marker and 0.35 px on a 15 px one, i.e. 2 % of the
    distance at 30 px. Here each edge is located at 16 points by the area of its profile
    (exact for a blurred step: the integral of the normalised profile over a window around
    the edge is the distance from the edge to the window's end), between the black level at
    the middle of the border cell and the white level at the middle of the margin cell; a
    line is fitted to each edge and consecutive lines intersected, in ideal (undistorted)
    pixels when ``geometry`` is given: a lens bends the edges of a large marker. Markers whose
    edges lack contrast, or whose corners would move more than half a cell, keep the input
    corners (and get a NaN covariance).

    Returns (corners (M, 4, 2), covariances (M, 8, 8)): the corners' covariance in ideal
    pixels from each line's offset and angle variance: its points' scatter about the fit (pooled
    over the marker's four edges, samples closer than a pixel counting as one) and, for the
    offset, the error of the two levels, which all points of an edge share. Corners that share
    an edge share its error, which is why an independent-noise model misstates the pose
    covariance of edge-fitted corners.
    """
    image_corners = corners
    if geometry is not None:
        corners = geometry.ideal(corners.reshape(-1, 2)).reshape(-1, 4, 2)
    a = corners
    d = np.roll(corners, -1, axis=1) - corners                       # edge i: corner i -> i + 1
    length = np.linalg.norm(d, axis=2)
    t = d / length[..., None]
    n = np.stack([t[..., 1], -t[..., 0]], axis=-1)
    centre = corners.mean(axis=1, keepdims=True)
    outward = np.sign(np.einsum('mek,mek->me', n, a + 0.5 * d - centre))
    n = n * outward[..., None]
    cell = length / cells
    reach = np.minimum(2.0, 0.45 * cell)                             # stay inside the border and margin cells
    s = np.linspace(0.12, 0.88, EDGE_SAMPLES)
    points = a[:, :, None, :] + s[None, None, :, None] * d[:, :, None, :]          # (m, 4, S, 2)
    u = np.linspace(-1.0, 1.0, EDGE_PROFILE)
    offsets = reach[..., None] * u                                                  # (m, 4, P)
    grid = points[:, :, :, None, :] + offsets[:, :, None, :, None] * n[:, :, None, None, :]
    levels_at = points[:, :, :, None, :] + (np.array([-0.5, 0.5]) * cell[..., None])[:, :, None, :, None] \
        * n[:, :, None, None, :]

    def sample(xy):
        # One remap for every point of every marker, on a float copy of just the pixels it reads;
        # an (N, 1, 2) float32 map is x, y interleaved.
        flat = xy.reshape(-1, 2)
        if geometry is not None:
            flat = geometry.image_from_ideal(flat)
        lo = np.clip(np.floor(flat.min(axis=0)).astype(int) - 2, 0, None)
        hi = np.minimum(np.ceil(flat.max(axis=0)).astype(int) + 3, [gray.shape[1], gray.shape[0]])
        patch = gray[lo[1]:hi[1], lo[0]:hi[0]].astype(np.float32)
        flat = np.ascontiguousarray((flat - lo).reshape(-1, 1, 2), dtype=np.float32)
        return cv2.remap(patch, flat, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(xy.shape[:-1])
    profile = sample(grid)                                                          # (m, 4, S, P)
    levels = sample(levels_at)                                                      # (m, 4, S, 2)
    dark, bright = np.median(levels[..., 0], axis=2), np.median(levels[..., 1], axis=2)   # (m, 4)
    contrast = bright - dark
    # Clipped only far beyond the two levels: clipping at them would cut the noise on one side of each
    # plateau, moving the edge by ~0.4 sigma times the plateau's length, and the white side is noisier.
    w = np.clip((profile - dark[..., None, None]) / np.maximum(contrast, 1e-6)[..., None, None], -0.5, 1.5)
    step = (2.0 * reach / (EDGE_PROFILE - 1))[..., None]
    integral = 0.5 * (w[..., 1:] + w[..., :-1]).sum(axis=3) * step
    # The levels are shared by all points of an edge, so their error moves the whole line, which the
    # fit's residuals cannot show: the profile's position moves by (dark length dD + bright length dB) / C.
    bright_length = integral.mean(axis=2)
    level_variance = (np.square(2.0 * reach - bright_length) * _median_variance(levels[..., 0])
                      + np.square(bright_length) * _median_variance(levels[..., 1])) / np.square(
                          np.maximum(contrast, 1e-6))
    edge_points = points + (reach[..., None] - integral)[..., None] * n[:, :, None, :]  # (m, 4, S, 2)
    mean = edge_points.mean(axis=2)
    centred = edge_points - mean[:, :, None, :]
    values, vectors = np.linalg.eigh(np.einsum('mesi,mesj->meij', centred, centred))
    normal, direction = vectors[..., 0], vectors[..., 1]                            # smallest eigenvalue first
    offset = np.einsum('mei,mei->me', normal, mean)
    # Corner i is where edge i - 1 meets edge i.
    A = np.stack([np.roll(normal, 1, axis=1), normal], axis=2)                      # (m, 4, 2, 2)
    b = np.stack([np.roll(offset, 1, axis=1), offset], axis=2)
    with np.errstate(all='ignore'):
        refined = np.linalg.solve(A + 1e-12 * np.eye(2), b[..., None])[..., 0]
    # Each edge's scatter has only EDGE_SAMPLES - 2 degrees of freedom: a variance that noisy makes its own
    # NEES wider than the chi-square. The four edges of a marker see the same image noise; a point's variance
    # scales with reach^2 / contrast^2 (the profile integral's), so the marker's four are pooled on that scale.
    scale = np.square(reach / np.maximum(contrast, 1e-6))
    point_variance = scale * np.mean(values[..., 0] / scale, axis=1, keepdims=True) / (EDGE_SAMPLES - 2)
    level_variance = scale * np.mean(level_variance / scale, axis=1, keepdims=True)
    covariances = _edge_corner_covariance(point_variance, centred, direction, A, refined, mean, length,
                                          level_variance)
    moved = np.linalg.norm(refined - corners, axis=2).max(axis=1)
    good = (contrast.min(axis=1) >= MIN_EDGE_CONTRAST) & np.all(np.isfinite(refined), axis=(1, 2)) \
        & (moved <= 0.5 * cell.min(axis=1))
    if geometry is not None and good.any():
        refined[good] = geometry.image_from_ideal(refined[good].reshape(-1, 2)).reshape(-1, 4, 2)
    covariances[~good] = np.nan
    return np.where(good[:, None, None], refined, image_corners), covariances


def _median_variance(samples: np.ndarray) -> np.ndarray:
    """(m, 4) variance of the median of each edge's samples (m, 4, S), from their spread (MAD):
    pi / 2 times the mean's for normal samples."""
    spread = 1.4826 * np.median(np.abs(samples - np.median(samples, axis=2, keepdims=True)), axis=2)
    return 0.5 * np.pi * np.square(spread) / samples.shape[2]


def _edge_corner_covariance(point_variance, centred, direction, A, corners, mean, length,
                            level_variance) -> np.ndarray:
    """(M, 8, 8) corner covariance from the four line fits of each marker: ``point_variance`` (M, 4)
    of their points and ``level_variance`` (M, 4) shared by all points of an edge, px^2 across each
    edge (see refine_corners_on_edges)."""
    samples = centred.shape[2]
    independent = np.minimum(samples, 0.76 * length + 1.0)
    along = np.einsum('mesi,mei->mes', centred, direction)
    offset_variance = point_variance / independent + level_variance
    angle_variance = point_variance / (np.sum(along**2, axis=2) * independent / samples)
    offset, turn = line_corner_motions(corners, A[:, :, 1], mean, direction)
    m = len(corners)
    G = np.stack([offset, turn], axis=-1).reshape(m, 8, 8)                          # corner xy, (line, do | dt)
    variances = np.stack([offset_variance, angle_variance], axis=2).reshape(m, 8)
    return np.einsum('mij,mj,mkj->mik', G, variances, G)


class AprilTagBackend:
    # refine_edges is off by default: on the shared real photos it loses 2 of 47 tags.
    """AprilTag 3 through pupil-apriltags; the OpenCV AprilTag dictionaries only."""
    name = 'apriltag'

    def __init__(self, dictionary: MarkerDictionary, quad_decimate: float = 1.0, refine_edges: bool = False,
                 threads: int = 1, max_hamming: int = 2):
        family = dictionary.apriltag_family
        if family is None:
            raise MarkerConfigError(f'the apriltag backend reads the AprilTag dictionaries only '
                                    f'({", ".join(APRILTAG_FAMILIES)}), not {dictionary.name}; '
                                    'use the aruco backend')
        self.dictionary = dictionary
        self.max_hamming = max_hamming
        self._detector = _safe_detector_class()(families=family, nthreads=threads, quad_decimate=quad_decimate,
                                  refine_edges=refine_edges)

    def detect(self, gray: np.ndarray, geometry=None) -> list[Detection]:
        """``geometry`` is not needed: AprilTag refines its own corners."""
        # pupil_apriltags segfaults on an image under 3 px a side; none under 8 px holds a tag anyway (the
        # smallest, tag16h5, is 8 modules across with its white border).
        if min(gray.shape[:2]) < 8:
            return []
        found = self._detector.detect(np.ascontiguousarray(gray))
        return [Detection(marker_id=int(d.tag_id), corners_px=apriltag_to_opencv_corners(d.corners),
                          margin=float(d.decision_margin), hamming=int(d.hamming))
                for d in found if d.hamming <= self.max_hamming]


def _safe_detector_class():
    """pupil_apriltags.Detector, destroyed in the right order.

    pupil-apriltags 1.0.4 frees the tag families before the detector, whose destructor still
    reads them: heap corruption that aborts the process later, at random (pupil-labs/apriltags
    PR #65, not released). Free the detector first, then the families.
    """
    from pupil_apriltags import Detector  # imported here: the aruco path does not need it

    class SafeDetector(Detector):
        def __del__(self):
            detector = getattr(self, 'tag_detector_ptr', None)
            if detector is None:
                return
            self.tag_detector_ptr = None
            self.libc.apriltag_detector_destroy.restype = None
            self.libc.apriltag_detector_destroy(detector)
            for family, pointer in self.tag_families.items():
                destroy = getattr(self.libc, f'{family}_destroy')
                destroy.restype = None
                destroy(pointer)
    return SafeDetector


def make_backend(dictionary: MarkerDictionary, backend: str = 'aruco', **options):
    """The detector for one dictionary: 'aruco' (cv2.aruco) or 'apriltag' (AprilTag 3)."""
    if backend == 'aruco':
        return ArucoBackend(dictionary, corner_refinement=options.get('corner_refinement', 'subpix'))
    if backend == 'apriltag':
        return AprilTagBackend(dictionary, quad_decimate=options.get('quad_decimate', 1.0),
                               refine_edges=options.get('refine_edges', False), threads=options.get('threads', 1))
    raise MarkerConfigError(f'marker backend {backend!r} is not one of {BACKENDS}')
