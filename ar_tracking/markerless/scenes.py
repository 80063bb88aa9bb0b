"""Synthetic test frames of models for evaluation: shaded, anti-aliased, noisy, with lighting changes.

Built on the simulator's z-buffer (``ar_tracking.render.raster``) and its ideal canvas
(``ar_tracking.render.canvas``, which applies the camera's distortion). Every face is
Lambert-shaded; the frame is rendered on a canvas ``supersample`` times finer and averaged
over each camera pixel's area (``Canvas.integrate``, as the simulator's renders), so edges
have true sub-pixel positions. A lighting change is a gain and a gamma (a
non-linear change of grey levels); an occluder is a textured quad in front.
"""
from dataclasses import dataclass, field

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.render.canvas import canvas_for
from ar_tracking.render.raster import rasterize


@dataclass
class SceneObject:
    vertices: np.ndarray            # (V, 3) model frame, metres
    faces: np.ndarray               # (F, 3)
    T_camera_model: np.ndarray
    albedo: float = 0.8
    # Screen-space texture (grey, camera image size) for textured objects such as an occluder.
    texture: np.ndarray | None = None


@dataclass
class Lighting:
    direction_camera: np.ndarray = field(default_factory=lambda: np.array([0.4, 0.7, 1.0]))
    ambient: float = 0.35
    gain: float = 1.0
    gamma: float = 1.0


def textured_background(camera: CameraModel, seed: int = 0, low: float = 40.0, high: float = 110.0) -> np.ndarray:
    """A smooth random grey texture (float32), dark enough that a lit object stands out."""
    rng = np.random.default_rng(seed)
    noise = rng.random((camera.height // 8 + 2, camera.width // 8 + 2)).astype(np.float32)
    tex = cv2.resize(noise, (camera.width, camera.height), interpolation=cv2.INTER_CUBIC)
    tex = cv2.GaussianBlur(tex, (0, 0), 6.0)
    tex = (tex - tex.min()) / max(float(np.ptp(tex)), 1e-6)
    return (low + (high - low) * tex).astype(np.float32)


def occluder_texture(camera: CameraModel, seed: int = 1, cell_px: int = 6) -> np.ndarray:
    """A high-contrast random texture: plenty of edges in every direction to mislead an edge tracker."""
    rng = np.random.default_rng(seed)
    cells = rng.random((camera.height // cell_px + 1, camera.width // cell_px + 1)).astype(np.float32)
    tex = cv2.resize(cells, None, fx=cell_px, fy=cell_px, interpolation=cv2.INTER_NEAREST)
    tex = cv2.GaussianBlur(tex[:camera.height, :camera.width], (0, 0), 1.0)
    return (30 + 200 * tex).astype(np.float32)


def render_frame(camera: CameraModel, objects: list, background: np.ndarray, lighting: Lighting = Lighting(),
                 noise_sigma: float = 2.0, rng: np.random.Generator | None = None, supersample: int = 3,
                 return_masks: bool = False):
    """Render a uint8 grey camera image; with ``return_masks``, also each object's visible-pixel mask."""
    canvas = canvas_for(camera, supersample)
    K, width, height = canvas.K, canvas.width, canvas.height
    depth = face_index = None
    shade = []
    light = np.asarray(lighting.direction_camera, float)
    light = light / np.linalg.norm(light)
    offset = 0
    for obj in objects:
        P = obj.vertices @ obj.T_camera_model[:3, :3].T + obj.T_camera_model[:3, 3]
        uv = P[:, :2] / P[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        depth, face_index = rasterize(uv, P[:, 2], obj.faces, width, height, depth, face_index, offset)
        tri = P[obj.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-18)
        # Two-sided: a face seen from behind is lit as if it faced the camera.
        n *= -np.sign(np.einsum('ij,ij->i', n, tri[:, 0]))[:, None]
        shade.append(obj.albedo * (lighting.ambient + (1 - lighting.ambient) * np.clip(-(n @ light), 0, 1)) * 255)
        offset += len(obj.faces)
    face_shade = np.concatenate(shade + [np.zeros(1)]).astype(np.float32)
    owner = np.concatenate([np.full(len(o.faces), k) for k, o in enumerate(objects)] + [np.array([-1])])
    image = face_shade[face_index]
    pixel_owner = owner[face_index]
    for k, obj in enumerate(objects):
        if obj.texture is not None:
            tex = cv2.resize(obj.texture, (width, height), interpolation=cv2.INTER_NEAREST)
            image = np.where(pixel_owner == k, tex, image)
    image = canvas.integrate(image)
    coverage = canvas.integrate((face_index >= 0).astype(np.float32))
    image = image + (1 - coverage) * background
    image = 255.0 * lighting.gain * np.clip(image / 255.0, 0, 1) ** lighting.gamma
    rng = rng or np.random.default_rng(0)
    if noise_sigma > 0:
        image = image + rng.normal(0, noise_sigma, image.shape)
    frame = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    if not return_masks:
        return frame
    masks = []
    for k in range(len(objects)):
        masks.append(canvas.integrate((pixel_owner == k).astype(np.float32)) > 0.5)
    return frame, masks


def printed_pattern(corner_mark: bool = False) -> np.ndarray:
    """A planar template to print, 400 x 300 px grey: dark blobs and a frame on white; with ``corner_mark``
    also a black square in its top-left corner, so that a half turn is no symmetry of it."""
    rng = np.random.default_rng(0)
    image = np.full((300, 400), 220, np.uint8)
    for _ in range(12):
        x, y = (int(v) for v in rng.integers(20, 380, 2))
        cv2.circle(image, (x, min(y, 280)), int(rng.integers(10, 40)), int(rng.integers(0, 120)), -1)
    cv2.rectangle(image, (30, 30), (369, 269), 30, 6)
    if corner_mark:
        cv2.rectangle(image, (45, 45), (95, 95), 0, -1)
    return image


def box_mesh(size_m) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-wound box centred on its origin: (vertices, faces)."""
    import trimesh
    box = trimesh.creation.box(extents=size_m)
    return np.asarray(box.vertices, float), np.asarray(box.faces, np.int64)


def render_template(camera: CameraModel, template: np.ndarray, width_m: float, T_camera_model: np.ndarray,
                    background: np.ndarray, lighting: Lighting = Lighting(), noise_sigma: float = 2.0,
                    rng: np.random.Generator | None = None) -> np.ndarray:
    """A printed planar pattern (grey image, ``width_m`` wide) seen at a pose, by its exact homography.

    Model frame as ``model.load_planar_template``: origin at the image centre, x along the
    columns, y up the image, z out of the printed face. No distortion (the homography is a pinhole's).
    """
    h, w = template.shape
    m_per_px = width_m / w
    # Template pixel (c, r) -> plane point ((c - (w-1)/2) m, ((h-1)/2 - r) m, 0) -> camera pixel.
    S = np.array([[m_per_px, 0, -(w - 1) / 2 * m_per_px], [0, -m_per_px, (h - 1) / 2 * m_per_px], [0, 0, 1]])
    R, t = T_camera_model[:3, :3], T_camera_model[:3, 3]
    H = camera.K @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
    size = (camera.width, camera.height)
    pattern = cv2.warpPerspective(template.astype(np.float32), H, size, flags=cv2.INTER_LINEAR)
    coverage = cv2.warpPerspective(np.ones_like(template, np.float32), H, size, flags=cv2.INTER_LINEAR)
    image = pattern + (1 - coverage) * background
    image = 255.0 * lighting.gain * np.clip(image / 255.0, 0, 1) ** lighting.gamma
    rng = rng or np.random.default_rng(0)
    if noise_sigma > 0:
        image = image + rng.normal(0, noise_sigma, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)
