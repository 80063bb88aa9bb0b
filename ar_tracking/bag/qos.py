"""Offered QoS profiles as rosbag2 stores them (rosbags ``Qos``), to and from plain dicts.

Plain dicts are what ``bag info --json`` prints and what QoS override files hold; the
field names and lowercase enum names are those of rosbag2's metadata version 9.
"""
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from ar_tracking.bag.errors import BagError

_ENUMS = {
    'history': QosHistory,
    'reliability': QosReliability,
    'durability': QosDurability,
    'liveliness': QosLiveliness,
}
_TIMES = ('deadline', 'lifespan', 'liveliness_lease_duration')

# What rclpy's default publisher offers: reliable, volatile, keep last 10.
DEFAULT_QOS = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                  QosTime(0, 0), QosTime(0, 0), QosLiveliness.SYSTEM_DEFAULT, QosTime(0, 0), False)


def qos_to_dict(qos: Qos) -> dict:
    document = {name: getattr(qos, name).name.lower() for name in _ENUMS}
    document['depth'] = int(qos.depth)
    document.update({name: {'sec': getattr(qos, name).sec, 'nsec': getattr(qos, name).nsec} for name in _TIMES})
    document['avoid_ros_namespace_conventions'] = bool(qos.avoid_ros_namespace_conventions)
    return document


def qos_from_dict(document: dict, base: Qos = DEFAULT_QOS, where: str = 'QoS') -> Qos:
    """``base`` with the fields ``document`` names replaced (names as in ``qos_to_dict``)."""
    if not isinstance(document, dict):
        raise BagError(f'{where}: expected a mapping of QoS fields, got {type(document).__name__}')
    fields = base._asdict()
    for name, value in document.items():
        if name in _ENUMS:
            try:
                fields[name] = _ENUMS[name][str(value).upper()]
            except KeyError:
                choices = ', '.join(m.name.lower() for m in _ENUMS[name])
                raise BagError(f'{where}: {name} {value!r} is not one of {choices}') from None
        elif name == 'depth':
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise BagError(f'{where}: depth must be a non-negative integer, got {value!r}')
            fields[name] = value
        elif name in _TIMES:
            try:
                fields[name] = QosTime(int(value['sec']), int(value['nsec']))
            except (TypeError, KeyError, ValueError):
                raise BagError(f'{where}: {name} must be {{sec: S, nsec: N}}, got {value!r}') from None
        elif name == 'avoid_ros_namespace_conventions':
            fields[name] = bool(value)
        else:
            raise BagError(f'{where}: unknown QoS field {name!r}')
    return Qos(**fields)


def common_qos(profiles: list[Qos]) -> Qos:
    """One profile to publish or subscribe with, given the profiles the publishers offered.

    As rosbag2 does: reliable / transient-local only when every publisher offered it
    (a reliable subscriber does not match a best-effort publisher); depth from the
    first profile that states one, else rclpy's default.
    """
    if not profiles:
        return DEFAULT_QOS
    reliable = all(p.reliability == QosReliability.RELIABLE for p in profiles)
    transient = all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)
    depth = next((p.depth for p in profiles if p.depth > 0 and p.history == QosHistory.KEEP_LAST), DEFAULT_QOS.depth)
    return DEFAULT_QOS._replace(
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient else QosDurability.VOLATILE)
