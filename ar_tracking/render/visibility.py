"""Which of a mesh's own edges a camera sees at a pose: the edges' kinds and a self-occlusion depth test.

One piece for the overlay's hidden-line wireframe and the markerless tracker's edge samples:

- ``edge_table``: a mesh's edges with their faces and which are creases;
- ``facing_camera`` (the rasteriser's back-face test, from ``render.mesh``): the faces turned
  towards the camera;
- ``edge_kinds``: occluding contours (one face towards the camera, one away) and the creases
  that show because a face of theirs looks at the camera;
- ``self_occlusion``: the mesh's own z-buffer in the ideal (pinhole) image, reduced to the
  farthest depth around each pixel, whose ``shows`` tells edge points the surface hides.
  Either over the whole mesh (reusable at a nearby pose: a refinement's later iterations
  need no new render) or only at given pixels (a dense CAD model has thousands of triangles
  and a wireframe a few hundred samples, so most triangles cover none of them).
"""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.render.mesh import clip_near, facing_camera, plane_offsets
from ar_tracking.render.raster import NEAR_M, pixel_boxes, rasterize

# Depth test slack, relative: rasterised depth is exact at pixel centres only, and a sloped face's depth
# changes across a pixel in proportion to its depth. Larger, a hidden edge would show near its ends.
DEPTH_TOLERANCE = 0.005
_NEIGHBOURHOOD = np.ones((3, 3), np.uint8)
# Neighbours closer than this to coplanar (a quad split in two) share an edge that never shows.
_COPLANAR_COS = np.cos(np.radians(1.0))


def edge_table(faces: np.ndarray, face_normals: np.ndarray, crease_deg: float) -> tuple:
    """The edges of triangles ``faces`` that can show: (edges (E, 2) vertex indices, edge_faces (E, 2)
    face indices, -1 where open; crease (E,) bool: sharper than ``crease_deg`` or open; closed: every
    edge has two faces, so back faces never show). An edge of more than two faces pairs the first two.
    """
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(len(faces)), 3)
    key = np.sort(half, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, owner = key[order], owner[order]
    edges, start, count = np.unique(key, axis=0, return_index=True, return_counts=True)
    edge_faces = np.full((len(edges), 2), -1, dtype=np.int64)
    edge_faces[:, 0] = owner[start]
    two = count >= 2
    edge_faces[two, 1] = owner[start[two] + 1]
    cos = np.full(len(edges), -1.0)
    cos[two] = np.einsum('ij,ij->i', face_normals[edge_faces[two, 0]], face_normals[edge_faces[two, 1]])
    keep = cos < _COPLANAR_COS
    crease = (~two | (cos < np.cos(np.radians(crease_deg))))[keep]
    return edges[keep], edge_faces[keep], crease, bool(two.all())


def edge_kinds(edge_faces: np.ndarray, crease: np.ndarray, front: np.ndarray) -> tuple:
    """(E,) bool each, for edges between faces ``edge_faces`` (E, 2; -1 where open) given the faces'
    ``front``: the occluding contours (one face towards the camera, one away), and the creases
    (or open edges) that show because a face of theirs looks at the camera."""
    f0, f1 = edge_faces[:, 0], edge_faces[:, 1]
    has_two = f1 >= 0
    front0 = front[f0]
    front1 = has_two & front[np.maximum(f1, 0)]
    return has_two & (front0 != front1), crease & (front0 | front1)


@dataclass
class OcclusionMap:
    """``farthest`` (h, w) float32: the farthest surface depth in each pixel's 3x3 neighbourhood (inf
    where none reaches it), pixel (0, 0) being ideal pixel ``origin``."""
    farthest: np.ndarray
    origin: np.ndarray

    def shows(self, uv_ideal: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(N,) bool: which points (ideal pixels, depths) no nearer surface hides; points off the map show.

        An edge point shows where its neighbourhood reaches a surface not nearer than the point:
        beside an edge lies the edge's own face or what is behind it (the background, a farther
        part), never on every side a nearer surface, unless one covers the edge. At a curved
        outline the surface's own next pixel is nearer by more than any tolerance, but the pixel
        outside it is not.
        """
        cr = _pixel(uv_ideal, self.origin)
        h, w = self.farthest.shape
        inside = (cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)
        out = np.ones(len(uv_ideal), bool)
        out[inside] = (self.farthest[cr[inside, 1], cr[inside, 0]]
                       >= depth[inside] * (1 - DEPTH_TOLERANCE))
        return out


def self_occlusion(points_camera: np.ndarray, faces: np.ndarray, camera: CameraModel,
                   at_ideal: np.ndarray | None = None) -> OcclusionMap:
    """The occlusion map of triangles ``faces`` over vertices ``points_camera`` (camera frame): of the
    whole mesh's box, or with ``at_ideal`` (N, 2), only valid at those ideal pixels.

    Pass a closed mesh's front faces only: its back faces never show. Triangles crossing the
    near plane are clipped, so a mesh reaching behind the camera keeps its visible part.
    """
    # A non-finite pose puts the mesh nowhere.
    if not np.all(np.isfinite(points_camera)):
        return _hiding_nothing()
    if np.any(points_camera[:, 2] <= NEAR_M * 1.001):
        points_camera, faces, _ = clip_near(points_camera, faces)
    uv = camera.project_ideal(points_camera)
    z = points_camera[:, 2]
    bound = np.array([camera.width, camera.height])
    # A mesh reaching behind the camera projects without bound: the box is cut to twice the image.
    if at_ideal is None:
        at = uv[z > NEAR_M]
    else:
        at = at_ideal[np.all((at_ideal >= -bound) & (at_ideal <= 2 * bound), axis=1)]
    crop = _crop(at, bound)
    if crop is None:
        return _hiding_nothing()
    lo, hi = crop
    w, h = (hi - lo + 1).astype(int)
    uv = uv - lo
    covered = None
    if at_ideal is not None:
        # Only the triangles whose pixel box holds a needed pixel (a sample's neighbourhood): an
        # integral image of the needed pixels counts them in each box from its four corners. A box
        # clamped onto the crop's border may count a border pixel it does not reach: that only
        # rasterises a triangle for nothing.
        needed = np.zeros((h, w), np.uint8)
        cr = _pixel(at, lo)
        needed[cr[:, 1], cr[:, 0]] = 1
        hits = cv2.integral(cv2.dilate(needed, _NEIGHBOURHOOD))
        x0, x1, y0, y1 = (np.clip(v, 0, n).astype(int) for v, n in
                          zip(pixel_boxes(uv[faces, 0], uv[faces, 1]), (w - 1, w - 1, h - 1, h - 1)))
        covered = hits[y1 + 1, x1 + 1] - hits[y0, x1 + 1] - hits[y1 + 1, x0] + hits[y0, x0] > 0
    depth, _ = rasterize(uv, z, faces, int(w), int(h), face_mask=covered)
    return OcclusionMap(cv2.dilate(depth, _NEIGHBOURHOOD), lo)


def _crop(at: np.ndarray, bound: np.ndarray) -> tuple | None:
    """The (lo, hi) ideal pixel corners of the box around ideal pixels ``at`` cut to ``-bound .. 2 bound``,
    with a margin of 2 px, or None when it holds none of them: the mesh then hides nothing there."""
    if len(at) == 0:
        return None
    low, high = at.min(axis=0), at.max(axis=0)
    if np.any(low > 2 * bound) or np.any(high < -bound):
        return None
    return np.floor(np.maximum(low, -bound)) - 2, np.ceil(np.minimum(high, 2 * bound)) + 2


def _hiding_nothing() -> OcclusionMap:
    """The map of a mesh with no pixel to render: every point shows."""
    return OcclusionMap(np.full((1, 1), np.inf, np.float32), np.zeros(2))


def _pixel(uv_ideal: np.ndarray, origin: np.ndarray) -> np.ndarray:
    return np.rint(uv_ideal - origin).astype(np.int64)
