"""Z-buffer rasterisation of triangle meshes, exact at pixel centres.

Each triangle is tested at the pixel centres of its bounding box by its three edge functions
(barycentric weights >= 0 at the centre), in a compiled loop (numba): a thin diagonal triangle
(a cylinder's side) covers a small part of its box, and numpy's broadcasting over whole boxes
spent most of a tracked frame there. 1/z is affine in the image, so depth is exact
(perspective-correct) for every covered pixel, and the nearest surface keeps the pixel.
"""
import numpy as np
from numba import njit

# Triangles reaching in front of this plane are dropped here; rasterize_mesh clips meshes
# against it first (ar_tracking.render.mesh.clip_near), so only raw callers see drops.
NEAR_M = 1e-2


def rasterize(uv: np.ndarray, z: np.ndarray, faces: np.ndarray, width: int, height: int,
              depth: np.ndarray | None = None, face_index: np.ndarray | None = None,
              face_offset: int = 0, face_mask: np.ndarray | None = None,
              face_ids: np.ndarray | None = None):
    """Rasterise triangles given by ideal (undistorted) pixel positions and camera depths.

    ``uv`` (V, 2) pixels in OpenCV's convention, ``z`` (V,) depth along the optical axis,
    ``faces`` (F, 3) vertex indices; ``face_mask`` (F,) bool selects the faces to draw (e.g.
    front faces); ``face_ids`` (F,) the ids to write (default: the face's row). Returns
    ``depth`` (H, W) float32 (inf where empty) and ``face_index`` (H, W) int32 (-1 where
    empty). Passing existing buffers composes several meshes in one z-buffer;
    ``face_offset`` is added to the face ids written.
    """
    if depth is None:
        depth = np.full((height, width), np.inf, dtype=np.float32)
    if face_index is None:
        face_index = np.full((height, width), -1, dtype=np.int32)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    ids = np.arange(faces.shape[0]) if face_ids is None else np.asarray(face_ids, dtype=np.int64)
    if face_mask is not None:
        faces, ids = faces[face_mask], ids[face_mask]
    if faces.size == 0:
        return depth, face_index
    zf = z[faces]
    keep = (zf[:, 0] > NEAR_M) & (zf[:, 1] > NEAR_M) & (zf[:, 2] > NEAR_M)
    faces, zf, ids = faces[keep], zf[keep], ids[keep]
    x = uv[faces, 0]
    y = uv[faces, 1]
    x0, x1, y0, y1 = pixel_boxes(x, y)
    x0, y0 = np.maximum(x0, 0), np.maximum(y0, 0)
    x1, y1 = np.minimum(x1, width - 1), np.minimum(y1, height - 1)
    bw = x1 - x0 + 1
    bh = y1 - y0 + 1
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    ok = (bw > 0) & (bh > 0) & (np.abs(area) > 1e-12)
    if not ok.any():
        return depth, face_index
    x, y, zf, ids, x0, y0, bw, bh, area = (a[ok] for a in (x, y, zf, ids, x0, y0, bw, bh, area))
    # Edge functions relative to the box origin: l_i(dx, dy) = c_i + a_i dx + b_i dy, in float32 (the
    # coverage test at pixel centres needs no more).
    inv_area = 1.0 / area
    edge = np.empty((9, len(x)), np.float32)
    iz = 1.0 / zf
    z_affine = np.zeros((3, len(x)))
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        xi, yi, xj, yj = x[:, i] - x0, y[:, i] - y0, x[:, j] - x0, y[:, j] - y0
        edge[3 * k:3 * k + 3] = ((xi * yj - xj * yi) * inv_area, (yi - yj) * inv_area, (xj - xi) * inv_area)
        # 1/z = sum_i l_i / z_i, affine in the pixel as well.
        z_affine += edge[3 * k:3 * k + 3].astype(np.float64) * iz[:, k]
    _raster_boxes(edge, z_affine, x0.astype(np.int64), y0.astype(np.int64), bw.astype(np.int64),
                  bh.astype(np.int64), ids + face_offset, depth.reshape(-1), face_index.reshape(-1), width)
    return depth, face_index


def pixel_boxes(x: np.ndarray, y: np.ndarray):
    """The first and last pixel column and row (x0, x1, y0, y1) whose centres a triangle can
    cover, from its corners' pixel coordinates x, y (T, 3); empty where x1 < x0 or y1 < y0.

    Three-way elementwise minima: numpy's reductions along a length-3 axis cost several
    times more, and this runs on every triangle of every frame.
    """
    return (np.ceil(np.minimum(np.minimum(x[:, 0], x[:, 1]), x[:, 2])),
            np.floor(np.maximum(np.maximum(x[:, 0], x[:, 1]), x[:, 2])),
            np.ceil(np.minimum(np.minimum(y[:, 0], y[:, 1]), y[:, 2])),
            np.floor(np.maximum(np.maximum(y[:, 0], y[:, 1]), y[:, 2])))


@njit(cache=True, nogil=True)
def _raster_boxes(edge, z_affine, x0, y0, bw, bh, ids, flat_depth, flat_face, width):
    """Each triangle in turn over the pixel centres of its box: covered where its three edge functions are
    >= 0; the nearer (or, at equal depth, the later) surface wins the pixel."""
    for t in range(x0.size):
        for r in range(bh[t]):
            dy = np.float32(r)
            e0 = edge[0, t] + edge[2, t] * dy
            e1 = edge[3, t] + edge[5, t] * dy
            e2 = edge[6, t] + edge[8, t] * dy
            row = (y0[t] + r) * width + x0[t]
            for c in range(bw[t]):
                dx = np.float32(c)
                if e0 + edge[1, t] * dx >= 0 and e1 + edge[4, t] * dx >= 0 and e2 + edge[7, t] * dx >= 0:
                    d = np.float32(1.0 / (z_affine[0, t] + z_affine[1, t] * np.float64(dx)
                                          + z_affine[2, t] * np.float64(dy)))
                    if d <= flat_depth[row + c]:
                        flat_depth[row + c] = d
                        flat_face[row + c] = ids[t]
