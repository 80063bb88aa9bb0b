"""DiagnosticArray from plain (name, level, message, values) records."""
from dataclasses import dataclass, field

from msg_adapters.errors import reads
from msg_adapters.factory import RCLPY
from msg_adapters.time import make_header

LEVELS = {'OK': 0, 'WARN': 1, 'ERROR': 2, 'STALE': 3}


@dataclass
class DiagnosticRecord:
    name: str
    hardware_id: str = ''
    level: str = 'OK'
    message: str = ''
    values: dict = field(default_factory=dict)


def diagnostics_to_msg(records, stamp_ns: int, factory=RCLPY):
    statuses = []
    for r in records:
        values = [factory.new('diagnostic_msgs/msg/KeyValue', key=str(k), value=str(v)) for k, v in r.values.items()]
        statuses.append(factory.new(
            'diagnostic_msgs/msg/DiagnosticStatus', level=bytes([LEVELS[r.level]]), name=r.name,
            message=r.message, hardware_id=r.hardware_id, values=values))
    return factory.new('diagnostic_msgs/msg/DiagnosticArray', header=make_header(stamp_ns, '', factory),
                       status=statuses)


@reads('diagnostic_msgs/msg/DiagnosticArray')
def msg_to_diagnostics(msg) -> list:
    names = {v: k for k, v in LEVELS.items()}
    out = []
    for s in msg.status:
        level = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
        out.append(DiagnosticRecord(name=s.name, hardware_id=s.hardware_id, level=names.get(level, 'ERROR'),
                                    message=s.message, values={kv.key: kv.value for kv in s.values}))
    return out
