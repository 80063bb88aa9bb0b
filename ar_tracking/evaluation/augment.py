"""Virtual occluders rendered over recorded images, so trackers can be tested under occlusion.

The study superimposed a perspective-correct refuelling boom on real images. Here any mesh
can be placed in the camera frame (fixed in the view: the boom, at T_camera_occluder) or in
the mocap frame (fixed in the world: seen through the camera's mocap pose at each frame).
Drawing goes through the simulator's renderer (``ar_tracking.render``): every occluder shares
one z-buffer on the ideal pinhole canvas, faces get the simulator's Lambert shading, and the
layer is resampled through the lens distortion into the camera image. A pixel is the
occluder's where at least half of it is covered (the outline ``render_silhouette`` gives);
every other pixel of the recording is left exactly as it was.

Occluder file (paths relative to it)::

    lighting: {ambient: 0.35, diffuse: 0.65, direction: [0.3, -0.4, -1.0]}   # direction in the camera frame
    supersample: 2                      # 2: outline to ~0.25 px; 1: about 2.5x faster for moving occluders
    camera_pose:                        # needed by occluders in the mocap frame
      topic: /mocap/camera/pose         # the camera body's pose topic (T_mocap_body)
      body_to_camera: {position: [0, 0, 0], rpy_deg: [0, 0, 0]}   # T_body_camera (optical frame)
      max_gap_s: 0.05                   # frames whose mocap samples are further apart are left untouched
      # or, for a static camera (e.g. T_mocap_camera from `calibrate extrinsic`), instead of topic:
      # static: {position: [1.2, -0.1, 0.1], rpy_deg: [5, -3, 40]}
    occluders:
      - {mesh: boom.obj, scale: 1.0, frame: camera, offset_m: [0.0, 0.23, 0.54], rpy_deg: [30, 0, 0],
         color: [0.12, 0.12, 0.14]}     # B, G, R albedo in [0, 1]
      - {shape: {type: box, size_m: [0.2, 0.2, 0.2]}, frame: mocap, pose: {position: [1, 0, 0.5]}}
"""
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.errors import ArTrackingError, read_yaml
from ar_tracking.geometry.transforms import invert_transform, make_transform
from ar_tracking.meshes import LOADERS, Mesh
from ar_tracking.render.canvas import canvas_for
from ar_tracking.render.mesh import rasterize_mesh, shade_faces
# The scenario reader's sections give every error its file and key; occluder files share its pose,
# colour and mesh keys, so they are read with the same pieces.
from ar_tracking.sim.scenario import ScenarioError, _color, _load_mesh_at, _pose, _Section

FRAMES = ('camera', 'mocap')


class AugmentError(ArTrackingError):
    pass


@dataclass
class Occluder:
    mesh: Mesh
    frame: str                 # 'camera': T is T_camera_occluder; 'mocap': T is T_mocap_occluder
    T: np.ndarray
    color: np.ndarray          # BGR albedo in [0, 1]


@dataclass
class OccluderSpec:
    occluders: list
    ambient: float = 0.35
    diffuse: float = 0.65
    light_camera: np.ndarray = None         # unit vector towards the light, camera frame
    camera_pose_topic: str | None = None
    T_body_camera: np.ndarray = None
    max_gap_ns: int = 50_000_000
    T_camera_mocap: np.ndarray | None = None     # a static camera's pose, given instead of a topic
    supersample: int = 2

    @property
    def needs_camera_pose(self) -> bool:
        return any(o.frame == 'mocap' for o in self.occluders)


def load_occluders(path) -> OccluderSpec:
    path = Path(path)
    data = read_yaml(path, AugmentError, 'the occluder file')
    if not isinstance(data, dict):
        # The scenario's section would call it the scenario, and a mesh given for the file is the likely mistake.
        kinds = {type(None): 'an empty document', str: 'plain text', list: 'a list'}
        got = kinds.get(type(data), f'the value {data!r}')
        hint = (f' ({path.suffix} is a mesh: name it in the occluder file, occluders: [{{mesh: {path.name}, ...}}])'
                if path.suffix.lower() in LOADERS else '')
        raise AugmentError(f'{path}: not an occluder file: expected a YAML mapping with occluders (and lighting, '
                           f'camera_pose, supersample), got {got}{hint}')
    try:
        root = _Section(data, '', str(path))
        spec = _parse(root, path.parent)
        root.check_keys()
    except ScenarioError as exc:
        raise AugmentError(str(exc)) from exc
    return spec


def _parse(root: '_Section', base: Path) -> OccluderSpec:
    light = root.section('lighting', default={})
    direction = light.vector('direction', 3, default=[0.3, -0.4, -1.0])
    if np.linalg.norm(direction) < 1e-9:
        light.fail('direction', 'must not be the zero vector')
    spec = OccluderSpec(occluders=[], ambient=light.number('ambient', default=0.35, low=0.0),
                        diffuse=light.number('diffuse', default=0.65, low=0.0),
                        light_camera=direction / np.linalg.norm(direction),
                        supersample=root.number('supersample', default=2, integer=True, low=1, high=4))
    for occ in root.sections('occluders'):
        frame = occ.text('frame', default='camera', choices=FRAMES)
        if frame == 'camera':
            offset = occ.vector('offset_m', 3)
            T = make_transform(occ.rotation(offset), offset)
        else:
            T = _pose(occ, 'pose')
        spec.occluders.append(Occluder(_load_mesh_at(occ, base), frame, T, _color(occ, 'color', [0.15, 0.15, 0.18])))
    if not spec.occluders:
        root.fail('occluders', 'give at least one occluder')
    # Asked either way: a camera pose given for occluders that do not need it is not a misspelt key.
    has_camera_pose = root.has('camera_pose')
    if spec.needs_camera_pose:
        if not has_camera_pose:
            root.fail('camera_pose', 'missing: occluders in the mocap frame need the camera pose topic')
        cam = root.section('camera_pose')
        if cam.has('topic') == cam.has('static'):
            cam.fail('topic', 'give either topic (a moving camera) or static (its T_mocap_camera)')
        if cam.has('static'):
            spec.T_camera_mocap = invert_transform(_pose(cam, 'static'))
            return spec
        spec.camera_pose_topic = cam.text('topic')
        spec.T_body_camera = _pose(cam, 'body_to_camera') if cam.has('body_to_camera') else np.eye(4)
        spec.max_gap_ns = int(cam.number('max_gap_s', default=0.05, positive=True) * 1e9)
    return spec


@dataclass
class OccluderLayer:
    """What the occluders put on one camera image: a mask and the BGR radiance (0..1) under it."""
    mask: np.ndarray           # (H, W) bool
    color: np.ndarray          # (n, 3) float32, BGR, one row per mask pixel in row-major order


def render_occluders(camera: CameraModel, spec: OccluderSpec,
                     T_camera_mocap: np.ndarray | None = None) -> OccluderLayer:
    """The occluder layer for one frame; ``T_camera_mocap`` places the mocap-frame occluders.

    ``spec.supersample`` 2 (as ``render_silhouette``) puts the outline within ~0.25 px and gives
    edge pixels the mean colour of their covered part.
    """
    canvas = canvas_for(camera, spec.supersample)
    placed = []
    for occ in spec.occluders:
        if occ.frame == 'mocap':
            if T_camera_mocap is None:
                raise AugmentError('an occluder in the mocap frame needs the camera pose (T_camera_mocap)')
            placed.append((occ, T_camera_mocap @ occ.T))
        else:
            placed.append((occ, occ.T))
    depth = face = None
    offsets, offset = [], 0
    for occ, T in placed:
        depth, face = rasterize_mesh(canvas, T, occ.mesh, depth, face, face_offset=offset)
        offsets.append(offset)
        offset += len(occ.mesh.faces)
    radiance = np.zeros((canvas.height, canvas.width, 3), np.float32)
    coverage = np.zeros((canvas.height, canvas.width), np.float32)
    rows, cols = np.nonzero(face >= 0)
    faces = face[rows, cols]
    owner = np.searchsorted(offsets, faces, side='right') - 1
    for k, (occ, T) in enumerate(placed):
        sel = owner == k
        if sel.any():
            shade = shade_faces(occ.mesh, T, faces[sel] - offsets[k], spec.light_camera, spec.ambient, spec.diffuse)
            radiance[rows[sel], cols[sel]] = occ.color * shade[:, None]
    coverage[rows, cols] = 1.0
    # Linear resampling of coverage and premultiplied radiance: the outline lands where the
    # pinhole one lies, to sub-pixel, and edge pixels take the colour of the covered part only.
    coverage = canvas.to_camera(coverage)
    radiance = canvas.to_camera(radiance)
    mask = coverage >= 0.5
    color = radiance[mask] / coverage[mask][:, None]
    return OccluderLayer(mask, np.clip(color, 0.0, 1.0))


# Channel order of each 8-bit encoding the augmenter writes back, from BGR.
_CHANNELS = {'bgr8': [0, 1, 2], 'rgb8': [2, 1, 0], 'bgra8': [0, 1, 2], 'rgba8': [2, 1, 0]}


def composite(image: np.ndarray, encoding: str, layer: OccluderLayer) -> np.ndarray:
    """A copy of ``image`` (in ``encoding``'s channel order) with the occluder pixels drawn in."""
    if image.shape[:2] != layer.mask.shape:
        raise AugmentError(f'image is {image.shape[1]}x{image.shape[0]} but the camera model is '
                           f'{layer.mask.shape[1]}x{layer.mask.shape[0]}')
    out = np.array(image, copy=True)
    if not layer.mask.any():
        return out
    value = np.round(layer.color * 255.0).astype(np.uint8)
    if encoding == 'mono8':
        out[layer.mask] = cv2.cvtColor(value[None], cv2.COLOR_BGR2GRAY)[0]
    elif encoding in _CHANNELS:
        out[layer.mask, :3] = value[:, _CHANNELS[encoding]]
    else:
        raise AugmentError(f'cannot draw into {encoding} images (bgr8, rgb8, bgra8, rgba8, mono8)')
    return out
