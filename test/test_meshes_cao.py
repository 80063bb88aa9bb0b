"""ViSP .cao parsing: points, lines, faces from points and from lines, load() of another file."""
import numpy as np
import pytest

from ar_tracking.meshes.cao import MeshFileError, load_cao, load_cao_model
from ar_tracking.markerless.model import load_object_model

CUBE_POINTS = '\n'.join(f'{x} {y} {z}' for x in (0, 1) for y in (0, 1) for z in (0, 1))
# Outward-wound quads of the unit cube whose points are (x, y, z) = bits of the index.
CUBE_FACES = '4 0 1 3 2\n4 4 6 7 5\n4 0 4 5 1\n4 2 3 7 6\n4 0 2 6 4\n4 1 5 7 3'


def write(path, text):
    path.write_text(text)
    return path


def cube_file(tmp_path, name='cube.cao', scale=1.0):
    points = '\n'.join(' '.join(str(scale * float(v)) for v in line.split()) for line in CUBE_POINTS.splitlines())
    return write(tmp_path / name, f'V1\n# 3D Points\n8  # number of points\n{points}\n# 3D Lines\n0\n'
                                  f'# Faces from 3D lines\n0\n# Faces from 3D points\n6\n{CUBE_FACES}\n'
                                  '# 3D cylinders\n0\n# 3D circles\n0\n')


def test_cube_faces_from_points_is_a_closed_solid(tmp_path):
    V, F = load_cao(cube_file(tmp_path, scale=100.0))
    assert V.shape == (8, 3) and F.shape == (12, 3)
    model = load_object_model(tmp_path / 'cube.cao', units='mm')
    np.testing.assert_allclose(model.reference_point, [0.05, 0.05, 0.05], atol=1e-9)
    assert len(model.edge_points) == 12


def test_faces_from_lines_and_load_with_transform(tmp_path):
    cube_file(tmp_path, 'part.cao')
    square = write(tmp_path / 'square.cao',
                   'V1\nload("part.cao", t=[2, 0, 0], tu=[0, 0, 0])\n4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n'
                   '4\n0 1\n1 2\n2 3\n3 0\n1\n4 0 1 2 3 name=top\n0\n0\n0\n')
    model = load_cao_model(square)
    assert len(model.points) == 12
    assert model.polygons[0] == [0, 1, 2, 3]
    np.testing.assert_allclose(model.points[4:].min(axis=0), [2, 0, 0])
    assert len(model.edges()) == 4 + 12


@pytest.mark.parametrize('text, message', [
    ('V2\n', 'not a ViSP .cao'),
    ('V1\n3\n0 0 0\n1 0 0\n', 'file ends inside'),
    ('V1\n3\n0 0 0\n1 0 0\n0 1 0\n0\n0\n1\n3 0 1 7\n0\n0\n', 'outside'),
    ('V1\nload("missing.cao")\n0\n0\n0\n0\n0\n0\n', 'cannot read'),
])
def test_bad_files_say_what_is_wrong(tmp_path, text, message):
    with pytest.raises(MeshFileError, match=message):
        load_cao(write(tmp_path / 'bad.cao', text))
