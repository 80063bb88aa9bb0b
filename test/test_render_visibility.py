"""Self-occlusion of a mesh's own edges: front faces, edge kinds, and the depth test in both of its modes
(the whole mesh's box, or only at the points tested), on scenes whose answer follows from their geometry."""
import numpy as np
import pytest
import trimesh

from ar_tracking.camera import CameraModel
from ar_tracking.geometry import make_transform, matrix_from_rpy
from ar_tracking.render.visibility import edge_kinds, facing_camera, plane_offsets, self_occlusion

CAMERA = CameraModel.from_intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5)


def _edge_table(mesh):
    """Edges with their two faces and crease flags from trimesh's own adjacency (closed meshes)."""
    crease = mesh.face_adjacency_angles > np.radians(25)
    return mesh.face_adjacency_edges, mesh.face_adjacency, crease


@pytest.mark.parametrize('eye, front_quads, outline, creases_shown', [
    ((0.0, 0.0, -1.0), 1, 4, 4),             # face-on: one square, its four sides outline and show
    ((0.6, 0.5, -0.7), 3, 6, 9),             # from a corner: a hexagon outline, nine edges
    ((0.0, 0.7, -0.7), 2, 6, 7),             # along a face diagonal: two faces, their seven edges
])
def test_a_cube_s_front_faces_outline_and_shown_creases(eye, front_quads, outline, creases_shown):
    cube = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    T_cube_camera = make_transform(np.eye(3), eye)
    T_camera_cube = np.linalg.inv(T_cube_camera)       # camera axes = cube axes; only which side sees counts
    front = facing_camera(cube.face_normals, plane_offsets(cube.vertices, cube.faces, cube.face_normals),
                          T_camera_cube)
    edges, faces, crease = _edge_table(cube)
    silhouette, shown = edge_kinds(faces, crease, front)
    truth = np.einsum('ij,ij->i', cube.face_normals, np.asarray(eye) - cube.vertices[cube.faces[:, 0]]) > 0
    assert np.array_equal(front, truth)
    assert (np.count_nonzero(front), np.count_nonzero(silhouette), np.count_nonzero(shown)) == \
        (2 * front_quads, outline, creases_shown)


def _plate_and_cubes():
    """A plate 1 m ahead, a cube wholly behind it, one beside it (camera frame, metres)."""
    plate = trimesh.creation.box(extents=[0.2, 0.2, 0.02]).apply_translation([0, 0, 1.0])
    hidden = trimesh.creation.box(extents=[0.05] * 3).apply_translation([0, 0, 1.15])
    beside = trimesh.creation.box(extents=[0.05] * 3).apply_translation([0.2, 0, 1.15])
    return trimesh.util.concatenate([plate, hidden, beside])


def _cylinder():
    """A lone cylinder 0.5 m ahead, its axis along the image's rows."""
    body = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=64)
    body.apply_transform(make_transform(matrix_from_rpy(0, np.pi / 2, 0), [0, 0, 0.5]))
    return body


@pytest.mark.parametrize('at_points', [False, True], ids=['whole box', 'at the points'])
@pytest.mark.parametrize('scene, point, shows', [
    (_plate_and_cubes, (0.0, 0.0, 1.125), False),        # the hidden cube's front face, behind the plate
    (_plate_and_cubes, (0.025, 0.025, 1.125), False),    # ... and its corner
    (_plate_and_cubes, (0.1, 0.1, 0.99), True),          # the plate's front corner, on its outline
    (_plate_and_cubes, (0.1, 0.0, 0.99), True),          # the plate's front edge
    (_plate_and_cubes, (0.225, 0.0, 1.175), False),      # the cube beside: back edge behind its own front face
    (_plate_and_cubes, (0.175, 0.0, 1.175), True),       # ... back edge at the end of its seen side face
    (_plate_and_cubes, (0.2, 0.0, 1.125), True),         # ... middle of its front face
    (_cylinder, (0.0, 0.05, 0.5), True),                 # the curved outline, its surface turning away
    (_cylinder, (0.0, 0.0, 0.55), False),                # the far side, behind the near one
])
def test_which_points_of_a_mesh_its_own_surface_hides(scene, point, shows, at_points):
    mesh = scene()
    front = facing_camera(mesh.face_normals, plane_offsets(mesh.vertices, mesh.faces, mesh.face_normals), np.eye(4))
    point = np.array([point], float)
    uv = CAMERA.project_ideal(point)
    occlusion = self_occlusion(np.asarray(mesh.vertices), mesh.faces[front], CAMERA, uv if at_points else None)
    assert occlusion.shows(uv, point[:, 2]).tolist() == [shows]


def test_the_two_modes_agree_on_every_edge_sample():
    """The map at given points holds the whole-box map's values there: same answers, cheaper render."""
    mesh = _plate_and_cubes()
    front = facing_camera(mesh.face_normals, plane_offsets(mesh.vertices, mesh.faces, mesh.face_normals), np.eye(4))
    edges, _, _ = _edge_table(mesh)
    s = np.linspace(0, 1, 25)[:, None, None]
    points = (mesh.vertices[edges[:, 0]] * (1 - s) + mesh.vertices[edges[:, 1]] * s).reshape(-1, 3)
    uv = CAMERA.project_ideal(points)
    whole = self_occlusion(np.asarray(mesh.vertices), mesh.faces[front], CAMERA).shows(uv, points[:, 2])
    sparse = self_occlusion(np.asarray(mesh.vertices), mesh.faces[front], CAMERA, uv).shows(uv, points[:, 2])
    assert 0 < np.count_nonzero(whole) < len(whole)
    assert np.array_equal(whole, sparse)


@pytest.mark.parametrize('at_points', [False, True], ids=['whole box', 'at the points'])
@pytest.mark.parametrize('offset', [
    (-5.0, 0.0, 0.0),          # far left: beyond the box cut to twice the image
    (2.5, 0.0, 0.0),           # far right
    (0.0, -2.0, 0.0),          # far above
    (0.0, 2.0, 0.0),           # far below
    (2.5, 2.0, 0.0),           # beyond a corner
    (1.0, 0.0, 0.0),           # just right of the image, inside the cut box
    (0.0, 0.0, -3.0),          # behind the camera
    (np.nan, 0.0, 0.0),        # a non-finite pose
], ids=['left', 'right', 'above', 'below', 'corner', 'just right', 'behind', 'nan'])
def test_a_mesh_out_of_view_hides_nothing_in_the_image(offset, at_points):
    """Every pixel of the image shows, even behind where the plate would be: no part of the mesh lies there."""
    mesh = _plate_and_cubes()
    u, v = np.meshgrid(np.arange(0, CAMERA.width, 4.0), np.arange(0, CAMERA.height, 4.0))
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    occlusion = self_occlusion(np.asarray(mesh.vertices) + offset, mesh.faces, CAMERA, uv if at_points else None)
    assert occlusion.shows(uv, np.full(len(uv), 10.0)).all()
