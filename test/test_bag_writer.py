"""BagWriter: rosbag2 Jazzy bags that our reader and plain rosbags read back identically; atomic."""
import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader as PlainRosbagsReader
from sensor_msgs.msg import Image
from std_msgs.msg import String

from ar_tracking.bag import DEFAULT_QOS, BagError, BagWriter, open_bag
from msg_adapters.factory import rclpy_class
from msg_adapters.image import array_to_image

TRANSIENT_BEST_EFFORT = DEFAULT_QOS._replace(reliability=QosReliability.BEST_EFFORT,
                                             durability=QosDurability.TRANSIENT_LOCAL, depth=1)


def sample_messages():
    """(topic, type, qos, [(log_time_ns, rclpy message)]) of three kinds, interleaved in time."""
    rng = np.random.default_rng(3)
    images = [array_to_image(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), 'rgb8', stamp_ns=k * 10**8,
                             frame_id='camera_optical_frame') for k in range(4)]
    poses = []
    for k in range(6):
        pose = PoseStamped()
        pose.header.frame_id = 'mocap'
        pose.pose.position.x = 0.1 * k
        pose.pose.orientation.w = 1.0
        poses.append(pose)
    return [
        ('/camera/image_raw', 'sensor_msgs/msg/Image', DEFAULT_QOS, [(k * 10**8, m) for k, m in enumerate(images)]),
        ('/mocap/tool/pose', 'geometry_msgs/msg/PoseStamped', TRANSIENT_BEST_EFFORT,
         [(k * 5 * 10**7 + 1, m) for k, m in enumerate(poses)]),
        ('/chatter', 'std_msgs/msg/String', None, [(7, String(data='first')), (10**9, String(data='last'))]),
    ]


def write_sample(path, storage, as_bytes=False):
    """Write the sample; per topic [(log_time_ns, CDR bytes as written)].

    With rclpy messages, the CDR is what BagWriter made of them (CDR padding bytes are not
    deterministic, so the expected bytes are the deserialize-serialize round trip's).
    """
    written = {}
    with BagWriter(path, storage=storage, custom_data={'scenario': 'name: approach\nrate_hz: 30\n'}) as bag:
        for topic, msgtype, qos, messages in sample_messages():
            bag.add_topic(topic, msgtype, qos=qos)
        for topic, _, _, messages in sample_messages():
            for time_ns, message in messages:
                raw = serialize_message(message)
                bag.write(topic, time_ns, raw if as_bytes else message)
                written.setdefault(topic, []).append((time_ns, raw))
    return written


def per_topic(bag) -> dict:
    records = {}
    for record in bag.messages():
        records.setdefault(record.topic, []).append((record.log_time_ns, record.raw))
    return records


def as_messages(records_per_topic: dict) -> dict:
    classes = {topic: rclpy_class(msgtype) for topic, msgtype, _, _ in sample_messages()}
    return {topic: [(t, deserialize_message(raw, classes[topic])) for t, raw in records]
            for topic, records in records_per_topic.items()}


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
@pytest.mark.parametrize('as_bytes', [False, True], ids=['rclpy-messages', 'cdr-bytes'])
def test_written_bag_reads_back_identically_by_us_and_by_plain_rosbags(tmp_path, storage, as_bytes):
    path = tmp_path / 'bag'
    expected = write_sample(path, storage, as_bytes)

    with open_bag(path) as bag:
        assert bag.storage == storage
        assert bag.custom_data == {'scenario': 'name: approach\nrate_hz: 30\n'}
        ours = per_topic(bag)
        qos = {t.name: t.qos for t in bag.topics}
        times = [t for topic in ours.values() for t, _ in topic]
        assert (bag.start_ns, bag.end_ns) == (min(times), max(times))
    if as_bytes:
        assert ours == expected
    assert as_messages(ours) == as_messages(expected)
    assert qos == {'/camera/image_raw': (DEFAULT_QOS,), '/mocap/tool/pose': (TRANSIENT_BEST_EFFORT,), '/chatter': ()}

    with PlainRosbagsReader(path) as plain:
        theirs = {}
        for connection, time_ns, raw in plain.messages():
            theirs.setdefault(connection.topic, []).append((time_ns, bytes(raw)))
    assert theirs == ours


def test_metadata_is_jazzy_version_8_with_custom_data(tmp_path):
    write_sample(tmp_path / 'bag', 'sqlite3')
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 8 and meta['storage_identifier'] == 'sqlite3'
    assert meta['relative_file_paths'] == ['bag.db3'] and meta['message_count'] == 12
    assert meta['custom_data'] == {'scenario': 'name: approach\nrate_hz: 30\n'}
    assert sorted(p.name for p in (tmp_path / 'bag').iterdir()) == ['bag.db3', 'metadata.yaml']


def test_deserialized_messages_carry_the_written_fields(tmp_path):
    expected = write_sample(tmp_path / 'bag', 'mcap')
    with open_bag(tmp_path / 'bag') as bag:
        images = [r.message for r in bag.messages(['/camera/image_raw'])]
        poses = [r.message for r in bag.messages(['/mocap/tool/pose'])]
    originals = [deserialize_message(raw, Image) for _, raw in expected['/camera/image_raw']]
    assert [(m.width, m.height, m.encoding, m.header.stamp.nanosec) for m in images] == \
           [(m.width, m.height, m.encoding, m.header.stamp.nanosec) for m in originals]
    assert all(np.array_equal(m.data, np.frombuffer(bytes(o.data), np.uint8)) for m, o in zip(images, originals))
    assert [p.pose.position.x for p in poses] == pytest.approx([0.1 * k for k in range(6)])


def test_rosbags_messages_are_written_too(tmp_path):
    source = tmp_path / 'source'
    write_sample(source, 'sqlite3')
    with open_bag(source) as bag, BagWriter(tmp_path / 'copy', storage='mcap') as copy:
        for topic in bag.topics:
            copy.add_topic(topic.name, topic.msgtype, qos=topic.qos)
        for record in bag.messages():
            copy.write(record.topic, record.log_time_ns, record.message)
        originals = per_topic(bag)
    with open_bag(tmp_path / 'copy') as bag:
        assert as_messages(per_topic(bag)) == as_messages(originals)


def test_an_exception_leaves_no_bag_and_no_staging_folder(tmp_path):
    with pytest.raises(RuntimeError, match='stop'):
        with BagWriter(tmp_path / 'bag') as bag:
            bag.add_topic('/chatter', 'std_msgs/msg/String')
            bag.write('/chatter', 1, String(data='x'))
            assert not (tmp_path / 'bag').exists()  # nothing visible before the close
            raise RuntimeError('stop')
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('action, message', [
    (lambda bag: bag.add_topic('/x', 'nope_msgs/msg/Nothing'), 'topic /x: unknown message type nope_msgs/msg/Nothing'),
    (lambda bag: bag.write('/never_added', 1, b'\0\1\0\0'), 'topic /never_added was not added'),
    (lambda bag: (bag.add_topic('/x', 'std_msgs/msg/String'), bag.add_topic('/x', 'std_msgs/msg/String')),
     'topic /x added twice'),
    (lambda bag: (bag.add_topic('/x', 'std_msgs/msg/String'), bag.write('/x', 1, Image())),
     'topic /x holds std_msgs/msg/String, got an rclpy sensor_msgs/msg/Image'),
    (lambda bag: (bag.add_topic('/x', 'std_msgs/msg/String'), bag.write('/x', 1, 'text')),
     'cannot write a str'),
], ids=['unknown-type', 'unknown-topic', 'topic-twice', 'wrong-type', 'not-a-message'])
def test_misuse_is_one_clear_error(tmp_path, action, message):
    with pytest.raises(BagError, match=message):
        with BagWriter(tmp_path / 'bag') as bag:
            action(bag)
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize('kwargs, message', [
    ({'storage': 'rosbag1'}, "storage 'rosbag1' is not one of sqlite3, mcap"),
    ({'custom_data': {'n': 3}}, 'custom_data must map str to str'),
])
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, kwargs, message):
    with pytest.raises(BagError, match=message):
        BagWriter(tmp_path / 'bag', **kwargs)


def test_an_existing_bag_is_never_overwritten(tmp_path):
    write_sample(tmp_path / 'bag', 'sqlite3')
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'bag')
