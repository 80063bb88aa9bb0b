"""The rasteriser agrees with the camera model: silhouettes, depths, z-buffer order."""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ar_tracking.camera.model import CameraModel, load_camera_yaml
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, transform_points
from ar_tracking.meshes import load_mesh, mesh_from_arrays
from ar_tracking.render import render_depth, render_silhouette

REPO = Path(__file__).resolve().parents[1]
DISTORTED = load_camera_yaml(REPO / 'bags/cameras/sim_640x480.yaml')
PINHOLE = load_camera_yaml(REPO / 'bags/cameras/sim_640x480_pinhole.yaml')


def projected_mesh_mask(camera: CameraModel, T, mesh) -> np.ndarray:
    """Independent truth: vertices projected with cv2.projectPoints (distortion included), then
    every pixel centre tested against every projected triangle, one triangle at a time."""
    # A straight 3D edge bends under distortion: split edges to 2 cm so straight image edges are close.
    vertices, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=0.02)
    uv = camera.project(transform_points(T, vertices))
    mask = np.zeros((camera.height, camera.width), bool)
    for a, b, c in uv[faces]:
        lo = np.maximum(np.ceil(np.minimum(np.minimum(a, b), c)), 0).astype(int)
        hi = np.minimum(np.floor(np.maximum(np.maximum(a, b), c)), [camera.width - 1, camera.height - 1]).astype(int)
        if np.any(hi < lo):
            continue
        v, u = np.mgrid[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1]
        e = [(q[0] - p[0]) * (v - p[1]) - (q[1] - p[1]) * (u - p[0]) for p, q in ((a, b), (b, c), (c, a))]
        inside = ((e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)) | ((e[0] <= 0) & (e[1] <= 0) & (e[2] <= 0))
        mask[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] |= inside
    return mask


@pytest.mark.parametrize('camera', [DISTORTED, PINHOLE], ids=['distorted', 'pinhole'])
@pytest.mark.parametrize('rpy_deg, position', [
    ((20, 30, 10), (0.0, 0.0, 0.45)),
    ((110, -20, 60), (0.08, -0.05, 0.5)),
    ((-60, 10, 200), (-0.12, 0.1, 0.55)),
])
def test_cad_silhouette_matches_the_projected_mesh(camera, rpy_deg, position):
    mesh = load_mesh(REPO / 'bags/meshes/tool.stl')
    T = make_transform(matrix_from_rpy(*np.radians(rpy_deg)), position) @ make_transform(np.eye(3), [0, 0, -0.12])
    rendered = render_silhouette(camera, T, mesh)
    truth = projected_mesh_mask(camera, T, mesh)
    assert truth.sum() > 3000
    iou = (rendered & truth).sum() / (rendered | truth).sum()
    assert iou >= 0.99, iou


def test_depth_of_a_tilted_plane_is_exact():
    plate = mesh_from_arrays([[-0.3, -0.3, 0], [0.3, -0.3, 0], [0.3, 0.3, 0], [-0.3, 0.3, 0]], [[0, 1, 2], [0, 2, 3]])
    R = matrix_from_rpy(np.radians(25), np.radians(-15), 0)
    T = make_transform(R, [0.0, 0.0, 1.0])
    depth, face = render_depth(PINHOLE, T, plate)
    rows, cols = np.nonzero(face >= 0)
    assert rows.size > 50_000
    # The ray through each pixel centre meets the plane n . X = n . t.
    n = R[:, 2]
    rays = np.stack([(cols - PINHOLE.cx) / PINHOLE.fx, (rows - PINHOLE.cy) / PINHOLE.fy, np.ones(rows.size)], axis=1)
    expected = (n @ T[:3, 3]) / (rays @ n)
    assert np.max(np.abs(depth[rows, cols] - expected)) < 1e-5


def test_z_buffer_keeps_the_nearer_surface_whatever_the_drawing_order():
    near = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    far = trimesh.creation.box(extents=[0.6, 0.6, 0.2])
    far.apply_translation([0, 0, 0.5])
    for parts, near_first in (([near, far], True), ([far, near], False)):
        both = trimesh.util.concatenate(parts)
        mesh = mesh_from_arrays(both.vertices, both.faces, 'two boxes')
        depth, face = render_depth(PINHOLE, make_transform(np.eye(3), [0, 0, 1.5]), mesh)
        n_first = len(parts[0].faces)
        centre_face = face[240, 320]
        assert (centre_face < n_first) == near_first
        assert depth[240, 320] == pytest.approx(1.4, abs=1e-6)
        # Outside the near box the far box shows at its front face.
        assert depth[240, 320 + 60] == pytest.approx(1.9, abs=1e-6)


def test_open_mesh_renders_both_sides():
    quad = mesh_from_arrays([[-0.2, -0.2, 0], [0.2, -0.2, 0], [0.2, 0.2, 0], [-0.2, 0.2, 0]], [[0, 1, 2], [0, 2, 3]])
    assert not quad.watertight
    for rpy in ((0, 0, 0), (180, 0, 0)):
        T = make_transform(matrix_from_rpy(*np.radians(rpy)), [0, 0, 1])
        assert render_silhouette(PINHOLE, T, quad).sum() > 40_000


def test_a_floor_reaching_behind_the_camera_is_clipped_not_dropped():
    # Two triangles from 5 m behind to 20 m in front of the camera, 0.5 m below it (y is down).
    floor = mesh_from_arrays([[-10, 0.5, -5], [10, 0.5, -5], [10, 0.5, 20], [-10, 0.5, 20]], [[0, 1, 2], [0, 2, 3]])
    depth, face = render_depth(PINHOLE, np.eye(4), floor)
    rows, cols = np.nonzero(face >= 0)
    ray_y = (rows - PINHOLE.cy) / PINHOLE.fy
    assert rows.min() == int(np.ceil(PINHOLE.cy + 0.5 / 20 * PINHOLE.fy))   # the far edge at 20 m
    assert (face >= 0)[-1].all()                                           # the nearest row is covered
    assert np.max(np.abs(depth[rows, cols] - 0.5 / ray_y) / (0.5 / ray_y)) < 1e-5
