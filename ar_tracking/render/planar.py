"""Textured planar quads: the texture is warped by the homography from its corners to their
PROJECTED canvas positions, mip-mapped against aliasing, with fractional edge coverage."""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.geometry.transforms import transform_points
from ar_tracking.render.canvas import Canvas
from ar_tracking.render.raster import NEAR_M
from ar_tracking.render.textures import PlanarTexture


@dataclass
class Layer:
    """One drawable's contribution inside the canvas rectangle ``roi`` = (x0, y0, x1, y1), exclusive ends."""
    roi: tuple
    color: np.ndarray       # (h, w) or (h, w, 3) float32 radiance
    alpha: np.ndarray       # (h, w) float32 coverage in [0, 1]
    depth: np.ndarray       # (h, w) float32 metres along the optical axis (inf where uncovered)


def render_planar(canvas: Canvas, T_camera_target: np.ndarray, texture: PlanarTexture) -> Layer | None:
    """The quad as seen by the canvas; None when it is behind the camera, edge-on or off-image."""
    corners = transform_points(T_camera_target, texture.corners_target())
    if np.any(corners[:, 2] <= NEAR_M):
        return None
    uv, _ = canvas.project(corners)
    normal = T_camera_target[:3, :3] @ texture.normal()
    plane_d = float(normal @ corners[0])
    # Seen from behind (the unprinted side) or edge-on: nothing drawn.
    if plane_d >= -1e-9:
        return None
    x0 = int(max(np.floor(uv[:, 0].min()) - 1, 0))
    y0 = int(max(np.floor(uv[:, 1].min()) - 1, 0))
    x1 = int(min(np.ceil(uv[:, 0].max()) + 2, canvas.width))
    y1 = int(min(np.ceil(uv[:, 1].max()) + 2, canvas.height))
    if x1 <= x0 or y1 <= y0:
        return None
    level = _mip_level(uv, texture)
    stacked = texture.mip(level)
    th, tw = stacked.shape[:2]
    src = np.array([[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]], np.float64)
    dst = uv - [x0, y0]
    H = cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32))
    # getPerspectiveTransform takes float32; refine in float64 so corners land to 1e-6 px.
    H = _refine_homography(H, src, dst)
    channels = stacked.shape[2] - 1
    warped = cv2.warpPerspective(stacked, H, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    alpha = warped[..., channels]
    safe = np.maximum(alpha, 1e-6)
    color = warped[..., 0] / safe if channels == 1 else warped[..., :channels] / safe[..., None]
    rays = canvas.rays()[y0:y1, x0:x1]
    denom = rays @ normal.astype(np.float32)
    with np.errstate(divide='ignore', invalid='ignore'):
        depth = np.where(alpha > 0, plane_d / denom, np.inf).astype(np.float32)
    return Layer((x0, y0, x1, y1), color.astype(np.float32), alpha, depth)


def _mip_level(uv: np.ndarray, texture: PlanarTexture) -> int:
    """The finest level with at most one texel per canvas pixel along every edge.

    Bilinear sampling of a texture denser than the pixels aliases (jagged edges bias corner
    detectors by ~0.1-0.2 px); at 0.5-1 texel per pixel it reconstructs the edge cleanly.
    """
    h, w = texture.image.shape[:2]
    edges = np.linalg.norm(np.roll(uv, -1, axis=0) - uv, axis=1)
    texels = np.array([w, h, w, h], float)
    ratio = np.max(texels / np.maximum(edges, 1e-6))
    return int(max(0, np.floor(np.log2(ratio)) + 1)) if ratio >= 1.0 else 0


def _refine_homography(H, src, dst):
    """Exact DLT solution in float64 for 4 correspondences (H[2,2] = 1)."""
    A, b = [], []
    for (x, y), (u, v) in zip(src, dst):
        A.append([x, y, 1, 0, 0, 0, -u * x, -u * y])
        A.append([0, 0, 0, x, y, 1, -v * x, -v * y])
        b.extend([u, v])
    try:
        h = np.linalg.solve(np.asarray(A), np.asarray(b))
    except np.linalg.LinAlgError:
        return H
    return np.append(h, 1.0).reshape(3, 3)
