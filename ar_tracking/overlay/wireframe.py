"""CAD wireframe with hidden-line removal.

The drawn edges are the mesh's feature edges (creases sharper than a threshold and open
boundaries) plus, per view, its silhouette edges (between a front and a back face), so a
triangulated flat side does not show its diagonals. Each edge is sampled, and every sample
is tested against a z-buffer of the mesh in this view: samples behind the surface are drawn
dashed, the others solid. The thesis shows the tool over its occluded part; the dashes keep
that part visible without hiding which edges the camera can really see.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.camera import CameraModel
from ar_tracking.overlay.draw import SHIFT, fixed_point
from ar_tracking.render.raster import pixel_boxes, rasterize

# A sample hidden by less than this (relative depth) is on the surface it belongs to.
DEPTH_TOLERANCE = 0.01
SAMPLE_PX = 2.0
# How far outside the outline a silhouette sample is probed: past the pixel its own edge rounds to.
OUTLINE_PROBE_PX = 1.5


@dataclass
class EdgeGraph:
    """Edges of a triangle mesh with their two faces (-1 where the edge is open)."""
    vertices: np.ndarray         # (V, 3)
    faces: np.ndarray            # (F, 3)
    edges: np.ndarray            # (E, 2) vertex indices
    edge_faces: np.ndarray       # (E, 2) face indices
    crease: np.ndarray           # (E,) bool: drawn in every view
    face_normals: np.ndarray     # (F, 3)
    face_offsets: np.ndarray     # (F,) n . p of the face plane, model frame
    closed: bool                 # every edge has two faces: back faces never show


def build_edge_graph(vertices, faces, crease_deg: float = 25.0) -> EdgeGraph:
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(len(faces)), 3)
    key = np.sort(half, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, owner = key[order], owner[order]
    uniq, start, count = np.unique(key, axis=0, return_index=True, return_counts=True)
    edge_faces = np.full((len(uniq), 2), -1, dtype=np.int64)
    edge_faces[:, 0] = owner[start]
    two = count >= 2
    edge_faces[two, 1] = owner[start[two] + 1]
    cos = np.ones(len(uniq))
    cos[two] = np.einsum('ij,ij->i', normals[edge_faces[two, 0]], normals[edge_faces[two, 1]])
    crease = (~two) | (cos < np.cos(np.radians(crease_deg)))
    offsets = np.einsum('ij,ij->i', normals, vertices[faces[:, 0]])
    return EdgeGraph(vertices, faces, uniq, edge_faces, crease, normals, offsets, bool(two.all()))


def sample_edges(graph: EdgeGraph, camera: CameraModel, T_camera_model: np.ndarray):
    """Every drawn edge sampled every SAMPLE_PX: (pixels (N, 2), visible (N,), edge index (N,)), or None.

    All edges are sampled and tested in one batch: a CAD model has hundreds of feature
    edges, and a loop over them costs more than the z-buffer.
    """
    R, t = T_camera_model[:3, :3], T_camera_model[:3, 3]
    v_cam = graph.vertices @ R.T + t
    if np.any(v_cam[:, 2] <= 1e-3):
        return None
    ideal = camera.project_ideal(v_cam)
    # Front faces see the camera centre: n_c . (0 - p_c) > 0, with n_c . p_c = n . p + n . R^T t
    # for any point p of the face's plane, so no face needs to be transformed.
    front = graph.face_offsets + graph.face_normals @ (R.T @ t) < 0
    f0, f1 = graph.edge_faces[:, 0], graph.edge_faces[:, 1]
    silhouette = (f1 >= 0) & (front[f0] != front[np.maximum(f1, 0)])
    drawn = graph.crease | silhouette
    edges = graph.edges[drawn]
    if len(edges) == 0:
        return None
    a, b = edges[:, 0], edges[:, 1]
    # A silhouette edge is probed just outside the outline, away from its front face: there only
    # another part can cover it. At the outline itself a curved surface turns away from the view
    # so steeply that its own next pixel is nearer by more than any depth tolerance.
    outward = np.zeros((len(edges), 2))
    on_outline = silhouette[drawn]
    if on_outline.any():
        facing = np.where(front[f0], f0, f1)[drawn][on_outline]
        direction = ideal[b[on_outline]] - ideal[a[on_outline]]
        normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
        inward = ideal[graph.faces[facing]].mean(axis=1) - ideal[a[on_outline]]
        outward[on_outline] = normal * np.where(np.einsum('ij,ij->i', normal, inward) > 0, -1.0, 1.0)[:, None]
    counts = np.clip(np.linalg.norm(ideal[a] - ideal[b], axis=1) / SAMPLE_PX, 2, 400).astype(int)
    owner = np.repeat(np.arange(len(edges)), counts)
    starts = np.cumsum(counts) - counts
    s = ((np.arange(owner.size) - starts[owner]) / (counts[owner] - 1))[:, None]
    pts = v_cam[a[owner]] * (1 - s) + v_cam[b[owner]] * s
    uv_ideal = camera.project_ideal(pts)
    probe = uv_ideal + OUTLINE_PROBE_PX * outward[owner]
    col, row = np.round(probe[:, 0]).astype(int), np.round(probe[:, 1]).astype(int)
    inside = (col >= 0) & (col < camera.width) & (row >= 0) & (row < camera.height)
    visible = np.ones(len(pts), bool)
    if inside.any():
        # A closed surface is seen only through its front faces: half the triangles to draw.
        faces = graph.faces[front] if graph.closed else graph.faces
        visible[inside] = _in_front(ideal, v_cam[:, 2], faces, col[inside], row[inside], pts[inside, 2],
                                    ~on_outline[owner[inside]])
    return camera.project(pts), visible, owner


def _in_front(ideal, z, faces, col, row, sample_z, near_own_faces) -> np.ndarray:
    """Whether each sample (pixel col, row; depth sample_z) is not behind the mesh; where
    ``near_own_faces``, against the nearest surface of its pixel's neighbourhood.

    Only the pixels the samples need are rasterised: a z-buffer of the samples' box, from the
    triangles whose pixel box holds a sample or its neighbour (an integral image of the
    sample mask answers that per triangle). A dense CAD model has thousands of triangles and
    a few hundred samples, so most triangles cover none of them.
    """
    c0, r0 = col.min() - 1, row.min() - 1
    width, height = col.max() + 2 - c0, row.max() + 2 - r0
    needed = np.zeros((height, width), np.uint8)
    needed[row - r0, col - c0] = 1
    needed = cv2.dilate(needed, np.ones((3, 3), np.uint8))
    hits = cv2.integral(needed)
    uv = ideal - [c0, r0]
    x0, x1, y0, y1 = (np.clip(v, 0, n).astype(int) for v, n in
                      zip(pixel_boxes(uv[faces, 0], uv[faces, 1]), (width - 1, width - 1, height - 1, height - 1)))
    # Needed pixels in each triangle's box, from four corners of the integral image. A box
    # clamped onto the crop's border may count a border pixel it does not reach: that only
    # rasterises a triangle for nothing.
    covered = hits[y1 + 1, x1 + 1] - hits[y0, x1 + 1] - hits[y1 + 1, x0] + hits[y0, x0] > 0
    depth, _ = rasterize(uv, z, faces, width, height, face_mask=covered)
    # An edge lies on the border of its own faces: compare with the nearest surface around it.
    nearest = cv2.erode(depth, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    surface = np.where(near_own_faces, nearest[row - r0, col - c0], depth[row - r0, col - c0])
    return sample_z <= surface * (1 + DEPTH_TOLERANCE) + 1e-4


def visible_edges(graph: EdgeGraph, camera: CameraModel, T_camera_model: np.ndarray):
    """Sampled edges as (points_px (N, 2), visible (N,) bool) per drawn edge."""
    sampled = sample_edges(graph, camera, T_camera_model)
    if sampled is None:
        return []
    pixels, visible, owner = sampled
    bounds = np.flatnonzero(np.diff(owner)) + 1
    return list(zip(np.split(pixels, bounds), np.split(visible, bounds)))


def draw_wireframe(image, graph: EdgeGraph, camera: CameraModel, T_camera_model, colour,
                   hidden_colour=None, thickness=2) -> None:
    """Visible edges solid, hidden edges dashed (in ``hidden_colour``, default the same)."""
    sampled = sample_edges(graph, camera, T_camera_model)
    if sampled is None:
        return
    pixels, visible, owner = sampled
    # Sample-to-sample steps within one edge; a step is drawn as its first sample is seen.
    step = np.flatnonzero(owner[1:] == owner[:-1])
    segments = np.stack([pixels[step], pixels[step + 1]], axis=1)
    seen = visible[step]
    # Dashes: two steps (4 px) drawn, two skipped, counted along each edge.
    first_of_edge = np.searchsorted(owner, owner[step])
    dash_on = ((step - first_of_edge) // 2) % 2 == 0
    hidden_colour = colour if hidden_colour is None else hidden_colour
    if seen.any():
        cv2.polylines(image, list(fixed_point(segments[seen])), False, colour, thickness, cv2.LINE_AA, SHIFT)
    dashed = ~seen & dash_on
    if dashed.any():
        cv2.polylines(image, list(fixed_point(segments[dashed])), False, hidden_colour, max(thickness - 1, 1),
                      cv2.LINE_AA, SHIFT)
