"""Which model edges a camera sees at a pose, sampled into points with their image normals."""
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ar_tracking.camera.model import CameraModel
from ar_tracking.markerless.model import ObjectModel
from ar_tracking.render.visibility import OcclusionMap, edge_kinds, facing_camera, self_occlusion

# Edge samples closer than this to a segment's end are skipped: at a corner the normal is ambiguous.
_END_MARGIN = 0.08
_NEAR_M = 0.01
# Edges side by side and within this angle of parallel are one edge to the image once blurred together.
_PARALLEL_COS = np.cos(np.radians(25.0))


@dataclass
class EdgeSamples:
    points_model: np.ndarray    # (S, 3) metres
    pixels: np.ndarray          # (S, 2) distorted pixels
    normals: np.ndarray         # (S, 2) unit image normals of the edge
    edge_index: np.ndarray      # (S,) which model edge each sample lies on

    def __len__(self):
        return len(self.pixels)

    def subset(self, keep) -> 'EdgeSamples':
        return EdgeSamples(self.points_model[keep], self.pixels[keep], self.normals[keep], self.edge_index[keep])


def front_facing(model: ObjectModel, T_camera_model: np.ndarray) -> np.ndarray:
    """(F,) True where a face's outward side looks at the camera."""
    return facing_camera(model.face_normals, model.face_offsets, T_camera_model)


def visible_edges(model: ObjectModel, T_camera_model: np.ndarray) -> np.ndarray:
    """Indices of the trackable edges that show at this pose (by face orientation alone).

    A crease or boundary shows when one of its faces looks at the camera, any edge when
    exactly one does (the silhouette). Self-occlusion of a non-convex model is decided
    later, per sample, by a depth test (``sample_visible``).
    """
    silhouette, crease_shown = _edge_kinds(model, T_camera_model)
    return np.nonzero(silhouette | crease_shown)[0]


def _edge_kinds(model: ObjectModel, T_camera_model: np.ndarray) -> tuple:
    """(E,) bool each: occluding contours and the creases that show (``render.visibility.edge_kinds``)."""
    return edge_kinds(model.edge_faces, model.edge_is_crease, front_facing(model, T_camera_model))


def sample_visible(model: ObjectModel, camera: CameraModel, T_camera_model: np.ndarray, step_px: float = 6.0,
                   max_samples: int = 600, occlusion_map: 'OcclusionMap | None' = None,
                   separation_px: float = 0.0) -> EdgeSamples:
    """Points every ``step_px`` along the visible edges (one per segment for a planar template).

    For a non-convex model, ``occlusion_map`` (from ``self_occlusion_map()``, at a nearby pose)
    saves rendering the model's depth again. With ``separation_px``, samples of parallel edges
    closer together than that are left out, of both edges (see ``_crowded``).
    """
    silhouette, crease_shown = _edge_kinds(model, T_camera_model)
    edges = np.nonzero(silhouette | crease_shown)[0]
    R, t = T_camera_model[:3, :3], T_camera_model[:3, 3]
    seg = model.edge_points[edges]                          # (E, 2, 3)
    seg_camera = seg @ R.T + t
    in_front = np.all(seg_camera[:, :, 2] > _NEAR_M, axis=1)
    edges, seg, seg_camera = edges[in_front], seg[in_front], seg_camera[in_front]
    if len(edges) == 0:
        return EdgeSamples(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64))
    # Pinhole length is enough to decide how many samples a segment gets.
    ends = seg_camera[:, :, :2] / seg_camera[:, :, 2:3] * [camera.fx, camera.fy]
    length_px = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    step = step_px
    if model.planar:
        counts = np.ones(len(edges), np.int64)
    else:
        step = max(step_px, float(length_px.sum()) / max_samples)
        # One sample per step of edge length, counted along all segments in turn: a curve made of many
        # sub-pixel segments (a cylinder's rim) gets as many samples as a straight edge of its length,
        # not one per segment, which would let it outweigh the rest of the model.
        usable = length_px * (1 - 2 * _END_MARGIN) / step
        end = np.cumsum(usable)
        counts = (np.floor(end + 0.5) - np.floor(end - usable + 0.5)).astype(np.int64)
    owner = np.repeat(np.arange(len(edges)), counts)
    rank = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    if model.planar:
        frac = np.full(len(owner), 0.5)
    else:
        frac = _END_MARGIN + (1 - 2 * _END_MARGIN) * (rank + 0.5) / counts[owner]
    a, b = seg[owner, 0], seg[owner, 1]
    points = a + frac[:, None] * (b - a)
    tangent = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    # A tangent step of ~1 px at the sample's depth gives the image direction of the edge.
    points_camera = points @ R.T + t
    depth = points_camera[:, 2]
    delta = (depth / camera.fx)[:, None] * tangent
    projected = project(camera, np.vstack([points_camera, (points + delta) @ R.T + t]))
    pixels, ahead = projected[:len(points)], projected[len(points):]
    direction = ahead - pixels
    norm = np.linalg.norm(direction, axis=1, keepdims=True)
    ok = (norm[:, 0] > 1e-6) & _inside(pixels, camera)
    if not model.convex and ok.any():
        if occlusion_map is None:
            occlusion_map = self_occlusion_map(model, camera, T_camera_model)
        ok[ok] = occlusion_map.shows(camera.project_ideal(points_camera[ok]), depth[ok])
    normals = np.stack([-direction[:, 1], direction[:, 0]], 1) / np.maximum(norm, 1e-12)
    samples = EdgeSamples(points[ok], pixels[ok], normals[ok], edges[owner][ok])
    if separation_px > 0 and not model.planar and len(samples) > 1:
        samples = samples.subset(~_crowded(samples, separation_px, step))
    return samples


def _crowded(samples: EdgeSamples, separation_px: float, step_px: float) -> np.ndarray:
    """(S,) True for samples of an edge that runs beside a parallel one closer than ``separation_px``.

    Blurred, two such edges make one image edge lying anywhere between them, as their contrasts
    (which the model does not know) have it, so neither is trusted. Keeping the occluding contour of
    the pair, the one that stands against the background, misleads as often: on the demo's tool the
    disc's near rim is a contour against the tool's own base, 0.2-1.5 px outside the top-face crease
    whose step the image shows, and its samples found that edge 0.7 px inwards (median, at the true
    pose); seen down its axis, the base's corners peeking out beside the disc's outline (both
    contours) tilted it by 0.5 degree a frame (22 degrees over 33 frames tracked from the truth, 4.4
    with every pair left out). Side by side means a sample of the other edge within half a sampling
    step along the edge, so the neighbours along one curve (a step apart) are not taken for a
    second edge.
    """
    i, j = cKDTree(samples.pixels).query_pairs(float(np.hypot(separation_px, 0.5 * step_px)),
                                               output_type='ndarray').T
    d = samples.pixels[j] - samples.pixels[i]
    n = samples.normals[i]
    across = np.abs(np.einsum('ij,ij->i', d, n))
    along = np.abs(n[:, 0] * d[:, 1] - n[:, 1] * d[:, 0])
    side = ((samples.edge_index[i] != samples.edge_index[j]) & (across < separation_px) & (along <= 0.5 * step_px)
            & (np.abs(np.einsum('ij,ij->i', n, samples.normals[j])) >= _PARALLEL_COS))
    crowded = np.zeros(len(samples), bool)
    crowded[i[side]] = True
    crowded[j[side]] = True
    return crowded


def self_occlusion_map(model: ObjectModel, camera: CameraModel, T_camera_model: np.ndarray) -> OcclusionMap:
    """The model's occlusion map at a pose (``render.visibility.self_occlusion``) over its whole box in the
    ideal image. It serves a nearby pose too, and on a model of a few hundred triangles rendering it all
    costs no more than rendering only around the samples."""
    faces = model.faces
    # Closed, the model shows only its front faces.
    if np.all(model.edge_faces[:, 1] >= 0):
        faces = faces[front_facing(model, T_camera_model)]
    return self_occlusion(model.vertices @ T_camera_model[:3, :3].T + T_camera_model[:3, 3], faces, camera)


def project(camera: CameraModel, points_camera: np.ndarray) -> np.ndarray:
    """Camera-frame points to distorted pixels; plain pinhole arithmetic when there is no distortion."""
    if np.any(camera.D):
        return camera.project(points_camera)
    return camera.project_ideal(points_camera)


def _inside(pixels: np.ndarray, camera: CameraModel, margin: float = 2.0) -> np.ndarray:
    return ((pixels[:, 0] >= margin) & (pixels[:, 0] <= camera.width - 1 - margin)
            & (pixels[:, 1] >= margin) & (pixels[:, 1] <= camera.height - 1 - margin))
