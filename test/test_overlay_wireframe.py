"""Hidden-line removal on a cube seen from a corner: 9 edges visible, 3 hidden, no diagonals."""
import numpy as np
import pytest

from ar_tracking.camera import CameraModel
from ar_tracking.geometry import invert_transform, make_transform
from ar_tracking.overlay.wireframe import build_edge_graph, draw_wireframe, visible_edges

CAMERA = CameraModel.from_intrinsics(640, 480, 500.0, 500.0, 320.0, 240.0)


def _cube(size=0.1):
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) * size - size / 2
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = []
    for a, b, c, d in quads:
        faces += [(a, b, c), (a, c, d)]
    faces = np.array(faces)
    # Orient every face outwards.
    centres = v[faces].mean(axis=1)
    n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    flip = np.einsum('ij,ij->i', n, centres) < 0
    faces[flip] = faces[flip][:, ::-1]
    return v, faces


def _look_at(eye, target=(0, 0, 0)):
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T_world_camera = make_transform(np.column_stack([x, y, z]), eye)
    return invert_transform(T_world_camera)          # T_camera_world


def test_cube_from_a_corner_has_nine_visible_and_three_hidden_edges():
    v, f = _cube()
    graph = build_edge_graph(v, f)
    assert graph.crease.sum() == 12                      # the 6 diagonals are not creases
    T_camera_cube = _look_at(np.array([0.5, 0.4, 0.45]))
    edges = visible_edges(graph, CAMERA, T_camera_cube)
    fully_visible = sum(bool(vis.all()) for _, vis in edges)
    fully_hidden = sum(bool((~vis[1:-1]).all()) for _, vis in edges)
    assert (fully_visible, fully_hidden, len(edges)) == (9, 3, 12)


def test_drawn_pixels_lie_on_the_projected_edges():
    v, f = _cube()
    graph = build_edge_graph(v, f)
    T_camera_cube = _look_at(np.array([0.5, 0.4, 0.45]))
    image = np.zeros((480, 640, 3), np.uint8)
    draw_wireframe(image, graph, CAMERA, T_camera_cube, (0, 255, 0), thickness=1)
    ys, xs = np.nonzero(image[:, :, 1] > 128)
    assert len(xs) > 200
    # Distance of every lit pixel to the nearest projected edge segment.
    from ar_tracking.geometry import transform_points
    uv = CAMERA.project(transform_points(T_camera_cube, v))
    segs = [(uv[a], uv[b]) for a, b in graph.edges[graph.crease]]
    p = np.column_stack([xs, ys]).astype(float)
    best = np.full(len(p), np.inf)
    for a, b in segs:
        d = b - a
        s = np.clip(((p - a) @ d) / (d @ d), 0, 1)
        best = np.minimum(best, np.linalg.norm(p - (a + s[:, None] * d), axis=1))
    assert np.percentile(best, 99) <= 1.0


def test_nothing_is_drawn_for_a_model_behind_the_camera():
    v, f = _cube()
    graph = build_edge_graph(v, f)
    assert visible_edges(graph, CAMERA, make_transform(np.eye(3), [0, 0, -1.0])) == []


@pytest.mark.parametrize('radius_m, distance_m', [(0.02, 0.85), (0.05, 0.5), (0.1, 0.6)])
def test_the_outline_of_a_lone_cylinder_is_all_visible(radius_m, distance_m):
    """Nothing can hide the outline of a convex solid: every silhouette sample is solid. At the
    outline a curved surface's next pixel is nearer than the edge by more than the depth
    tolerance, which a test against the surface around the sample took for an occluder."""
    import trimesh
    body = trimesh.creation.cylinder(radius=radius_m, height=4 * radius_m, sections=64)
    graph = build_edge_graph(body.vertices, body.faces)
    T_camera_model = _look_at(np.array([distance_m, 0.0, 0.3 * distance_m]))
    R, t = T_camera_model[:3, :3], T_camera_model[:3, 3]
    front = graph.face_offsets + graph.face_normals @ (R.T @ t) < 0
    f0, f1 = graph.edge_faces[:, 0], graph.edge_faces[:, 1]
    barrel_outline = (f1 >= 0) & (front[f0] != front[np.maximum(f1, 0)]) & ~graph.crease
    drawn = graph.crease | barrel_outline                  # the order visible_edges lists them in
    outline = set(np.flatnonzero(barrel_outline[drawn]))
    assert len(outline) >= 2                                # the two sides of the barrel
    for k, (_, visible) in enumerate(visible_edges(graph, CAMERA, T_camera_model)):
        if k in outline:
            assert visible.all(), f'outline edge {k}: {np.count_nonzero(~visible)} of {visible.size} samples hidden'
