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
from ar_tracking.render.visibility import edge_kinds, edge_table, facing_camera, plane_offsets, self_occlusion

SAMPLE_PX = 2.0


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
    edges, edge_faces, crease, closed = edge_table(faces, normals, crease_deg)
    return EdgeGraph(vertices, faces, edges, edge_faces, crease, normals, plane_offsets(vertices, faces, normals),
                     closed)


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
    front = facing_camera(graph.face_normals, graph.face_offsets, T_camera_model)
    silhouette, _ = edge_kinds(graph.edge_faces, graph.crease, front)
    # Creases are drawn in every view: those behind the surface dashed.
    edges = graph.edges[graph.crease | silhouette]
    if len(edges) == 0:
        return None
    a, b = edges[:, 0], edges[:, 1]
    counts = np.clip(np.linalg.norm(ideal[a] - ideal[b], axis=1) / SAMPLE_PX, 2, 400).astype(int)
    owner = np.repeat(np.arange(len(edges)), counts)
    starts = np.cumsum(counts) - counts
    s = ((np.arange(owner.size) - starts[owner]) / (counts[owner] - 1))[:, None]
    pts = v_cam[a[owner]] * (1 - s) + v_cam[b[owner]] * s
    uv_ideal = camera.project_ideal(pts)
    col, row = np.round(uv_ideal[:, 0]), np.round(uv_ideal[:, 1])
    inside = (col >= 0) & (col < camera.width) & (row >= 0) & (row < camera.height)
    visible = np.ones(len(pts), bool)
    if inside.any():
        # A closed surface is seen only through its front faces: half the triangles to draw. A few
        # hundred samples need only the triangles around them.
        faces = graph.faces[front] if graph.closed else graph.faces
        visible[inside] = self_occlusion(v_cam, faces, camera, uv_ideal[inside]).shows(uv_ideal[inside],
                                                                                       pts[inside, 2])
    return camera.project(pts), visible, owner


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
