"""Render one camera frame of a scenario: geometry (meshes, printed targets, occluders) on the
ideal canvas, resampling through the lens distortion, then the imaging chain."""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.geometry.transforms import invert_transform, transform_points
from ar_tracking.render.canvas import Canvas, canvas_for
from ar_tracking.render.mesh import cell_texture, object_points, rasterize_mesh, shade_faces
from ar_tracking.render.planar import render_planar
from ar_tracking.sim.effects import apply_imaging
from ar_tracking.sim.scenario import NS, Scenario


@dataclass
class FrameTruth:
    """Per-pixel truth of a rendered frame, in the camera image."""
    owner: np.ndarray        # (H, W) int16: index into scenario.objects, -2 occluder, -1 background
    depth: np.ndarray        # (H, W) float32 metres, inf for background
    names: list              # scenario object names, for ``owner``


OWNER_BACKGROUND = -1
OWNER_OCCLUDER = -2


def render_frame(scenario: Scenario, t_ns: int, rng: np.random.Generator | None = None, with_truth: bool = False):
    """uint8 image (H, W, 3) BGR or (H, W) mono at acquisition time t_ns (mid-exposure).

    ``rng`` drives the noise (None: no noise). With ``with_truth`` returns (image, FrameTruth).
    With ``imaging.pixel_samples`` s > 1 the scene is drawn s times finer and each pixel averages
    its area (``Canvas.integrate``); the truth is what the pixel centre sees.
    """
    im = scenario.imaging
    canvas = canvas_for(scenario.camera_model, im.pixel_samples)
    if im.blur_exposure_s > 0 and im.blur_samples > 1:
        offsets = (np.arange(im.blur_samples) + 0.5) / im.blur_samples - 0.5
        radiance = None
        for off in offsets:
            r, owner, depth = render_radiance(scenario, canvas, t_ns / NS + off * im.blur_exposure_s)
            radiance = r if radiance is None else radiance + r
        radiance /= im.blur_samples
        if with_truth:
            # Truth of a blurred frame is the mid-exposure geometry.
            _, owner, depth = render_radiance(scenario, canvas, t_ns / NS)
    else:
        radiance, owner, depth = render_radiance(scenario, canvas, t_ns / NS)
    radiance = canvas.integrate(radiance, border_value=(0, 0, 0))
    image = apply_imaging(radiance, im, t_ns / NS, rng)
    if not with_truth:
        return image
    owner_cam = canvas.to_camera(owner.astype(np.float32), cv2.INTER_NEAREST, border_value=OWNER_BACKGROUND)
    depth_cam = canvas.to_camera(depth, cv2.INTER_NEAREST, border_value=np.inf)
    return image, FrameTruth(owner_cam.astype(np.int16), depth_cam, [o.name for o in scenario.objects])


def render_radiance(scenario: Scenario, canvas: Canvas, t_s: float):
    """(radiance (Hc, Wc, 3) float32, owner (Hc, Wc) int16, depth (Hc, Wc) float32) on the canvas."""
    im = scenario.imaging
    truth = scenario.truth(int(round(t_s * NS)))
    T_world_camera = truth['camera']
    T_camera_world = invert_transform(T_world_camera)
    light = im.light_direction if im.light_frame == 'camera' else T_world_camera[:3, :3].T @ im.light_direction
    if np.all(im.background == im.background[0]):
        color = np.full((canvas.height, canvas.width, 3), im.background[0], np.float32)
    else:
        color = np.empty((canvas.height, canvas.width, 3), np.float32)
        color[:] = im.background
    owner = np.full((canvas.height, canvas.width), OWNER_BACKGROUND, np.int16)

    # Meshes (scene objects and camera-fixed booms) share one z-buffer.
    solids = [(k, obj.mesh, T_camera_world @ truth[obj.name], obj) for k, obj in enumerate(scenario.objects)
              if obj.mesh is not None]
    solids += [(OWNER_OCCLUDER, b.mesh, b.T_camera_boom, b) for b in scenario.booms]
    depth, face = None, None
    offsets = []
    offset = 0
    for _, mesh, T, _ in solids:
        depth, face = rasterize_mesh(canvas, T, mesh, depth, face, face_offset=offset)
        offsets.append(offset)
        offset += len(mesh.faces)
    if depth is None:
        depth = np.full((canvas.height, canvas.width), np.inf, np.float32)
    else:
        rows, cols = np.nonzero(face >= 0)
        faces = face[rows, cols]
        solid_of = np.searchsorted(offsets, faces, side='right') - 1
        for k, (who, mesh, T, item) in enumerate(solids):
            sel = solid_of == k
            if not sel.any():
                continue
            r, c, f = rows[sel], cols[sel], faces[sel] - offsets[k]
            shade = shade_faces(mesh, T, f, light, im.ambient, im.diffuse)
            albedo = np.broadcast_to(item.color, (r.size, 3)).astype(np.float32)
            if who >= 0 and item.cell_m > 0:
                pts = object_points(canvas, T, depth, r, c)
                albedo = albedo * cell_texture(pts, item.cell_m, item.cell_contrast, item.seed)[:, None]
            color[r, c] = albedo * shade[:, None]
            owner[r, c] = who

    # Printed targets, composited with their anti-aliased coverage and a depth test.
    for k, obj in enumerate(scenario.objects):
        if not obj.quads:
            continue
        T_camera_object = T_camera_world @ truth[obj.name]
        for quad in obj.quads:
            T = T_camera_object @ quad.T_object_quad
            layer = render_planar(canvas, T, quad.texture)
            if layer is None:
                continue
            x0, y0, x1, y1 = layer.roi
            region_depth = depth[y0:y1, x0:x1]
            visible = (layer.alpha > 0) & (layer.depth < region_depth)
            if not visible.any():
                continue
            n_camera = T[:3, :3] @ quad.texture.normal()
            shade = im.ambient + im.diffuse * max(float(n_camera @ light), 0.0)
            tex = layer.color if layer.color.ndim == 3 else layer.color[..., None]
            a = np.where(visible, layer.alpha, 0.0)[..., None]
            region = color[y0:y1, x0:x1]
            region[:] = region * (1 - a) + tex * shade * a
            solid = visible & (layer.alpha >= 0.5)
            region_depth[solid] = layer.depth[solid]
            owner[y0:y1, x0:x1][visible] = k

    for occ in scenario.patches:
        if occ.active(t_s) and occ.fraction > 0:
            _draw_patches(canvas, occ, scenario, truth, T_camera_world, color, owner, depth)
    return color, owner, depth


def _draw_patches(canvas, occ, scenario, truth, T_camera_world, color, owner, depth):
    """Square patches around the projected centres, sized so they cover ``fraction`` of each
    target's visible silhouette (Chebyshev distance quantile: exact up to ties)."""
    index = {o.name: k for k, o in enumerate(scenario.objects)}
    for name in occ.targets:
        rows, cols = np.nonzero(owner == index[name])
        if rows.size == 0:
            continue
        centres = transform_points(T_camera_world @ truth[name], occ.centres[name])
        centres = centres[centres[:, 2] > 1e-3]
        if len(centres) == 0:
            continue
        uv, _ = canvas.project(centres)
        chebyshev = np.maximum(np.abs(cols[:, None] - uv[None, :, 0]), np.abs(rows[:, None] - uv[None, :, 1]))
        dist = chebyshev.min(axis=1)
        radius = np.quantile(dist, occ.fraction, method='inverted_cdf')
        for u, v in uv:
            x0, x1 = int(max(np.ceil(u - radius), 0)), int(min(np.floor(u + radius), canvas.width - 1)) + 1
            y0, y1 = int(max(np.ceil(v - radius), 0)), int(min(np.floor(v + radius), canvas.height - 1)) + 1
            if x1 <= x0 or y1 <= y0:
                continue
            color[y0:y1, x0:x1] = occ.color
            owner[y0:y1, x0:x1] = -2
            # An occluder in front of everything it covers.
            depth[y0:y1, x0:x1] = np.minimum(depth[y0:y1, x0:x1], 1e-2)
