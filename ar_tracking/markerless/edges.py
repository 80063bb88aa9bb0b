"""Which model edges a camera sees at a pose, sampled into points with their image normals."""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.markerless.model import ObjectModel

# Edge samples closer than this to a segment's end are skipped: at a corner the normal is ambiguous.
_END_MARGIN = 0.08
_NEAR_M = 0.01
# Depth test slack: relative and absolute (rasterised depth is exact at pixel centres only).
_DEPTH_TOLERANCE = 0.005
_DEPTH_TOLERANCE_M = 0.002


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
    R, t = T_camera_model[:3, :3], T_camera_model[:3, 3]
    normals_camera = model.face_normals @ R.T
    on_face = model.vertices[model.faces[:, 0]] @ R.T + t
    return np.einsum('ij,ij->i', normals_camera, on_face) < 0


def visible_edges(model: ObjectModel, T_camera_model: np.ndarray) -> np.ndarray:
    """Indices of the trackable edges that show at this pose (by face orientation alone).

    A crease or boundary shows when one of its faces looks at the camera, any edge when
    exactly one does (the silhouette). Self-occlusion of a non-convex model is decided
    later, per sample, by a depth test (``sample_visible``).
    """
    front = front_facing(model, T_camera_model)
    f0, f1 = model.edge_faces[:, 0], model.edge_faces[:, 1]
    front0 = front[f0]
    front1 = np.where(f1 >= 0, front[np.maximum(f1, 0)], False)
    has_two = f1 >= 0
    silhouette = has_two & (front0 != front1)
    crease_shown = model.edge_is_crease & (front0 | front1)
    return np.nonzero(silhouette | crease_shown)[0]


def sample_visible(model: ObjectModel, camera: CameraModel, T_camera_model: np.ndarray, step_px: float = 6.0,
                   max_samples: int = 600, occlusion_map: np.ndarray | None = None) -> EdgeSamples:
    """Points every ``step_px`` along the visible edges (one per segment for a planar template).

    For a non-convex model, ``occlusion_map`` (from ``occlusion_map()``, at a nearby pose)
    saves rendering the model's depth again.
    """
    edges = visible_edges(model, T_camera_model)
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
    depth = (points @ R.T + t)[:, 2]
    delta = (depth / camera.fx)[:, None] * tangent
    projected = project(camera, np.vstack([points, points + delta]) @ R.T + t)
    pixels, ahead = projected[:len(points)], projected[len(points):]
    direction = ahead - pixels
    norm = np.linalg.norm(direction, axis=1, keepdims=True)
    ok = (norm[:, 0] > 1e-6) & _inside(pixels, camera)
    if not model.convex and ok.any():
        if occlusion_map is None:
            occlusion_map = self_occlusion_map(model, camera, T_camera_model)
        col = np.clip(np.rint(pixels[ok, 0]).astype(int), 0, camera.width - 1)
        row = np.clip(np.rint(pixels[ok, 1]).astype(int), 0, camera.height - 1)
        ok[ok] = occlusion_map[row, col] >= depth[ok] * (1 - _DEPTH_TOLERANCE) - _DEPTH_TOLERANCE_M
    normals = np.stack([-direction[:, 1], direction[:, 0]], 1) / np.maximum(norm, 1e-12)
    return EdgeSamples(points[ok], pixels[ok], normals[ok], edges[owner][ok])


def self_occlusion_map(model: ObjectModel, camera: CameraModel, T_camera_model: np.ndarray) -> np.ndarray:
    """(H, W) float32: the farthest model depth in each pixel's 3x3 neighbourhood (1e9 where empty).

    From the simulator's z-buffer of the model itself. An edge point shows where this is not
    nearer than the point: on an edge one side is the edge's own face or the background,
    never both sides a nearer surface of the model.
    """
    from ar_tracking.render import render_depth

    zbuffer, _ = render_depth(camera, T_camera_model, model.render_mesh)
    return cv2.dilate(np.where(np.isfinite(zbuffer), zbuffer, 1e9).astype(np.float32), np.ones((3, 3), np.uint8))


def project(camera: CameraModel, points_camera: np.ndarray) -> np.ndarray:
    """Camera-frame points to distorted pixels; plain pinhole arithmetic when there is no distortion."""
    if np.any(camera.D):
        return camera.project(points_camera)
    return points_camera[:, :2] / points_camera[:, 2:3] * [camera.fx, camera.fy] + [camera.cx, camera.cy]


def _inside(pixels: np.ndarray, camera: CameraModel, margin: float = 2.0) -> np.ndarray:
    return ((pixels[:, 0] >= margin) & (pixels[:, 0] <= camera.width - 1 - margin)
            & (pixels[:, 1] >= margin) & (pixels[:, 1] <= camera.height - 1 - margin))
