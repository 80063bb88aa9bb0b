"""Tracked targets <-> visualization_msgs/MarkerArray (what RViz shows and the overlay reads back).

Every array opens with a DELETEALL marker stamped with the frame: the array is the complete
set for that frame (RViz drops what an earlier frame showed), and a frame where nothing was
seen still says which frame it speaks for.

Per target: a flat CUBE (size_m x size_m x 2 mm) at the target's pose in namespace
``<name>`` with id ``target_id``, coloured by tracking state, and a TEXT_VIEW_FACING
label "<name> <score>" in namespace ``<name>/label``. A target without a pose deletes
both markers (the DELETE cube keeps the colour of its state, searching or lost). A target
whose ``extra`` names a ``mesh_resource`` (a file:// URI, with ``T_target_model`` and
optionally ``mesh_scale``) also gets a MESH_RESOURCE marker in
``<name>/mesh`` at the model file's own frame, so RViz and the overlay show the CAD model.
Reading back gives name, id, pose, size, score (3 decimals), state and those mesh extras;
covariance and corners do not travel in a MarkerArray.
"""
import math

import numpy as np

from ar_tracking.targets import TRACKING_STATES, TrackedTarget
from msg_adapters.errors import MessageError, reads
from msg_adapters.factory import RCLPY
from msg_adapters.pose import matrix_to_pose_msg, pose_msg_to_matrix
from msg_adapters.time import make_header, ns_to_duration, stamp_to_ns

CUBE, TEXT_VIEW_FACING, MESH_RESOURCE = 1, 9, 10
ADD, DELETE, DELETEALL = 0, 2, 3
LABEL_SUFFIX = '/label'
MESH_SUFFIX = '/mesh'
THICKNESS_M = 0.002
MIN_LABEL_HEIGHT_M = 0.02
# RGBA per tracking state; reading back picks the nearest.
STATE_COLORS = {'tracking': (0.1, 0.9, 0.1, 0.8), 'searching': (1.0, 0.8, 0.0, 0.8), 'lost': (0.9, 0.1, 0.1, 0.8)}


def _marker(factory, header, ns, marker_id, marker_type, action, **fields):
    return factory.new('visualization_msgs/msg/Marker', header=header, ns=ns, id=int(marker_id), type=marker_type,
                       action=action, **fields)


def targets_to_marker_array(targets: list[TrackedTarget], stamp_ns: int, frame_id: str, factory=RCLPY,
                            lifetime_ns: int = 0):
    """``lifetime_ns`` > 0 lets RViz drop markers of a tracker that stopped publishing."""
    # One header, one lifetime and one pose per target shared by its markers: a tracker writes
    # this array every frame, and each message built costs microseconds in Python.
    header = make_header(stamp_ns, frame_id, factory)
    lifetime = ns_to_duration(lifetime_ns, factory)
    markers = [_marker(factory, header, '', 0, CUBE, DELETEALL)]
    for target in targets:
        label_ns = target.name + LABEL_SUFFIX
        mesh_resource = target.extra.get('mesh_resource')
        r, g, b, a = STATE_COLORS[target.state]
        color = factory.new('std_msgs/msg/ColorRGBA', r=r, g=g, b=b, a=a)
        if target.T_camera_target is None:
            # The colour keeps the state (searching / lost) of a target without a pose.
            markers += [_marker(factory, header, target.name, target.target_id, CUBE, DELETE, color=color),
                        _marker(factory, header, label_ns, target.target_id, TEXT_VIEW_FACING, DELETE)]
            if mesh_resource:
                markers.append(_marker(factory, header, target.name + MESH_SUFFIX, target.target_id,
                                       MESH_RESOURCE, DELETE))
            continue
        what = f'cannot write MarkerArray: target {target.name!r}'
        if not (math.isfinite(target.size_m) and target.size_m >= 0):
            raise MessageError(f'{what}: size_m {target.size_m} is not a finite size')
        pose = matrix_to_pose_msg(target.T_camera_target, factory, what)
        size = float(target.size_m)
        markers.append(_marker(
            factory, header, target.name, target.target_id, CUBE, ADD, pose=pose, color=color, lifetime=lifetime,
            scale=factory.new('geometry_msgs/msg/Vector3', x=size, y=size, z=THICKNESS_M)))
        label_height = max(0.5 * size, MIN_LABEL_HEIGHT_M)
        markers.append(_marker(
            factory, header, label_ns, target.target_id, TEXT_VIEW_FACING, ADD, pose=pose, color=color,
            lifetime=lifetime, scale=factory.new('geometry_msgs/msg/Vector3', x=0.0, y=0.0, z=label_height),
            text=f'{target.name} {target.score:.3f}'))
        if mesh_resource:
            T_target_model = np.asarray(target.extra.get('T_target_model', np.eye(4)), dtype=float)
            scale = float(target.extra.get('mesh_scale', 1.0))
            markers.append(_marker(
                factory, header, target.name + MESH_SUFFIX, target.target_id, MESH_RESOURCE, ADD,
                pose=matrix_to_pose_msg(target.T_camera_target @ T_target_model, factory, what), color=color,
                lifetime=lifetime, scale=factory.new('geometry_msgs/msg/Vector3', x=scale, y=scale, z=scale),
                mesh_resource=str(mesh_resource)))
    return factory.new('visualization_msgs/msg/MarkerArray', markers=markers)


@reads('visualization_msgs/msg/MarkerArray')
def marker_array_stamp_ns(msg) -> int | None:
    """The frame a MarkerArray speaks for (its first marker's stamp), None when it is empty."""
    return stamp_to_ns(msg.markers[0].header.stamp) if len(msg.markers) else None


def _state_of(color, default: str = 'tracking') -> str:
    rgba = np.array([color.r, color.g, color.b, color.a], dtype=float)
    if not rgba.any():
        return default  # no colour: a writer that did not say
    return min(TRACKING_STATES, key=lambda s: float(np.sum((rgba - STATE_COLORS[s]) ** 2)))


@reads('visualization_msgs/msg/MarkerArray')
def marker_array_to_targets(msg) -> list[TrackedTarget]:
    """The targets a MarkerArray written by targets_to_marker_array describes, in its order."""
    scores, meshes = {}, {}
    for m in msg.markers:
        if int(m.type) == MESH_RESOURCE and m.ns.endswith(MESH_SUFFIX) and int(m.action) == ADD:
            meshes[(m.ns[:-len(MESH_SUFFIX)], int(m.id))] = (
                str(m.mesh_resource), pose_msg_to_matrix(m.pose, f'MarkerArray: mesh {m.ns!r} id {m.id}'),
                float(m.scale.x))
        if int(m.type) == TEXT_VIEW_FACING and m.ns.endswith(LABEL_SUFFIX) and int(m.action) == ADD:
            score = str(m.text).rpartition(' ')[2]
            try:
                scores[(m.ns[:-len(LABEL_SUFFIX)], int(m.id))] = float(score)
            except ValueError:
                raise MessageError(f'MarkerArray: label {m.ns!r} id {m.id} text {m.text!r} does not end in a score') \
                    from None
    targets = []
    for m in msg.markers:
        if int(m.type) != CUBE or int(m.action) == DELETEALL:
            continue
        name, target_id = str(m.ns), int(m.id)
        stamp_ns = stamp_to_ns(m.header.stamp)
        if int(m.action) == DELETE:
            targets.append(TrackedTarget(name=name, stamp_ns=stamp_ns, T_camera_target=None, target_id=target_id,
                                         state=_state_of(m.color, 'lost'), score=0.0))
            continue
        T = pose_msg_to_matrix(m.pose, f'MarkerArray: marker {name!r} id {target_id}')
        extra = {}
        if (name, target_id) in meshes:
            uri, T_camera_model, scale = meshes[(name, target_id)]
            extra = {'mesh_resource': uri, 'T_target_model': np.linalg.inv(T) @ T_camera_model, 'mesh_scale': scale}
        targets.append(TrackedTarget(name=name, stamp_ns=stamp_ns, T_camera_target=T, target_id=target_id,
                                     size_m=float(m.scale.x), score=scores.get((name, target_id), 1.0),
                                     state=_state_of(m.color), extra=extra))
    return targets
