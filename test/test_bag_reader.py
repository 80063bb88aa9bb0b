"""open_bag on the real rosbag2 fixtures and the Husky ROS 1 bag: exact counts, never silence."""
import shutil
import sqlite3
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader as PlainRosbagsReader

from ar_tracking.bag import BagError, open_bag

TALKER = {'/topic': 10, '/rosout': 10, '/parameter_events': 0}
CDR_TEST = {'/array_topic': 4, '/test_topic': 3}
SERVICE_EVENTS = {'/events/write_split': 0, '/test_service1/_service_event': 4,
                  '/test_service2/_service_event': 4, '/test_topic1': 1, '/test_topic2': 1}

# (path in rosbag2_fixtures, storage, per-topic counts). The counts are rosbag2's own (its
# metadata.yaml and tests); the split bag's per-topic counts are re-counted with plain
# sqlite in test_split_bag_counts_match_plain_sqlite.
FIXTURES = [
    ('talker_sqlite3', 'sqlite3', TALKER),
    ('talker_sqlite3/talker.db3', 'sqlite3', TALKER),
    ('talker_mcap', 'mcap', TALKER),
    ('talker_mcap/talker.mcap', 'mcap', TALKER),
    ('cdr_test_sqlite3', 'sqlite3', CDR_TEST),
    ('cdr_test_mcap', 'mcap', CDR_TEST),
    ('cdr_test_mcap/cdr_test_0.mcap', 'mcap', CDR_TEST),
    ('service_events_sqlite3', 'sqlite3', SERVICE_EVENTS),
    ('service_events_mcap', 'mcap', SERVICE_EVENTS),
    ('empty_bag_sqlite3', 'sqlite3', {'/parameter_events': 0, '/rosout': 0}),
    ('single_file_mcap/only_topics.mcap', 'mcap', {'/parameter_events': 7, '/rosout': 0, '/events/write_split': 0}),
    ('single_file_mcap', 'mcap', {'/parameter_events': 7, '/rosout': 0, '/events/write_split': 0}),
]


@pytest.fixture(scope='module')
def fixtures(shared_data, tmp_path_factory) -> Path:
    """A writable copy: opening a .db3 in place can create -shm/-wal files beside it."""
    copy = tmp_path_factory.mktemp('rosbag2_fixtures') / 'rosbag2_fixtures'
    shutil.copytree(shared_data / 'rosbag2_fixtures', copy)
    for path in [copy, *copy.rglob('*')]:
        path.chmod(0o755 if path.is_dir() else 0o644)
    return copy


def damaged_copy(fixtures: Path, tmp_path: Path, name: str) -> Path:
    target = tmp_path / name
    shutil.copytree(fixtures / name, target)
    return target


@pytest.mark.shared_data
@pytest.mark.parametrize('name, storage, counts', FIXTURES, ids=[f[0] for f in FIXTURES])
def test_every_fixture_reads_with_its_exact_counts(fixtures, name, storage, counts):
    with open_bag(fixtures / name) as bag:
        assert bag.storage == storage
        assert {t.name: t.count for t in bag.topics} == counts
        assert bag.read_counts(deserialize=False) == counts
        assert bag.message_count == sum(counts.values())


@pytest.mark.shared_data
@pytest.mark.parametrize('name, storage, counts',
                         [f for f in FIXTURES if not f[0].startswith('service_events_sqlite3')],
                         ids=[f[0] for f in FIXTURES if not f[0].startswith('service_events_sqlite3')])
def test_every_message_deserializes(fixtures, name, storage, counts):
    with open_bag(fixtures / name) as bag:
        assert bag.read_counts(deserialize=True) == counts


@pytest.mark.shared_data
def test_talker_folders_yield_20_of_20_where_plain_rosbags_yields_none(fixtures):
    for name in ('talker_sqlite3', 'talker_mcap'):
        with PlainRosbagsReader(fixtures / name) as plain:
            assert plain.message_count == 20
            assert sum(1 for _ in plain.messages()) == 0  # the trap: QoS in metadata.yaml != in storage
        with open_bag(fixtures / name) as bag:
            texts = [r.message.data for r in bag.messages(['/topic'])]
        assert texts == [f'Hello, world! {k}' for k in range(10)]


@pytest.mark.shared_data
def test_split_bag_counts_match_plain_sqlite(fixtures):
    folder = fixtures / 'wbag_split_sqlite3'
    expected = {}
    for db in sorted(folder.glob('*.db3')):
        with sqlite3.connect(f'file:{db}?immutable=1', uri=True) as connection:
            rows = connection.execute('SELECT topics.name, COUNT(*) FROM messages '
                                      'JOIN topics ON messages.topic_id = topics.id GROUP BY topics.name')
            for topic, count in rows:
                expected[topic] = expected.get(topic, 0) + count
    assert sum(expected.values()) == 6074
    with open_bag(folder) as bag:
        assert {t.name: t.count for t in bag.topics} == expected
        times = [r.log_time_ns for r in bag.messages()]
        assert bag.read_counts() == expected
    assert len(times) == 6074 and times == sorted(times)
    assert (bag.start_ns, bag.end_ns) == (times[0], times[-1])


@pytest.mark.shared_data
def test_embedded_definitions_give_the_recorded_values(fixtures):
    # test_msgs is no Jazzy type: only the definitions stored in the bag can decode it.
    for name in ('cdr_test_sqlite3', 'cdr_test_mcap'):
        with open_bag(fixtures / name) as bag:
            basic = [r.message for r in bag.messages(['/test_topic'])]
            arrays = [r.message for r in bag.messages(['/array_topic'])]
        assert [m.int32_value for m in basic] == [123] * 3
        assert all(list(m.bool_values) == [True, False, True] for m in arrays)


@pytest.mark.shared_data
def test_service_events_decode_from_the_srv_definition_in_the_mcap(fixtures):
    with open_bag(fixtures / 'service_events_mcap') as bag:
        events = [r.message for r in bag.messages(['/test_service1/_service_event'])]
    assert len(events) == 4
    # A service event carries exactly one of request or response.
    assert all(len(e.request) + len(e.response) == 1 for e in events)
    assert {e.info.event_type for e in events} <= {0, 1, 2, 3}


@pytest.mark.shared_data
def test_a_type_neither_jazzy_nor_embedded_is_an_error_naming_file_and_topic(fixtures):
    # The sqlite3 service-event bag stores no definition for test_msgs/srv/BasicTypes_Event.
    with open_bag(fixtures / 'service_events_sqlite3') as bag:
        with pytest.raises(BagError, match=r'service_events_sqlite3: topic /test_service\d/_service_event: '
                                           r'unknown message type test_msgs/srv/BasicTypes_Event'):
            bag.read_counts()


@pytest.mark.shared_data
def test_time_window_selects_by_log_time(fixtures):
    with open_bag(fixtures / 'talker_sqlite3') as bag:
        times = [r.log_time_ns for r in bag.messages(['/topic'])]
        window = [r.log_time_ns for r in bag.messages(['/topic'], start_ns=times[2], stop_ns=times[5])]
    assert window == times[2:5]


@pytest.mark.shared_data
def test_unknown_topic_names_the_topics_there_are(fixtures):
    with open_bag(fixtures / 'talker_mcap') as bag, pytest.raises(BagError, match='no topic /nope.*/topic'):
        list(bag.messages(['/nope']))


@pytest.mark.shared_data
def test_metadata_count_that_disagrees_with_storage_is_an_error(fixtures, tmp_path):
    bag = damaged_copy(fixtures, tmp_path, 'talker_sqlite3')
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('message_count: 10\n', 'message_count: 11\n', 1))
    with pytest.raises(BagError, match=r'talker_sqlite3: topic /topic: metadata.yaml says 11 messages, '
                                       r'the storage files hold 10'):
        open_bag(bag)


@pytest.mark.shared_data
def test_messages_missing_from_the_storage_are_an_error(fixtures, tmp_path):
    bag = damaged_copy(fixtures, tmp_path, 'talker_sqlite3')
    connection = sqlite3.connect(bag / 'talker.db3')
    topic_id = connection.execute("SELECT id FROM topics WHERE name = '/topic'").fetchone()[0]
    connection.execute('DELETE FROM messages WHERE id IN (SELECT id FROM messages WHERE topic_id = ? LIMIT 3)',
                       (topic_id,))
    connection.commit()
    connection.close()
    with pytest.raises(BagError, match='topic /topic: metadata.yaml says 10 messages, the storage files hold 7'):
        open_bag(bag)


@pytest.mark.shared_data
@pytest.mark.parametrize('name, storage_file', [('talker_mcap', 'talker.mcap'), ('talker_sqlite3', 'talker.db3')])
def test_truncated_storage_is_an_error_naming_the_file(fixtures, tmp_path, name, storage_file):
    bag = damaged_copy(fixtures, tmp_path, name)
    data = (bag / storage_file).read_bytes()
    (bag / storage_file).write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match=name):
        with open_bag(bag) as reader:
            reader.read_counts()


def missing(folder: Path) -> Path:
    return folder / 'absent'


def text_file(folder: Path) -> Path:
    (folder / 'notes.txt').write_text('not a bag')
    return folder / 'notes.txt'


def two_storage_files_without_metadata(folder: Path) -> Path:
    for name in ('a.db3', 'b.db3'):
        (folder / name).write_bytes(b'')
    return folder


def not_sqlite(folder: Path) -> Path:
    (folder / 'junk.db3').write_bytes(b'not sqlite at all' * 100)
    return folder / 'junk.db3'


@pytest.mark.parametrize('make, message', [
    (missing, 'no bag at'),
    (text_file, 'not a bag'),
    (two_storage_files_without_metadata, 'no metadata.yaml, and 2 storage files'),
    (not_sqlite, 'junk.db3: cannot open bag'),
])
def test_what_is_not_a_bag_says_so(tmp_path, make, message):
    with pytest.raises(BagError, match=message):
        open_bag(make(tmp_path))


@pytest.mark.shared_data
def test_missing_split_file_is_an_error(fixtures, tmp_path):
    bag = damaged_copy(fixtures, tmp_path, 'wbag_split_sqlite3')
    (bag / 'wbag_3.db3').unlink()
    with pytest.raises(BagError, match='wbag_3.db3'):
        open_bag(bag)


@pytest.mark.shared_data
def test_husky_ros1_bag_counts_and_first_fix(shared_data):
    with open_bag(shared_data / 'robot_localization' / 'test1.bag') as bag:
        assert bag.storage == 'rosbag1' and bag.serialization == 'ros1'
        types = {t.name: t.msgtype for t in bag.topics}
        assert types == {'/imu/data': 'sensor_msgs/msg/Imu',
                         '/husky_velocity_controller/odom': 'nav_msgs/msg/Odometry',
                         '/fix': 'sensor_msgs/msg/NavSatFix'}
        counts = bag.read_counts()
        first_fix = next(iter(bag.messages(['/fix']))).message
        first_imu = next(iter(bag.messages(['/imu/data']))).message
        duration_s = bag.duration_ns / 1e9
    assert counts == {'/imu/data': 11865, '/husky_velocity_controller/odom': 3952, '/fix': 989}
    # README: ~30 Hz IMU, ~10 Hz odometry, ~2.5 Hz fixes over 395 s.
    assert duration_s == pytest.approx(395, abs=1)
    for topic, rate_hz in [('/imu/data', 30), ('/husky_velocity_controller/odom', 10), ('/fix', 2.5)]:
        assert counts[topic] / duration_s == pytest.approx(rate_hz, rel=0.05)
    assert (first_fix.latitude, first_fix.longitude) == pytest.approx((42.375812, -71.147395), abs=1e-6)
    assert first_fix.status.status == 1 and first_imu.header.frame_id == 'imu_link'


@pytest.mark.parametrize('mode', ['message', 'file'])
def test_zstd_compressed_bags_written_by_plain_rosbags(tmp_path, mode):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    String = typestore.types['std_msgs/msg/String']
    writer = Writer(tmp_path / 'bag', version=8)
    writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    with writer:
        connection = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=typestore)
        for k in range(5):
            writer.write(connection, k, typestore.serialize_cdr(String(data=f'text {k}'), 'std_msgs/msg/String'))
    with open_bag(tmp_path / 'bag') as bag:
        assert [r.message.data for r in bag.messages()] == [f'text {k}' for k in range(5)]
