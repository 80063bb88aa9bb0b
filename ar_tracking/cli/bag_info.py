"""`ar-tracking bag info BAG [--verify] [--json]`: what a bag holds, as stored and (with --verify) as read."""
import sys
from datetime import datetime, timezone

from tqdm import tqdm

from ar_tracking.bag import open_bag, qos_to_dict
from ar_tracking.cli.main import print_json


def add_arguments(parser) -> None:
    parser.add_argument('bag', help='rosbag2 folder, single .db3/.mcap file, or ROS 1 .bag')
    parser.add_argument('--verify', action='store_true',
                        help='read and deserialize every message and report the count read per topic')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def describe(reader, read_counts: dict | None) -> dict:
    return {
        'path': str(reader.path),
        'storage': reader.storage,
        'serialization': reader.serialization,
        'duration_s': reader.duration_ns / 1e9,
        'start_ns': reader.start_ns,
        'end_ns': reader.end_ns,
        'messages': reader.message_count,
        'custom_data': reader.custom_data,
        'topics': [{'name': t.name, 'type': t.msgtype, 'count': t.count,
                    'read': None if read_counts is None else read_counts[t.name],
                    'qos': [qos_to_dict(q) for q in t.qos]} for t in reader.topics],
    }


def _verify(reader) -> dict:
    with tqdm(total=reader.message_count, unit='msg', desc='verify', file=sys.stderr, leave=False) as bar:
        return reader.read_counts(on_record=lambda record: bar.update())


def _time(ns) -> str:
    if ns is None:
        return '-'
    sec, nsec = divmod(ns, 1_000_000_000)
    utc = datetime.fromtimestamp(sec, tz=timezone.utc).strftime('%Y-%m-%d %H:%M:%S UTC')
    return f'{utc} ({sec}.{nsec:09d})'


def _qos_text(qos: dict) -> str:
    return f"{qos['reliability']}, {qos['durability']}, {qos['history']} {qos['depth']}"


def _print_table(info: dict) -> None:
    print(f"Path:      {info['path']}")
    print(f"Storage:   {info['storage']} ({info['serialization']})")
    print(f"Duration:  {info['duration_s']:.3f} s")
    print(f"Start:     {_time(info['start_ns'])}")
    print(f"End:       {_time(info['end_ns'])}")
    print(f"Messages:  {info['messages']}")
    for key, value in info['custom_data'].items():
        print(f"Custom:    {key}: {len(value)} characters")
    print('Topics:')
    for topic in info['topics']:
        read = '' if topic['read'] is None else f" | Read: {topic['read']}"
        qos = '; '.join(_qos_text(q) for q in topic['qos']) or 'not stored'
        print(f"  {topic['name']} | {topic['type']} | Count: {topic['count']}{read} | QoS: {qos}")


def run(args) -> int:
    with open_bag(args.bag) as reader:
        info = describe(reader, _verify(reader) if args.verify else None)
    if args.json:
        print_json(info)
    else:
        _print_table(info)
    return 0

