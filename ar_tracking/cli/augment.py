"""`ar-tracking augment BAG --occluder FILE.yaml --out BAG2`: virtual occluders drawn into every image of a bag.

Image and CompressedImage topics are rendered over (same stamps, frame ids, encodings and
codec); every other message is copied as its stored bytes; custom data and QoS are kept and
the source of the occluders is added as ``ar_tracking.augment``. The output bag appears only
when complete.
"""
import sys
import time
from pathlib import Path

from tqdm import tqdm

from ar_tracking.bag import BagWriter, open_bag
from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.cli.main import print_json
from ar_tracking.evaluation.augment import AugmentError, composite, load_occluders, render_occluders
from ar_tracking.evaluation.bag_trajectory import read_bag_trajectory
from ar_tracking.evaluation.interpolate import interpolate_at
from ar_tracking.geometry import invert_transform
from msg_adapters.camera_info import camera_info_to_model
from msg_adapters.image import (array_to_compressed, array_to_image, compressed_format, compressed_to_array,
                                image_encoding, image_to_array)
from msg_adapters.time import header_fields

IMAGE = 'sensor_msgs/msg/Image'
COMPRESSED = 'sensor_msgs/msg/CompressedImage'


def add_arguments(parser) -> None:
    parser.add_argument('bag')
    parser.add_argument('--occluder', required=True, help='occluder YAML (meshes, placement, lighting)')
    parser.add_argument('--out', required=True, help='bag folder to create (must not exist)')
    parser.add_argument('--camera-info', help='ROS camera YAML to use instead of the CameraInfo topics')
    parser.add_argument('--jpeg-quality', type=int, default=90,
                        help='JPEG quality of re-encoded frames (default %(default)s)')
    parser.add_argument('--storage', choices=('sqlite3', 'mcap'), help="output storage (default: the input's)")
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--json', action='store_true', help='print a JSON summary on stdout')


def camera_info_topic(image_topic: str) -> str:
    """/camera/image_raw[/compressed] -> /camera/camera_info, as image_transport pairs them."""
    base = image_topic[:-len('/compressed')] if image_topic.endswith('/compressed') else image_topic
    return base.rsplit('/', 1)[0] + '/camera_info'


def _camera_models(bag, image_topics, override):
    if override:
        model = load_camera_yaml(override)
        return {t: model for t in image_topics}
    models = {}
    names = {t.name for t in bag.topics}
    for topic in image_topics:
        info = camera_info_topic(topic)
        if info not in names:
            raise AugmentError(f'{bag.path}: {topic} has no {info} topic; give --camera-info')
        record = next(iter(bag.messages(topics=[info])), None)
        if record is None:
            raise AugmentError(f'{bag.path}: {info} holds no messages; give --camera-info')
        models[topic] = camera_info_to_model(record.message)
    return models


class _Painter:
    """The occluder layer per image topic and frame, rendered once when nothing moves in the view
    (camera-fixed occluders, or a static camera)."""

    def __init__(self, spec, models, camera_poses):
        self.spec, self.models, self.camera_poses = spec, models, camera_poses
        self.fixed = {}
        self.no_pose = 0

    def layer(self, topic, stamp_ns):
        if self.camera_poses is None:
            if topic not in self.fixed:
                self.fixed[topic] = render_occluders(self.models[topic], self.spec, self.spec.T_camera_mocap)
            return self.fixed[topic]
        body, covered = interpolate_at(self.camera_poses, [stamp_ns], self.spec.max_gap_ns)
        if not covered[0]:
            self.no_pose += 1
            return None
        T_camera_mocap = invert_transform(body.matrices()[0] @ self.spec.T_body_camera)
        return render_occluders(self.models[topic], self.spec, T_camera_mocap)

    def raw(self, topic, msg):
        stamp_ns, frame_id = header_fields(msg)
        layer = self.layer(topic, stamp_ns)
        if layer is None:
            return None
        encoding = image_encoding(msg)
        return array_to_image(composite(image_to_array(msg), encoding, layer), encoding, stamp_ns, frame_id)

    def compressed(self, topic, msg, quality):
        stamp_ns, frame_id = header_fields(msg)
        layer = self.layer(topic, stamp_ns)
        if layer is None:
            return None
        original, codec, _ = compressed_format(msg)
        image = compressed_to_array(msg)
        encoding = original or ('mono8' if image.ndim == 2 else 'bgr8')
        return array_to_compressed(composite(image, encoding, layer), fmt=codec, quality=quality,
                                   stamp_ns=stamp_ns, frame_id=frame_id, encoding=encoding)


def run(args) -> int:
    out = Path(args.out)
    if out.exists():
        raise AugmentError(f'{out} exists already; choose a new --out')
    if not 1 <= args.jpeg_quality <= 100:
        raise AugmentError(f'--jpeg-quality {args.jpeg_quality} is outside 1..100')
    spec = load_occluders(args.occluder)
    bag = open_bag(args.bag)
    image_topics = [t.name for t in bag.topics if t.msgtype in (IMAGE, COMPRESSED)]
    if not image_topics:
        raise AugmentError(f'{args.bag}: no Image or CompressedImage topic to draw into')
    models = _camera_models(bag, image_topics, args.camera_info)
    poses = read_bag_trajectory(args.bag, spec.camera_pose_topic) if spec.camera_pose_topic else None
    painter = _Painter(spec, models, poses)
    kinds = {t.name: t.msgtype for t in bag.topics}
    custom = dict(bag.custom_data)
    custom['ar_tracking.augment'] = Path(args.occluder).read_text()
    frames = {t: 0 for t in image_topics}
    started = time.perf_counter()
    with BagWriter(out, storage=args.storage or bag.storage, custom_data=custom) as writer:
        for info in bag.topics:
            writer.add_topic(info.name, info.msgtype, qos=list(info.qos))
        progress = tqdm(bag.messages(), total=bag.message_count, desc='augment', unit='msg', file=sys.stderr,
                        disable=args.quiet)
        for record in progress:
            kind = kinds[record.topic]
            drawn = None
            try:
                if kind == IMAGE:
                    drawn = painter.raw(record.topic, record.message)
                elif kind == COMPRESSED:
                    drawn = painter.compressed(record.topic, record.message, args.jpeg_quality)
            except AugmentError as exc:
                raise AugmentError(f'{record.topic} at {record.log_time_ns} ns: {exc}') from exc
            if drawn is not None:
                frames[record.topic] += 1
            writer.write(record.topic, record.log_time_ns, record.raw if drawn is None else drawn)
    elapsed = time.perf_counter() - started
    total = sum(frames.values())
    summary = {'bag': str(args.bag), 'out': str(out), 'frames_drawn': frames, 'frames_without_camera_pose':
               painter.no_pose, 'messages': writer.counts, 'seconds': elapsed,
               'frames_per_s': total / elapsed if elapsed > 0 else None}
    if args.json:
        print_json(summary)
    else:
        print(f'{out}: occluders drawn into {total} frames ({", ".join(f"{t} {n}" for t, n in frames.items())}), '
              f'{painter.no_pose} frames without a camera pose left as recorded; '
              f'{sum(writer.counts.values())} messages, {total / max(elapsed, 1e-9):.1f} frames/s')
    return 0
