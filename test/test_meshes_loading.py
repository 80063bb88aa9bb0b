"""Mesh loading by suffix, units and validation."""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ar_tracking.meshes import LOADERS, MeshFileError, load_mesh, mesh_from_arrays, register_loader

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('suffix', ['.stl', '.obj', '.ply', '.off'])
def test_formats_load_the_same_box(tmp_path, suffix):
    box = trimesh.creation.box(extents=[10.0, 20.0, 30.0])
    path = tmp_path / f'box{suffix}'
    box.export(path)
    mesh = load_mesh(path, scale='mm')
    assert mesh.watertight and len(mesh.faces) == 12
    assert np.allclose(np.ptp(mesh.vertices, axis=0), [0.01, 0.02, 0.03])


def test_shipped_meshes_are_valid():
    for name, faces in (('tool.stl', 4876), ('slot.ply', 60), ('boom.obj', 144)):
        mesh = load_mesh(REPO / 'bags/meshes' / name)
        assert mesh.watertight and len(mesh.faces) == faces, name


@pytest.mark.parametrize('name, content, words', [
    ('empty.stl', b'', 'empty'),
    ('empty.obj', b'# no geometry\n', 'empty'),
    ('broken.ply', b'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n', 'cannot parse'),
    ('model.xyz', b'1 2 3\n', 'unsupported mesh format'),
])
def test_bad_files_raise_one_clear_error(tmp_path, name, content, words):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(MeshFileError, match=words):
        load_mesh(path)


def test_missing_file_and_unknown_unit(tmp_path):
    with pytest.raises(MeshFileError, match='not found'):
        load_mesh(tmp_path / 'missing.stl')
    with pytest.raises(MeshFileError, match='unknown unit'):
        load_mesh(REPO / 'bags/meshes/tool.stl', scale='furlong')


def test_open_mesh_is_usable_with_a_warning_and_bad_arrays_are_rejected():
    mesh = mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert not mesh.watertight and any('watertight' in w for w in mesh.warnings)
    with pytest.raises(MeshFileError, match='outside'):
        mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]])
    with pytest.raises(MeshFileError, match='degenerate'):
        mesh_from_arrays([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]])
    with pytest.raises(MeshFileError, match='NaN'):
        mesh_from_arrays([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])


def test_registry_dispatches_by_suffix(tmp_path):
    path = tmp_path / 'tri.custom'
    path.write_text('x')
    register_loader('.custom', lambda p: (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]])))
    try:
        assert len(load_mesh(path, scale=2.0).faces) == 1
        assert load_mesh(path, scale=2.0).vertices.max() == 2.0
    finally:
        LOADERS.pop('.custom')
