"""Typestores for deserializing: a distro's standard types plus the definitions a bag embeds."""
from functools import lru_cache

from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ar_tracking.bag.errors import BagError

_IDL_SEPARATOR = '=' * 80 + '\n'


def _rename(tree, old: str, new: str):
    if isinstance(tree, str):
        return new + tree[len(old):] if tree.startswith(old) else tree
    if isinstance(tree, (tuple, list)):
        return type(tree)(_rename(x, old, new) for x in tree)
    return tree


def _service_event_types(msgtype: str, text: str) -> dict:
    """Types of a service event topic from the .srv text rosbag2 stores for it.

    rosidl defines ``pkg/srv/Name_Event`` as ServiceEventInfo + at most one request + at most
    one response; rosbags' .msg parser knows no ``srv`` types, so they are parsed under
    ``msg`` names and renamed.
    """
    package, _, event = msgtype.split('/')
    service = event[:-len('_Event')]
    request, response = text.split('\n---\n', 1) if '\n---\n' in text else text.split('---\n', 1)
    staged = f'{package}_srv/msg/'
    types = get_types_from_msg(request, f'{staged}{service}_Request')
    types.update(get_types_from_msg(response, f'{staged}{service}_Response'))
    types.update(get_types_from_msg(
        f'service_msgs/msg/ServiceEventInfo info\n{staged}{service}_Request[<=1] request\n'
        f'{staged}{service}_Response[<=1] response\n', f'{staged}{event}'))
    return {_rename(name, staged, f'{package}/srv/'): _rename(fields, staged, f'{package}/srv/')
            for name, fields in types.items()}


def _embedded_types(connection: Connection) -> dict:
    definition = connection.msgdef
    if definition.format == MessageDefinitionFormat.MSG:
        if connection.msgtype.split('/')[1:2] == ['srv'] and connection.msgtype.endswith('_Event'):
            return _service_event_types(connection.msgtype, definition.data)
        return get_types_from_msg(definition.data, connection.msgtype)
    if definition.data.startswith(f'{_IDL_SEPARATOR}IDL: '):
        types = {}
        for part in definition.data.split(_IDL_SEPARATOR)[1:]:
            types.update(get_types_from_idl(part.split('\n', 1)[1]))
        return types
    return get_types_from_idl(definition.data)


@lru_cache(maxsize=None)
def distro_typestore(store: Stores) -> Typestore:
    # Shared by every bag that needs no types of its own: a typestore compiles a type's
    # deserializer on first use (~0.2 s for sensor_msgs/Image), once per process this way.
    return get_typestore(store)


def bag_typestore(store: Stores, connections: list[Connection], path) -> Typestore:
    """``store``'s types plus every type the bag defines that ``store`` lacks.

    The distro's own definitions win where both exist, so a bag's embedded copy of a
    standard type cannot shadow the one rclpy and msg_adapters agree on.
    """
    typestore = distro_typestore(store)
    missing = {}
    for connection in connections:
        if connection.msgdef.format == MessageDefinitionFormat.NONE or connection.msgtype in typestore.fielddefs:
            continue
        try:
            types = _embedded_types(connection)
        except Exception as exc:  # rosbags raises several parser error types
            reason = ' '.join(str(exc).split())[:200] or type(exc).__name__
            raise BagError(f'{path}: topic {connection.topic}: cannot parse the embedded definition of '
                           f'{connection.msgtype}: {reason}') from exc
        missing.update({name: fields for name, fields in types.items() if name not in typestore.fielddefs})
    if missing:
        typestore = get_typestore(store)
        typestore.register(missing)
    return typestore
