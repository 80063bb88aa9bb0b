"""Object models: a triangulated CAD mesh or a planar template, reduced to what an edge tracker needs.

A model holds its triangles (for visibility) and its *trackable edges*: 3D segments in
the model file's own frame, scaled to metres, each with the one or two faces that meet
there. A crease (sharper than ``crease_deg``) or boundary edge shows whenever a side of
it faces the camera; a smooth-surface edge only where it becomes the silhouette, which
``edges.sample_visible`` decides per pose. A planar template's edges are its image's own
strong gradients, laid on the plane at the template's physical size.
"""
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.errors import ArTrackingError
from ar_tracking.geometry.transforms import make_transform, rotvec_to_matrix
from ar_tracking.meshes import LOADERS, UNIT_SCALE, MeshFileError, load_mesh
from ar_tracking.render.mesh import plane_offsets
from ar_tracking.render.visibility import edge_table

IMAGE_FORMATS = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.pgm')
# A model smaller or larger than this (metres) was almost surely given the wrong unit.
PLAUSIBLE_SIZE_M = (0.005, 20.0)


class ModelError(ArTrackingError):
    """A model file that cannot be tracked, naming the file and the reason."""


@dataclass
class ObjectModel:
    name: str
    path: str
    vertices: np.ndarray            # (V, 3) metres, model frame
    faces: np.ndarray               # (F, 3)
    edge_points: np.ndarray         # (E, 2, 3) trackable segments, metres
    edge_faces: np.ndarray          # (E, 2) adjacent faces, -1 where none
    edge_is_crease: np.ndarray      # (E,) sharp or boundary: shows whenever a side faces the camera
    reference_point: np.ndarray     # (3,) metres, model frame (default: centre of gravity)
    planar: bool = False
    # Convex (or planar): face orientation alone decides which edges show; otherwise a depth test does.
    convex: bool = True
    size_m: float = 0.0             # bounding-box diagonal
    face_normals: np.ndarray = field(default=None)
    # Metres per coordinate unit of the file (unit times scale): what a viewer loading the file needs.
    file_scale_m: float = 1.0
    face_offsets: np.ndarray = field(init=False)   # (F,) n . p of each face's plane (render.mesh.facing_camera)

    def __post_init__(self):
        if self.face_normals is None:
            a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
            n = np.cross(b - a, c - a)
            self.face_normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-18)
        self.face_offsets = plane_offsets(self.vertices, self.faces, self.face_normals)
        self.size_m = float(np.linalg.norm(np.ptp(self.vertices, axis=0)))

    def turned_about_reference(self, T_camera_model: np.ndarray, rotvec_camera) -> np.ndarray:
        """T_camera_model turned by a rotation vector given in camera axes, about the model's reference point
        (which stays where it was in the camera frame)."""
        ref = T_camera_model[:3, :3] @ self.reference_point + T_camera_model[:3, 3]
        R = rotvec_to_matrix(rotvec_camera) @ T_camera_model[:3, :3]
        return make_transform(R, ref - R @ self.reference_point)

    @property
    def T_reference_model(self) -> np.ndarray:
        """The model file's frame in the reference-point frame (same axes, origin at the reference point)."""
        T = np.eye(4)
        T[:3, 3] = -self.reference_point
        return T


def load_object_model(path, *, units: str | None, scale: float = 1.0, name: str | None = None,
                      reference_point=None, crease_deg: float = 30.0, require_closed: bool = True) -> ObjectModel:
    """Load a CAD mesh (STL, OBJ, PLY, OFF, DXF, ViSP .cao) as a trackable model.

    ``units`` is the unit of the file's coordinates ('m', 'mm', ...): required, because a
    unit-less number is the commonest way to be off by 1000. ``reference_point`` (metres,
    model frame) defaults to the centre of gravity of the solid, which needs a closed,
    consistently wound mesh; ``require_closed=False`` accepts an open mesh when a reference
    point is given.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise ModelError(f'{path}: model file not found')
    if path.suffix.lower() not in LOADERS:
        raise ModelError(f'{path}: unknown model format {path.suffix!r} (known: {", ".join(sorted(LOADERS))})')
    if not units:
        raise ModelError(f'{path}: the unit of the model is not given (units must be one of {sorted(UNIT_SCALE)})')
    if units not in UNIT_SCALE:
        raise ModelError(f'{path}: unknown unit {units!r} (units must be one of {sorted(UNIT_SCALE)})')
    try:
        loaded = load_mesh(path, scale=UNIT_SCALE[units] * float(scale))
    except MeshFileError as exc:
        raise ModelError(str(exc)) from exc
    mesh = trimesh.Trimesh(loaded.vertices, loaded.faces, process=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise ModelError(f'{path}: the mesh has only degenerate triangles')
    extent = float(np.linalg.norm(mesh.extents))
    if not PLAUSIBLE_SIZE_M[0] <= extent <= PLAUSIBLE_SIZE_M[1]:
        raise ModelError(f'{path}: the model is {extent:g} m across with units={units!r} and scale={scale:g}: '
                         'wrong unit?')
    closed = bool(mesh.is_watertight and mesh.is_winding_consistent)
    if not closed and (reference_point is None or require_closed):
        raise ModelError(f'{path}: the mesh is not a closed solid (non-manifold, open or inconsistently wound)'
                         + ('' if reference_point is not None else ', so it has no centre of gravity'))
    if closed and mesh.volume < 0:
        mesh.invert()
    if reference_point is None:
        reference_point = mesh.center_mass
    edge_points, edge_faces, edge_is_crease = _trackable_edges(mesh, crease_deg)
    return ObjectModel(name=name or path.stem, path=str(path), vertices=np.asarray(mesh.vertices, float),
                       faces=np.asarray(mesh.faces, np.int64), edge_points=edge_points, edge_faces=edge_faces,
                       edge_is_crease=edge_is_crease,
                       reference_point=np.asarray(reference_point, float).reshape(3),
                       convex=_is_convex(mesh), face_normals=np.asarray(mesh.face_normals, float),
                       file_scale_m=UNIT_SCALE[units] * float(scale))


def _is_convex(mesh) -> bool:
    """Whether the solid fills its convex hull.

    trimesh's ``is_convex`` only checks that every edge folds outwards, which a handle, shaft
    and head concatenated as three convex bodies also pass; their edges hide each other, so
    such a model needs the depth test.
    """
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.is_convex):
        return False
    hull = mesh.convex_hull.volume
    return bool(abs(hull - mesh.volume) <= 1e-3 * hull)


def _trackable_edges(mesh, crease_deg: float):
    """Segments (E, 2, 3), adjacent faces (E, 2) with -1 for none, and which are creases (E,)."""
    edges, edge_faces, crease, _ = edge_table(np.asarray(mesh.faces, np.int64), np.asarray(mesh.face_normals, float),
                                              crease_deg)
    return np.asarray(mesh.vertices, float)[edges], edge_faces, crease


# A template's image axes (x along the columns, y down the rows, z into the page) to its model frame.
_IMAGE_TO_MODEL = np.array([1.0, -1.0, -1.0])


def load_planar_template(path, *, width_m: float, name: str | None = None, min_gradient: float = 20.0,
                         max_points: int = 2000) -> ObjectModel:
    """A flat printed pattern: its image and physical width (metres).

    Model frame, as a marker's and the simulator's ``type: template``: origin at the image centre,
    x along the columns, y up the image (against the rows), z out of the printed face. The
    trackable edges are the image's strongest gradient points (grey levels per pixel) and the
    pattern's outline, each a short segment along its edge.
    """
    path = Path(path)
    if path.suffix.lower() not in IMAGE_FORMATS:
        raise ModelError(f'{path}: unknown template image format {path.suffix!r}')
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ModelError(f'{path}: cannot read template image')
    if not width_m > 0:
        raise ModelError(f'{path}: template width_m must be positive, got {width_m}')
    h, w = image.shape
    m_per_px = width_m / w
    smooth = cv2.GaussianBlur(image.astype(np.float32), (0, 0), 1.0)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    mag = np.hypot(gx, gy)
    # Non-maximum suppression across the edge keeps one point per edge line.
    dx = np.rint(gx / np.maximum(mag, 1e-6)).astype(int)
    dy = np.rint(gy / np.maximum(mag, 1e-6)).astype(int)
    yy, xx = np.mgrid[2:h - 2, 2:w - 2]
    m = mag[2:-2, 2:-2]
    ahead = mag[yy + dy[2:-2, 2:-2], xx + dx[2:-2, 2:-2]]
    behind = mag[yy - dy[2:-2, 2:-2], xx - dx[2:-2, 2:-2]]
    ys, xs = np.nonzero((m >= min_gradient) & (m >= ahead) & (m > behind))
    ys, xs = ys + 2, xs + 2
    if len(xs) < 20:
        raise ModelError(f'{path}: the template has too few edges ({len(xs)} strong gradient points) to track')
    keep = np.random.default_rng(0).permutation(len(xs))[:max_points]
    ys, xs = ys[keep], xs[keep]
    centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    p = (np.stack([xs, ys], 1) - centre) * m_per_px
    tangent = np.stack([-gy[ys, xs], gx[ys, xs]], 1) / mag[ys, xs, None]
    hw, hh = w * m_per_px / 2, h * m_per_px / 2
    # The pattern's outline against whatever is behind it is an edge of the object too.
    outline, outline_tangent = [], []
    for (x0, y0), (x1, y1) in [((-hw, -hh), (hw, -hh)), ((hw, -hh), (hw, hh)), ((hw, hh), (-hw, hh)),
                               ((-hw, hh), (-hw, -hh))]:
        n = max(2, int(np.hypot(x1 - x0, y1 - y0) / (2 * m_per_px)))
        f = (np.arange(n) + 0.5) / n
        outline.append(np.column_stack([x0 + f * (x1 - x0), y0 + f * (y1 - y0)]))
        outline_tangent.append(np.tile(np.array([x1 - x0, y1 - y0]) / np.hypot(x1 - x0, y1 - y0), (n, 1)))
    p = np.vstack([p] + outline)
    tangent = np.vstack([tangent] + outline_tangent)
    half = 0.5 * m_per_px
    a = np.column_stack([p - tangent * half, np.zeros(len(p))])
    b = np.column_stack([p + tangent * half, np.zeros(len(p))])
    vertices = np.array([[-hw, -hh, 0], [hw, -hh, 0], [hw, hh, 0], [-hw, hh, 0]], float)
    # Built in image axes (y down the rows), wound so that the printed side faces -z there; turned half
    # about x into the model frame, where it faces +z.
    faces = np.array([[0, 2, 1], [0, 3, 2]])
    return ObjectModel(name=name or path.stem, path=str(path), vertices=vertices * _IMAGE_TO_MODEL, faces=faces,
                       edge_points=np.stack([a, b], 1) * _IMAGE_TO_MODEL,
                       edge_faces=np.column_stack([np.zeros(len(a), np.int64), np.full(len(a), -1)]),
                       edge_is_crease=np.ones(len(a), bool), reference_point=np.zeros(3), planar=True)


def load_model(path, *, units: str | None = None, scale: float = 1.0, name: str | None = None,
               template_width_m: float = 0.0, reference_point=None) -> ObjectModel:
    """A CAD mesh, or a planar template when ``path`` is an image (then ``template_width_m`` is its width)."""
    path = Path(path)
    if path.suffix.lower() in IMAGE_FORMATS:
        if not template_width_m > 0:
            raise ModelError(f'{path}: a planar template needs its physical width (template_width_m > 0)')
        return load_planar_template(path, width_m=template_width_m, name=name)
    return load_object_model(path, units=units, scale=scale, name=name, reference_point=reference_point)
