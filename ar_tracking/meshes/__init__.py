"""Triangle meshes for rendering and model-based tracking, loaded by file suffix.

``load_mesh(path, scale=...)`` returns a :class:`Mesh` (plain numpy, metres). STL, OBJ,
PLY and OFF go through trimesh; further formats register a loader in ``LOADERS``
(``register_loader('.dxf', 'ar_tracking.meshes.dxf:load_dxf')``); a loader takes a path
and returns ``(vertices (N, 3), faces (M, 3))`` in the file's units.

Example::

    mesh = load_mesh('bags/meshes/tool.stl', scale=0.001)   # a CAD file in millimetres
    mesh.watertight, mesh.faces.shape
"""
import importlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ar_tracking.meshes.cao import MeshFileError

__all__ = ['Mesh', 'MeshFileError', 'LOADERS', 'register_loader', 'load_mesh', 'mesh_from_arrays', 'UNIT_SCALE']

# Length units a scenario or tracker config may name instead of a bare scale factor.
UNIT_SCALE = {'m': 1.0, 'cm': 0.01, 'mm': 0.001, 'in': 0.0254, 'ft': 0.3048}


@dataclass
class Mesh:
    """Vertices (N, 3) in metres in the object's frame, faces (M, 3) vertex indices."""
    vertices: np.ndarray
    faces: np.ndarray
    name: str = 'mesh'
    # Closed and consistently wound outward: back faces can be culled.
    watertight: bool = False
    face_normals: np.ndarray = field(default=None, repr=False)
    warnings: list = field(default_factory=list)

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if self.face_normals is None:
            tri = self.vertices[self.faces]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            norm = np.linalg.norm(n, axis=1, keepdims=True)
            self.face_normals = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): min and max corner."""
        return np.vstack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def extent_m(self) -> float:
        return float(np.linalg.norm(np.ptp(self.vertices, axis=0)))

    def sample_surface(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Points uniformly distributed over the surface, (count, 3)."""
        tri = self.vertices[self.faces]
        areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        picks = rng.choice(len(tri), size=count, p=areas / areas.sum())
        a, b = rng.random((2, count))
        flip = a + b > 1
        a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
        t = tri[picks]
        return t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])


def _load_trimesh(path: Path):
    import trimesh
    try:
        loaded = trimesh.load(str(path), force='mesh', process=True)
    except Exception as exc:  # trimesh raises many types (ValueError, KeyError, struct.error) for broken files
        raise MeshFileError(f'{path}: cannot parse mesh ({type(exc).__name__}: {exc})') from exc
    if not hasattr(loaded, 'faces'):
        raise MeshFileError(f'{path}: contains no triangle mesh')
    return np.asarray(loaded.vertices), np.asarray(loaded.faces)


LOADERS = {
    '.stl': _load_trimesh,
    '.obj': _load_trimesh,
    '.ply': _load_trimesh,
    '.off': _load_trimesh,
    '.dxf': 'ar_tracking.meshes.dxf:load_dxf',
    '.cao': 'ar_tracking.meshes.cao:load_cao',
}


def register_loader(suffix: str, loader) -> None:
    """``loader`` is a callable(path) -> (vertices, faces) or a 'module:function' string."""
    LOADERS[suffix.lower()] = loader


def _resolve(loader):
    if isinstance(loader, str):
        module, func = loader.split(':')
        return getattr(importlib.import_module(module), func)
    return loader


def load_mesh(path, scale: float | str = 1.0, name: str | None = None) -> Mesh:
    """Load and validate a mesh; ``scale`` is a factor to metres or a unit name ('mm')."""
    path = Path(path)
    if isinstance(scale, str):
        if scale not in UNIT_SCALE:
            raise MeshFileError(f'{path}: unknown unit {scale!r}, expected one of {sorted(UNIT_SCALE)}')
        scale = UNIT_SCALE[scale]
    loader = LOADERS.get(path.suffix.lower())
    if loader is None:
        raise MeshFileError(f'{path}: unsupported mesh format {path.suffix!r}, expected one of {sorted(LOADERS)}')
    if not path.is_file():
        raise MeshFileError(f'{path}: mesh file not found')
    vertices, faces = _resolve(loader)(path)
    return mesh_from_arrays(np.asarray(vertices, float) * float(scale), faces, name or path.stem, source=str(path))


def mesh_from_arrays(vertices, faces, name: str = 'mesh', source: str | None = None) -> Mesh:
    """Validate arrays into a Mesh: empty, out-of-range indices, NaN or degenerate-only -> MeshFileError.

    An open (non-watertight) mesh is usable but listed in ``Mesh.warnings``; it is
    rendered two-sided.
    """
    where = source or name
    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    faces = np.asarray(faces).reshape(-1, 3) if np.asarray(faces).size else np.zeros((0, 3), int)
    if len(vertices) == 0 or len(faces) == 0:
        raise MeshFileError(f'{where}: mesh is empty ({len(vertices)} vertices, {len(faces)} faces)')
    if not np.all(np.isfinite(vertices)):
        raise MeshFileError(f'{where}: mesh has NaN or infinite vertex coordinates')
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshFileError(f'{where}: face indices outside 0..{len(vertices) - 1}')
    mesh = Mesh(vertices, faces, name=name)
    degenerate = ~np.any(mesh.face_normals, axis=1)
    if degenerate.all():
        raise MeshFileError(f'{where}: every face is degenerate (zero area)')
    if degenerate.any():
        mesh.warnings.append(f'{int(degenerate.sum())} degenerate faces')
    mesh.watertight = _is_watertight(mesh.faces)
    if not mesh.watertight:
        mesh.warnings.append('not watertight: rendered two-sided')
    return mesh


def _is_watertight(faces: np.ndarray) -> bool:
    """Every directed edge appears once and its reverse once: closed and consistently wound."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = edges[:, 0] * (faces.max() + 1) + edges[:, 1]
    rkey = edges[:, 1] * (faces.max() + 1) + edges[:, 0]
    uniq, counts = np.unique(key, return_counts=True)
    return bool(np.all(counts == 1) and np.all(np.isin(rkey, uniq)))
