"""Build messages by type name, as rclpy classes (default) or rosbags dataclasses.

Adapters hand a factory plain values (numpy arrays, bytes, ints); each factory coerces
them to what its message classes store, so one adapter writes both kinds:

- rclpy stores ``sequence<T>`` as ``array.array``; its constructor copies whatever it is
  given once more, and with ROS_PYTHON_CHECK_FIELDS=1 tests every element in Python. Numpy
  and bytes values become an ``array.array`` with one memcpy, set after construction (the
  setter keeps an array.array as is). ``octet`` fields take an int and become 1-byte ``bytes``.
- rosbags dataclasses need every field, primitive arrays and sequences as numpy arrays,
  and ``byte`` as int; missing fields get their zero value from the typestore's field
  definitions, nested messages included.
"""
import array
import importlib
from functools import lru_cache

import numpy as np

# rosidl primitive names (rclpy's _fields_and_field_types and rosbags' fielddefs) -> numpy dtype.
DTYPES = {
    'bool': np.bool_, 'boolean': np.bool_, 'byte': np.uint8, 'octet': np.uint8, 'char': np.uint8,
    'int8': np.int8, 'uint8': np.uint8, 'int16': np.int16, 'uint16': np.uint16,
    'int32': np.int32, 'uint32': np.uint32, 'int64': np.int64, 'uint64': np.uint64,
    'float32': np.float32, 'float': np.float32, 'float64': np.float64, 'double': np.float64,
}
# array.array type codes rclpy uses for sequence<T>.
TYPECODES = {
    'int8': 'b', 'uint8': 'B', 'int16': 'h', 'uint16': 'H', 'int32': 'i', 'uint32': 'I',
    'int64': 'q', 'uint64': 'Q', 'float': 'f', 'double': 'd',
}


def typename_of(msg) -> str:
    """'sensor_msgs/msg/Image' for an rclpy or a rosbags message object."""
    name = getattr(msg, '__msgtype__', None)
    if name:
        return name
    module = type(msg).__module__.split('.')
    if len(module) < 2:
        return type(msg).__name__  # not a message at all
    return f'{module[0]}/{module[1]}/{type(msg).__name__}'


@lru_cache(maxsize=None)
def rclpy_class(typename: str):
    """'sensor_msgs/msg/Image' -> the rclpy message class."""
    package, kind, name = typename.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _to_array_array(value, typecode: str, dtype) -> array.array:
    out = array.array(typecode)
    if isinstance(value, (bytes, bytearray, memoryview)) and typecode == 'B':
        out.frombytes(value)
    else:
        out.frombytes(np.ascontiguousarray(value, dtype=dtype).reshape(-1).view(np.uint8))
    return out


class RclpyFactory:
    """Messages as rclpy classes: what nodes publish and rclpy.serialization writes."""

    def new(self, typename: str, **fields):
        cls = rclpy_class(typename)
        types = cls._fields_and_field_types
        # Set after construction: the constructor copies a sequence again with array.array(...).
        sequences = {}
        for name, value in list(fields.items()):
            kind = types.get(name)
            if kind is None:
                continue  # the class itself reports the unknown field
            if kind.startswith('sequence<') and not isinstance(value, (list, tuple)):
                element = kind[len('sequence<'):].split(',')[0].rstrip('>')
                if element in TYPECODES:
                    del fields[name]
                    sequences[name] = value if isinstance(value, array.array) else \
                        _to_array_array(value, TYPECODES[element], DTYPES[element])
            elif kind == 'octet' and isinstance(value, (int, np.integer)):
                fields[name] = bytes([int(value)])
        msg = cls(**fields)
        for name, value in sequences.items():
            setattr(msg, name, value)
        return msg


class RosbagsFactory:
    """Messages as rosbags dataclasses of a typestore (default: ROS 2 Jazzy), e.g. for
    writing bags or comparing with what rosbags deserializes."""

    def __init__(self, typestore=None):
        if typestore is None:
            from rosbags.typesys import Stores, get_typestore
            typestore = get_typestore(Stores.ROS2_JAZZY)
        self.typestore = typestore

    def new(self, typename: str, **fields):
        try:
            cls = self.typestore.types[typename]
            _, fielddefs = self.typestore.fielddefs[typename]
        except KeyError:
            raise KeyError(f'message type {typename!r} is not in the rosbags typestore') from None
        values = {}
        for name, (nodetype, detail) in fielddefs:
            if name in fields:
                values[name] = self._coerce(nodetype, detail, fields.pop(name))
            else:
                values[name] = self._default(nodetype, detail)
        if fields:
            raise TypeError(f'{typename} has no field(s) {sorted(fields)}')
        return cls(**values)

    @staticmethod
    def _primitive(detail):
        """(Nodetype.BASE, (name, bound)) detail -> numpy dtype, or None for strings."""
        return DTYPES.get(detail[0])

    def _coerce(self, nodetype, detail, value):
        kind = nodetype.name
        if kind == 'BASE':
            if detail[0] in ('byte', 'octet', 'char') and isinstance(value, (bytes, bytearray)):
                return value[0]
            return value
        if kind in ('ARRAY', 'SEQUENCE'):
            sub_type, sub_detail = detail[0]
            if sub_type.name == 'BASE' and self._primitive(sub_detail) is not None:
                if isinstance(value, (bytes, bytearray, memoryview, array.array)):
                    return np.frombuffer(value, dtype=self._primitive(sub_detail)).copy()
                return np.asarray(value, dtype=self._primitive(sub_detail)).reshape(-1)
            return list(value)
        return value

    def _default(self, nodetype, detail):
        kind = nodetype.name
        if kind == 'BASE':
            dtype = self._primitive(detail)
            if dtype is None:
                return ''
            return False if dtype is np.bool_ else (0.0 if np.issubdtype(dtype, np.floating) else 0)
        if kind == 'NAME':
            return self.new(detail)
        sub_type, sub_detail = detail[0]
        length = detail[1] if kind == 'ARRAY' else 0
        if sub_type.name == 'BASE':
            dtype = self._primitive(sub_detail)
            return np.zeros(length, dtype=dtype) if dtype is not None else [''] * length
        return [self._default(sub_type, sub_detail) for _ in range(length)]


RCLPY = RclpyFactory()
