"""Z-buffer rasterisation of triangle meshes in numpy, exact at pixel centres.

Triangles are grouped by the size of their pixel bounding box (rounded up to a power of
two) and each group is tested against a fixed stencil of pixel centres by broadcasting,
so no triangle is drawn by a Python loop. Coverage comes from the three edge functions
(barycentric weights >= 0 at the pixel centre); 1/z is affine in the image, so depth is
exact (perspective-correct) for every covered pixel; ``np.minimum.at`` keeps the nearest
surface per pixel.
"""
import numpy as np

# Triangles reaching in front of this plane are dropped here; rasterize_mesh clips meshes
# against it first (ar_tracking.render.mesh.clip_near), so only raw callers see drops.
NEAR_M = 1e-2
# Candidate pixels per broadcast block, so a frame-filling triangle does not allocate gigabytes.
_BLOCK = 1 << 21
_SMALL_STENCIL = 16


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
    # Edge functions relative to the box origin: l_i(dx, dy) = c_i + a_i dx + b_i dy.
    inv_area = 1.0 / area
    coeffs = []
    for i, j in ((1, 2), (2, 0), (0, 1)):
        xi, yi, xj, yj = x[:, i] - x0, y[:, i] - y0, x[:, j] - x0, y[:, j] - y0
        coeffs.append(tuple(c.astype(np.float32) for c in
                            ((xi * yj - xj * yi) * inv_area, (yi - yj) * inv_area, (xj - xi) * inv_area)))
    # 1/z = sum_i l_i / z_i, affine in the pixel as well.
    iz = 1.0 / zf
    zc, za, zb = (sum(coeffs[k][m].astype(np.float64) * iz[:, k] for k in range(3)) for m in range(3))
    sx = _pow2_ceil(bw)
    sy = _pow2_ceil(bh)
    # Each stencil shape costs a few numpy calls whatever its size: small ones share square
    # stencils, which test a few needless pixels but halve the calls on a dense CAD model.
    small = np.maximum(sx, sy) <= _SMALL_STENCIL
    sx[small] = sy[small] = np.maximum(sx, sy)[small]
    flat_depth = depth.reshape(-1)
    flat_face = face_index.reshape(-1)
    cls = sx * 65536 + sy
    order = np.argsort(cls, kind='stable')
    uniq, first = np.unique(cls[order], return_index=True)
    bounds = list(first) + [order.size]
    for k, key in enumerate(uniq):
        group = order[bounds[k]:bounds[k + 1]]
        w, h = int(key // 65536), int(key % 65536)
        per_block = max(1, _BLOCK // (w * h))
        for s in range(0, group.size, per_block):
            _raster_group(group[s:s + per_block], w, h, coeffs, zc, za, zb, x0, y0, ids + face_offset,
                          width, height, flat_depth, flat_face)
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


def _pow2_ceil(n: np.ndarray) -> np.ndarray:
    return (2 ** np.ceil(np.log2(np.maximum(n, 1)))).astype(np.int64)


def _raster_group(g, w, h, coeffs, zc, za, zb, x0, y0, ids, width, height, flat_depth, flat_face):
    # A covered pixel centre is inside the triangle's box, so the stencil needs no box test,
    # only the image bound where the box was clipped. Each edge function is split into a
    # row term and a column term, so a candidate costs one add and one compare per edge.
    dx = np.arange(w, dtype=np.float32)
    dy = np.arange(h, dtype=np.float32)
    inside = None
    for c, a, b in coeffs:
        rows = c[g, None] + b[g, None] * dy          # (T, h)
        cols = a[g, None] * dx                       # (T, w)
        edge = (rows[:, :, None] + cols[:, None, :]) >= 0
        inside = edge if inside is None else np.logical_and(inside, edge, out=inside)
    t_idx, r_idx, c_idx = np.nonzero(inside)
    t = g[t_idx]
    ddx = dx[c_idx]
    ddy = dy[r_idx]
    px = x0[t] + ddx
    py = y0[t] + ddy
    in_image = (px < width) & (py < height)
    if not in_image.all():
        t, px, py, ddx, ddy = t[in_image], px[in_image], py[in_image], ddx[in_image], ddy[in_image]
    if t.size == 0:
        return
    d = (1.0 / (zc[t] + za[t] * ddx + zb[t] * ddy)).astype(np.float32)
    pix = py.astype(np.int64) * width + px.astype(np.int64)
    np.minimum.at(flat_depth, pix, d)
    win = flat_depth[pix] == d
    flat_face[pix[win]] = ids[t[win]]
