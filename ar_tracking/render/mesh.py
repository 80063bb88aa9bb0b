"""Meshes seen by a camera: depth + face index (z-buffer), silhouettes and Lambert shading.

Example (any camera model, distortion included)::

    from ar_tracking.render import render_depth, render_silhouette
    depth, face_index = render_depth(camera_model, T_camera_object, mesh)   # (H, W) float32 m, int32 (-1 empty)
    mask = render_silhouette(camera_model, T_camera_object, mesh)           # (H, W) bool
"""
import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import invert_transform, transform_points
from ar_tracking.meshes import Mesh
from ar_tracking.render.canvas import Canvas, canvas_for
from ar_tracking.render.raster import NEAR_M, rasterize


def front_faces(mesh: Mesh, T_camera_object: np.ndarray) -> np.ndarray | None:
    """Faces turned towards the camera (None: draw all, the mesh is open and two-sided)."""
    if not mesh.watertight:
        return None
    return facing_camera(mesh.face_normals, plane_offsets(mesh.vertices, mesh.faces, mesh.face_normals),
                         T_camera_object)


def plane_offsets(vertices: np.ndarray, faces: np.ndarray, face_normals: np.ndarray) -> np.ndarray:
    """(F,) n . p of each face's plane, for ``facing_camera``."""
    return np.einsum('ij,ij->i', face_normals, vertices[faces[:, 0]])


def facing_camera(face_normals: np.ndarray, face_offsets: np.ndarray, T_camera_mesh: np.ndarray) -> np.ndarray:
    """(F,) True where a face's outward side looks at the camera.

    The face sees the camera centre when n_c . (0 - p_c) > 0, and n_c . p_c = n . p + n . R^T t
    for any point p of its plane, so no face needs to be transformed.
    """
    R, t = T_camera_mesh[:3, :3], T_camera_mesh[:3, 3]
    return face_offsets + face_normals @ (R.T @ t) < 0


def clip_near(points: np.ndarray, faces: np.ndarray, near_m: float = NEAR_M * 1.001):
    """Clip triangles against the plane z = near_m of the camera frame.

    Returns (points', faces', source face index per face'): a triangle with one vertex in
    front becomes a smaller triangle, one with two in front a quad (two triangles); new
    vertices lie on the clipped edges, winding is kept.
    """
    front = points[:, 2] > near_m
    count = front[faces].sum(axis=1)
    keep = np.nonzero(count == 3)[0]
    out_faces, out_ids, extra = [faces[keep]], [keep], []
    n = len(points)

    def cut(i, j):
        """Points where edges i -> j (vertex index arrays) cross the plane."""
        pi, pj = points[i], points[j]
        t = (near_m - pi[:, 2]) / (pj[:, 2] - pi[:, 2])
        return pi + t[:, None] * (pj - pi)

    for inside, build in ((1, 'triangle'), (2, 'quad')):
        sel = np.nonzero(count == inside)[0]
        if sel.size == 0:
            continue
        f = faces[sel]
        flags = front[f]
        # Rotate each triangle (keeping its winding) so the lone vertex comes first.
        lone = np.argmax(flags if inside == 1 else ~flags, axis=1)
        order = (lone[:, None] + np.arange(3)[None, :]) % 3
        a, b, c = (np.take_along_axis(f, order, axis=1)[:, k] for k in range(3))
        ab, ac = cut(a, b), cut(a, c)
        m = len(sel)
        i_ab = n + np.arange(m)
        i_ac = n + m + np.arange(m)
        n += 2 * m
        extra += [ab, ac]
        if build == 'triangle':
            out_faces.append(np.stack([a, i_ab, i_ac], axis=1))
            out_ids.append(sel)
        else:
            # a is behind: the visible part is the quad ab, b, c, ac.
            out_faces += [np.stack([i_ab, b, c], axis=1), np.stack([i_ab, c, i_ac], axis=1)]
            out_ids += [sel, sel]
    if not extra:
        return points, faces[keep], keep
    return np.vstack([points] + extra), np.vstack(out_faces), np.concatenate(out_ids)


def rasterize_mesh(canvas: Canvas, T_camera_object: np.ndarray, mesh: Mesh, depth=None, face_index=None,
                   face_offset: int = 0):
    """Depth and face index of a mesh on a canvas (ideal pinhole image), composing into given buffers.

    Triangles crossing the near plane are clipped, so a mesh around or behind the camera
    (a wall, a boom) still shows its visible part.
    """
    points = transform_points(T_camera_object, mesh.vertices)
    front = front_faces(mesh, T_camera_object)
    faces, ids = mesh.faces, np.arange(len(mesh.faces))
    if front is not None:
        faces, ids = faces[front], ids[front]
    if np.any(points[:, 2] <= NEAR_M * 1.001):
        points, faces, rows = clip_near(points, faces)
        ids = ids[rows]
    uv, z = canvas.project(points)
    return rasterize(uv, z, faces, canvas.width, canvas.height, depth, face_index, face_offset, face_ids=ids)


def render_depth(camera_model: CameraModel, T_camera_object: np.ndarray, mesh: Mesh):
    """(depth (H, W) float32 metres along z, inf where empty; face_index (H, W) int32, -1 where empty)
    in the camera's own (distorted) pixels."""
    canvas = canvas_for(camera_model)
    depth, face_index = rasterize_mesh(canvas, T_camera_object, mesh)
    if canvas.map_x is None:
        return depth, face_index
    depth = canvas.to_camera(depth, cv2.INTER_NEAREST, border_value=np.inf)
    face = canvas.to_camera(face_index.astype(np.float32), cv2.INTER_NEAREST, border_value=-1)
    return depth, face.astype(np.int32)


def render_silhouette(camera_model: CameraModel, T_camera_object: np.ndarray, mesh: Mesh,
                      supersample: int = 2) -> np.ndarray:
    """(H, W) bool: pixel centres that see the mesh (outline to ~0.25 px with supersample 2)."""
    canvas = canvas_for(camera_model, supersample)
    _, face_index = rasterize_mesh(canvas, T_camera_object, mesh)
    covered = (face_index >= 0).astype(np.float32)
    # Linear resampling then 0.5 puts the distorted outline where the pinhole one lies, to sub-pixel.
    return canvas.to_camera(covered) >= 0.5


def shade_faces(mesh: Mesh, T_camera_object: np.ndarray, face_index: np.ndarray, light_camera: np.ndarray,
                ambient: float, diffuse: float) -> np.ndarray:
    """Lambert factor per pixel of ``face_index`` (>= 0 entries), two-sided for open meshes."""
    normals_camera = mesh.face_normals @ T_camera_object[:3, :3].T
    cos = normals_camera @ np.asarray(light_camera, float)
    cos = np.abs(cos) if not mesh.watertight else np.maximum(cos, 0.0)
    return (ambient + diffuse * cos[face_index]).astype(np.float32)


def object_points(canvas: Canvas, T_camera_object: np.ndarray, depth: np.ndarray, rows, cols) -> np.ndarray:
    """Object-frame 3D points seen at canvas pixels (rows, cols) with their depths."""
    p_camera = canvas.rays()[rows, cols] * depth[rows, cols, None]
    return transform_points(invert_transform(T_camera_object), p_camera)


def cell_texture(points_object: np.ndarray, cell_m: float, contrast: float, seed: int) -> np.ndarray:
    """Albedo factor in [1 - contrast, 1] per point: random grey per cubic cell of side cell_m.

    A 3D cell pattern needs no UV map and gives a markerless tracker edges and corners on
    every face.
    """
    cells = np.floor(points_object / cell_m).astype(np.int64)
    h = (cells[:, 0] * 73856093) ^ (cells[:, 1] * 19349663) ^ (cells[:, 2] * 83492791) ^ (seed * 2654435761)
    h = (h ^ (h >> 13)) * 1274126177
    value = ((h >> 8) & 0xFFFF).astype(np.float32) / 65535.0
    return 1.0 - contrast * value
