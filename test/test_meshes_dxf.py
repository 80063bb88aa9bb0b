"""DXF 3DFACE and POLYFACE meshes through ezdxf."""
import ezdxf
import numpy as np
import pytest
import trimesh

from ar_tracking.meshes.cao import MeshFileError
from ar_tracking.meshes.dxf import load_dxf
from ar_tracking.markerless.model import load_object_model


def box_quads(size):
    box = trimesh.creation.box(extents=size)
    return np.asarray(box.vertices), np.asarray(box.faces)


def test_3dface_box_loads_as_a_closed_solid(tmp_path):
    V, F = box_quads([200, 100, 50])
    doc = ezdxf.new()
    for tri in F:
        a, b, c = (tuple(V[i]) for i in tri)
        doc.modelspace().add_3dface([a, b, c, c])
    doc.saveas(tmp_path / 'box.dxf')
    vertices, faces = load_dxf(tmp_path / 'box.dxf')
    assert vertices.shape == (8, 3) and faces.shape == (12, 3)
    model = load_object_model(tmp_path / 'box.dxf', units='mm')
    np.testing.assert_allclose(np.ptp(model.vertices, axis=0), [0.2, 0.1, 0.05])
    np.testing.assert_allclose(model.reference_point, 0, atol=1e-12)


def test_polyface_quads_are_split(tmp_path):
    V, _ = box_quads([1, 1, 1])
    doc = ezdxf.new()
    mesh = doc.modelspace().add_polyface()
    corners = [(-0.5, -0.5, 0), (0.5, -0.5, 0), (0.5, 0.5, 0), (-0.5, 0.5, 0)]
    mesh.append_face(corners)
    mesh.append_face([(x, y, 1.0) for x, y, _ in corners])
    mesh.optimize()
    doc.saveas(tmp_path / 'plates.dxf')
    vertices, faces = load_dxf(tmp_path / 'plates.dxf')
    assert len(vertices) == 8 and faces.shape == (4, 3)


def test_not_a_dxf(tmp_path):
    (tmp_path / 'x.dxf').write_text('hello')
    with pytest.raises(MeshFileError, match='x.dxf'):
        load_dxf(tmp_path / 'x.dxf')
