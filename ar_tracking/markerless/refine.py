"""6-DoF refinement: model-contour to image-edge distances, minimised by robust Gauss-Newton.

Each visible model-edge sample searches along its image normal for the strongest image
gradient whose direction agrees with the normal (polarity-free, so it survives any
monotonic or non-linear change of illumination), to sub-pixel precision; on a limb at full resolution only a
peak as sharp as a step's, which a shading ramp is not (``STEP_SHARPNESS``). The pose then
minimises the point-to-edge-line distances with Tukey weights re-estimated every
iteration, so edges hidden by an occluder (their match lands on the occluder's texture)
stop pulling. Coarse-to-fine over an image pyramid widens the capture range. While tracking, a
``PosePrior`` (the last pose and its uncertainty grown by a frame's motion) joins the edges in the
normal equations: a direction the edges barely fix (the turn of a part about its axis of symmetry)
stays where it was instead of following the one or two edges that see it, and the covariance
returned is the posterior's, so it grows while that direction is unseen. Model edges
running side by side closer than the level's blur are left out, all of them (``edges.sample_visible``):
the image shows them as one edge lying anywhere between them, as their contrasts have it.
Besides the score (the fraction of samples matched), a result carries its false alarm: how likely
the clutter around the pose matches as many samples by chance, which tells a small model laid over
a dense pattern from the object itself.
"""
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import bdtrc

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import skew
from ar_tracking.markerless.edges import EdgeSamples, sample_visible, self_occlusion_map
from ar_tracking.markerless.gauss_newton import TUKEY_C, gauss_newton, normal_jacobian, pose_offset
from ar_tracking.markerless.model import ObjectModel
from ar_tracking.render.visibility import OcclusionMap

# |cos| between the image gradient and the expected edge normal for a match (30 degrees).
ORIENTATION_COS = np.cos(np.radians(30.0))
# Minimum gradient (grey levels per pixel, after the 1-sigma blur) to count as an edge.
MIN_GRADIENT = 4.0
# A sample counts as matched for the score when its final edge distance is within this (pixels).
SCORE_DISTANCE_PX = 1.5
# ... and towards the support with the weight (1 - (d / SUPPORT_PX)^2)^2 of its distance d.
SUPPORT_PX = 1.0
# How far (pixels) the samples are moved aside to measure the chance of a match: beyond the score's distance
# and the search's reach around it.
CHANCE_SHIFT_PX = 4.0
CHANCE_SAMPLES = 64
_CHANCE_SHIFTS = CHANCE_SHIFT_PX * np.column_stack([np.cos(np.arange(8) * np.pi / 4),
                                                    np.sin(np.arange(8) * np.pi / 4)])
# Translation and rotation about the optical axis: the similarity-like part of a pose.
IN_PLANE = np.array([0, 1, 2, 5])
ALL_DOF = np.arange(6)
# Smoothing (pixels) of the full-resolution image before its gradient: narrow, so edges a pixel or two
# apart stay apart. (A lit cylinder's sloped rim does not shift its gradient peak measurably: on the
# demo's tool at the true pose the outline samples find their edges at +0.03 px median; what a wider blur
# moved was the depth through pairs of model edges closer than the blur, now left out.) Coarser levels
# (detection, capture range) keep sigma 1.
FULL_RESOLUTION_SIGMA = 0.5
# On a limb (the occluding contour of a round side: a model edge that is no crease) a full-resolution gradient
# peak is taken for the edge only if it is as sharp as a step's through that blur: its normalised curvature
# (2 c - l - r) / c, which an ideal step gives 0.69-0.99 at any sub-pixel position and direction. Where the round
# side darkens towards its contour under a grazing light and the contour barely shows against the floor, the
# peak a limb's samples find is the shading ramp inside it: broader (0.3-0.6) and 1-1.9 px inside the contour
# (the bench's thin tool at the true poses: 601 of its 1365 limb samples). Those peaks pulled the shaft narrower,
# and so the tool further, by up to 9 % of the distance. A crease is a step between two faces by the model's
# own word; on the demo's JPEG frames the check would drop 5-15 % of the matched samples, most of them creases as
# well placed as the rest, and without them the demo's far tool was not found until 2.4 s (frame 1 before).
STEP_SHARPNESS = 0.6
# Parallel model edges closer than this (pixels of the level searched) blur into one image edge.
SEPARATION_PX = 2.5
# Samples a few pixels apart on one edge share its error (aliasing, texture and shading across it), so the
# edges tell less than independent residuals would: their information is divided by this. Measured on
# the demo's tool rendered by the simulator (63 frames, each refined from the previous true pose): median
# NEES 18.8 of the plain covariance (4.7 divided so) where chi-square with 6 dof has 5.35.
EDGE_ERROR_SHARING = 4.0


@dataclass
class EdgeImage:
    """Gradient of one pyramid level; ``scale`` = level pixels per full-resolution pixel."""
    gx: np.ndarray
    gy: np.ndarray
    scale: float


class EdgePyramid:
    """Gradients of a grey image per pyramid level (0 = full resolution), each computed on first use.

    Tracking only touches the two finest levels, detection the coarse ones; nobody pays for
    a level it does not read. Indexing past the last level returns the last.
    """

    def __init__(self, gray: np.ndarray, levels: int = 4):
        if gray.ndim == 3:
            gray = cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
        self._images = [gray.astype(np.float32)]
        self._edges = {}
        self.levels = levels

    def __len__(self):
        return self.levels

    def __getitem__(self, level: int) -> EdgeImage:
        level = min(int(level), self.levels - 1)
        if level not in self._edges:
            while len(self._images) <= level:
                self._images.append(cv2.pyrDown(self._images[-1]))
            smooth = cv2.GaussianBlur(self._images[level], (0, 0), FULL_RESOLUTION_SIGMA if level == 0 else 1.0)
            gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
            gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
            self._edges[level] = EdgeImage(gx, gy, 0.5 ** level)
        return self._edges[level]


def edge_pyramid(gray: np.ndarray, levels: int = 4) -> EdgePyramid:
    """The (lazy) gradient pyramid of a grey or BGR image."""
    return EdgePyramid(gray, levels)


def to_level(pixels: np.ndarray, scale: float) -> np.ndarray:
    """Full-resolution pixel centres to a pyrDown level's (centre of pixel (0, 0) stays at (0, 0))."""
    return (pixels + 0.5) * scale - 0.5


def search_edges(level: EdgeImage, samples: EdgeSamples, range_px: int, hypotheses: int = 3,
                 step_only: np.ndarray | None = None):
    """For each sample, the signed offsets (full-resolution px) along its normal to the strongest agreeing edges.

    Returns (offsets (S, M), found (S, M) bool), the M strongest local maxima of the
    gradient along the normal, sub-pixel (parabola), strongest first. For the samples ``step_only`` (S,) marks
    (full resolution only), a maximum broader than a step's (STEP_SHARPNESS) is no edge.
    """
    k = np.arange(-range_px, range_px + 1, dtype=np.float32)
    base = to_level(samples.pixels, level.scale).astype(np.float32)
    n = samples.normals.astype(np.float32)
    map_x = base[:, 0:1] + k[None, :] * n[:, 0:1]
    map_y = base[:, 1:2] + k[None, :] * n[:, 1:2]
    gx = cv2.remap(level.gx, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    gy = cv2.remap(level.gy, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    along = np.abs(gx * n[:, 0:1] + gy * n[:, 1:2])
    mag = np.sqrt(gx * gx + gy * gy)
    valid = (along >= ORIENTATION_COS * mag) & (along >= MIN_GRADIENT)
    peak = np.zeros_like(valid)
    peak[:, 1:-1] = valid[:, 1:-1] & (along[:, 1:-1] >= along[:, :-2]) & (along[:, 1:-1] > along[:, 2:])
    if step_only is not None:
        centre = along[:, 1:-1]
        peak[:, 1:-1] &= (2 * centre - along[:, :-2] - along[:, 2:] >= STEP_SHARPNESS * centre) | ~step_only[:, None]
    strength = np.where(peak, along, -1.0)
    m = min(hypotheses, strength.shape[1])
    best = np.argsort(-strength, axis=1)[:, :m]
    rows = np.arange(len(samples))[:, None]
    found = strength[rows, best] > 0
    i = np.clip(best, 1, 2 * range_px - 1)
    left, centre, right = along[rows, i - 1], along[rows, i], along[rows, i + 1]
    denom = left - 2 * centre + right
    safe = np.where(denom < -1e-9, denom, -1.0)
    sub = np.where(denom < -1e-9, 0.5 * (left - right) / safe, 0.0)
    offset = (k[best] + np.clip(sub, -0.5, 0.5)) / level.scale
    return offset.astype(float), found


@dataclass
class PosePrior:
    """A pose known before the frame and its covariance (6x6, the parametrisation of
    ``RefineResult.covariance``), e.g. the last frame's result grown by the motion one frame may bring."""
    T_camera_model: np.ndarray
    covariance: np.ndarray

    def information(self) -> np.ndarray:
        return np.linalg.inv(self.covariance)

    def offset(self, T: np.ndarray) -> np.ndarray:
        """(6,) the left perturbation [t, w] that takes the prior's pose to ``T``."""
        return pose_offset(T[:3, :3], T[:3, 3], self.T_camera_model[:3, :3], self.T_camera_model[:3, 3])


@dataclass
class RefineResult:
    T_camera_model: np.ndarray
    score: float            # fraction of visible model edge samples matched at full resolution
    n_samples: int
    # 6x6 of the left perturbation (translation, rotation about the camera origin), camera axes: of the edges
    # alone, or with a prior the posterior.
    covariance: np.ndarray
    residual_px: float      # robust RMS of the inlier edge distances
    # Matched samples, each weighted by how close its edge lies: a true pose's edges sit within a few
    # tenths of a pixel, edges a wrong pose happens to meet (texture, clutter) anywhere up to the
    # score's distance, so this tells poses apart where equal scores do not.
    support: float
    # The probability that at least as many samples find an edge with the model anywhere in this clutter:
    # the binomial tail at the rate the samples match when moved aside (``_chance_rate``). A small model in
    # clutter (the tool's outline over a marker's pattern) reaches a high score by chance, which this tells.
    false_alarm: float


def _ideal(camera: CameraModel, pixels: np.ndarray) -> np.ndarray:
    return pixels if not np.any(camera.D) else camera.undistort_pixels(pixels)


def refine_pose(model: ObjectModel, camera: CameraModel, pyramid: EdgePyramid, T_camera_model: np.ndarray,
                schedule=((1, 8), (0, 6), (0, 3)), step_px: float = 3.0, max_samples: int = 500,
                iterations: int = 6, prior: PosePrior | None = None,
                occlusion: OcclusionMap | None = None) -> RefineResult | None:
    """Refine a pose from a starting guess; ``schedule`` is (pyramid level, search range in level px[, dof]) passes.

    A pass with dof 4 moves the pose only in the image plane and depth (translation and
    rotation about the optical axis): a rough start (a detection) is first aligned in
    2D, where wrong edge hypotheses cannot tilt it, then in full 6-DoF. ``prior``: see the
    module's docstring. ``occlusion``: the model's self-occlusion map at a nearby pose
    (``self_occlusion_map``), made at the start when not given.

    Returns None when the model does not show (too few samples in the image).
    """
    T = np.array(T_camera_model, float)
    information = None if prior is None else prior.information()
    # Self-occlusion changes little within one refinement: one z-buffer at the start serves every pass.
    if occlusion is None and not model.convex:
        occlusion = self_occlusion_map(model, camera, T)
    for level_index, range_px, *dof in schedule:
        level = pyramid[level_index]
        samples = sample_visible(model, camera, T, step_px, max_samples, occlusion, SEPARATION_PX / level.scale)
        if len(samples) < 12:
            return None
        offsets, found = search_edges(level, samples, range_px,
                                      step_only=_limbs(model, samples) if level_index == 0 else None)
        usable = found.any(axis=1)
        if np.count_nonzero(usable) < 12:
            break
        s = samples.subset(usable)
        offsets, found = offsets[usable], found[usable]
        targets = s.pixels[:, None, :] + offsets[:, :, None] * s.normals[:, None, :]
        if np.any(camera.D):
            flat = targets.reshape(-1, 2)
            targets_ideal = _ideal(camera, flat).reshape(targets.shape)
            ahead = _ideal(camera, s.pixels + s.normals) - _ideal(camera, s.pixels)
            normals_ideal = ahead / np.linalg.norm(ahead, axis=1, keepdims=True)
        else:
            targets_ideal, normals_ideal = targets, s.normals
        free = IN_PLANE if dof and dof[0] == 4 else ALL_DOF
        # The prior's quadratic cost joins the Tukey cost, whose small-residual part is 3 / TUKEY_C^2 times the
        # sum of squared residuals over sigma squared; its information the edges' in their units (times the
        # noise sigma squared and EDGE_ERROR_SHARING).
        T = gauss_newton(camera.fx, camera.fy, camera.cx, camera.cy, T, s.points_model, targets_ideal,
                         normals_ideal, found, 0.5 / level.scale, iterations, free,
                         T if prior is None else prior.T_camera_model,
                         np.zeros((0, 0)) if prior is None else information[np.ix_(free, free)],
                         3.0 / TUKEY_C ** 2 * EDGE_ERROR_SHARING, EDGE_ERROR_SHARING)
    samples = sample_visible(model, camera, T, step_px, max_samples, occlusion, SEPARATION_PX)
    if len(samples) < 12:
        return None
    score, support, false_alarm, residual, H, sigma = _score(camera, pyramid[0], samples, T, _limbs(model, samples))
    if prior is not None:
        # The posterior: the prior's information with the edges' (none when no edge matched).
        cov = np.linalg.inv(prior.information() + (0 if H is None else H / (EDGE_ERROR_SHARING * sigma ** 2)))
    else:
        cov = np.linalg.pinv(H) * EDGE_ERROR_SHARING * sigma ** 2 if H is not None else np.full((6, 6), np.nan)
    return RefineResult(T, score, len(samples), cov, residual, support, false_alarm)


def _limbs(model: ObjectModel, samples: EdgeSamples) -> np.ndarray:
    """(S,) True for the samples on a limb, the occluding contour of a round side."""
    return ~model.edge_is_crease[samples.edge_index]


def _nearest_edges(level0: EdgeImage, samples: EdgeSamples, step_only: np.ndarray | None = None):
    """Per sample, the signed offset to its nearest agreeing edge within 3 px and whether one lies within
    SCORE_DISTANCE_PX (``search_edges``' ``step_only``)."""
    offsets, found = search_edges(level0, samples, 3, step_only=step_only)
    nearest = np.argmin(np.where(found, np.abs(offsets), np.inf), axis=1)
    offset = offsets[np.arange(len(samples)), nearest]
    has_edge = found[np.arange(len(samples)), nearest]
    return offset, has_edge, has_edge & (np.abs(offset) <= SCORE_DISTANCE_PX)


def _chance_rate(level0: EdgeImage, samples: EdgeSamples) -> float:
    """The fraction of the samples the image's edges match with the model moved CHANCE_SHIFT_PX aside, the
    mean over 8 directions: how many a pose placed there by chance would match in this clutter. On a plain
    floor it is the object's own edges that the shifted samples meet (0.2-0.3 on a small tool)."""
    # A rate known to a few hundredths is enough: at most CHANCE_SAMPLES of the samples are moved.
    samples = samples.subset(slice(None, None, -(-len(samples) // CHANCE_SAMPLES)))
    shifted = EdgeSamples(np.tile(samples.points_model, (8, 1)),
                          (samples.pixels[None] + _CHANCE_SHIFTS[:, None]).reshape(-1, 2),
                          np.tile(samples.normals, (8, 1)), np.tile(samples.edge_index, 8))
    return float(np.mean(_nearest_edges(level0, shifted)[2]))


def _score(camera, level0: EdgeImage, samples: EdgeSamples, T, limbs: np.ndarray):
    """Fraction of samples with an agreeing edge within SCORE_DISTANCE_PX, the support, the false-alarm
    probability, plus the statistics of the edges a fit takes (on ``limbs``, only those as sharp as a step).

    The score counts a limb's shading ramp too: the object is there. The covariance does not: counting the edges
    the fit set aside, it claimed what they do not tell, and on the demo, seen down the tool's axis, the tracked
    tilt ran away to 19.6 deg in 2 s under a prior that tight.
    """
    offset, has_edge, matched = _nearest_edges(level0, samples)
    n_matched = int(np.count_nonzero(matched))
    score = float(n_matched) / len(samples)
    false_alarm = float(bdtrc(n_matched - 1, len(samples), _chance_rate(level0, samples)))
    near = has_edge & (np.abs(offset) < SUPPORT_PX)
    support = float(np.sum((1 - (offset[near] / SUPPORT_PX) ** 2) ** 2))
    if limbs.any():
        offset, _, matched = _nearest_edges(level0, samples, limbs)
    if np.count_nonzero(matched) < 6:
        return score, support, false_alarm, float('nan'), None, float('nan')
    s = samples.subset(matched)
    r = offset[matched]
    P = s.points_model @ T[:3, :3].T + T[:3, 3]
    J = normal_jacobian(camera.fx, camera.fy, P, s.normals)
    sigma = max(float(np.sqrt(np.mean(r * r))), 0.05)
    return score, support, false_alarm, float(np.sqrt(np.mean(r * r))), J.T @ J, sigma


def covariance_at_point(cov_model: np.ndarray, point_camera: np.ndarray) -> np.ndarray:
    """Move a (t, w) covariance of the model frame to a point p on the body: dp = dt - [p]x dw."""
    A = np.eye(6)
    A[:3, 3:] = -skew(point_camera)
    return A @ cov_model @ A.T
