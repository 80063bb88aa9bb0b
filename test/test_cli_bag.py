"""`ar-tracking bag info|play|record`: JSON, errors, and a bag recorded from a played bag (real subprocesses)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.interfaces import QosDurability, QosReliability
from sensor_msgs.msg import Imu
from std_msgs.msg import String

from ar_tracking.bag import DEFAULT_QOS, BagWriter, open_bag
from ar_tracking.cli.main import main
from msg_adapters.image import array_to_image

CLI = [sys.executable, '-m', 'ar_tracking.cli.main', 'bag']
LATCHED = DEFAULT_QOS._replace(durability=QosDurability.TRANSIENT_LOCAL)


def run_cli(capsys, *args):
    code = main(['bag', *args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope='module')
def fixtures(shared_data, tmp_path_factory) -> Path:
    copy = tmp_path_factory.mktemp('fixtures') / 'rosbag2_fixtures'
    shutil.copytree(shared_data / 'rosbag2_fixtures', copy)
    for path in [copy, *copy.rglob('*')]:
        path.chmod(0o755 if path.is_dir() else 0o644)
    return copy


@pytest.mark.shared_data
def test_info_json_of_the_talker_folder_with_verify(fixtures, capsys):
    code, out, err = run_cli(capsys, 'info', str(fixtures / 'talker_sqlite3'), '--verify', '--json')
    assert code == 0
    info = json.loads(out)
    assert info['storage'] == 'sqlite3' and info['messages'] == 20
    assert info['duration_s'] == pytest.approx(4.531096768)
    # First and last log time, as plain sqlite finds them in talker.db3.
    assert (info['start_ns'], info['end_ns']) == (1585866235112411371, 1585866239643508139)
    topics = {t['name']: t for t in info['topics']}
    assert {n: (t['type'], t['count'], t['read']) for n, t in topics.items()} == {
        '/topic': ('std_msgs/msg/String', 10, 10), '/rosout': ('rcl_interfaces/msg/Log', 10, 10),
        '/parameter_events': ('rcl_interfaces/msg/ParameterEvent', 0, 0)}
    # The storage's QoS, as rosbag2 recorded it for the /rosout publisher.
    assert topics['/rosout']['qos'][0]['durability'] == 'transient_local'


@pytest.mark.shared_data
def test_info_without_verify_reads_nothing(fixtures, capsys):
    code, out, _ = run_cli(capsys, 'info', str(fixtures / 'wbag_split_sqlite3'), '--json')
    info = json.loads(out)
    assert code == 0 and info['messages'] == 6074 and all(t['read'] is None for t in info['topics'])


@pytest.mark.shared_data
def test_info_table_names_every_topic(fixtures, capsys):
    code, out, _ = run_cli(capsys, 'info', str(fixtures / 'single_file_mcap' / 'only_topics.mcap'), '--verify')
    assert code == 0
    assert '/parameter_events | rcl_interfaces/msg/ParameterEvent | Count: 7 | Read: 7' in out


@pytest.mark.shared_data
def test_info_of_an_undecodable_bag_fails_with_one_line_and_no_json(fixtures, capsys):
    code, out, err = run_cli(capsys, 'info', str(fixtures / 'service_events_sqlite3'), '--verify', '--json')
    assert code == 2 and out == ''
    (line,) = [x for x in err.splitlines() if 'error' in x]
    assert 'unknown message type test_msgs/srv/BasicTypes_Event' in line and 'service_events_sqlite3' in line


def test_info_of_a_missing_bag(tmp_path, capsys):
    code, out, err = run_cli(capsys, 'info', str(tmp_path / 'nothing'), '--json')
    assert code == 2 and out == '' and f'no bag at {tmp_path / "nothing"}' in err


BAD_PLAY = [
    # (what is wrong, files to write, options, the one error line); {tmp} is the folder of the files and the bag
    ('rate', {}, ['--rate', 'fast'], "ar-tracking bag play: error: rate 'fast' is neither a number nor 'max'"),
    ('paused with no terminal to resume it', {}, ['--start-paused'],
     'ar-tracking bag play: error: --start-paused: stdin is not a terminal, so no key can resume playback; '
     'play on a terminal or without --start-paused'),
    # A binary file gave a UnicodeDecodeError traceback.
    ('QoS overrides of a binary file', {'tool.stl': b'solid \xff\xfe\x00binary'},
     ['--qos-profile-overrides-path', '{tmp}/tool.stl'],
     'ar-tracking bag play: error: {tmp}/tool.stl: cannot read QoS overrides (not a text file, so not YAML)'),
    # PyYAML's message was four lines.
    ('QoS overrides not YAML', {'qos.yaml': '/chatter: {reliability: best_effort\n/b: 1\n'},
     ['--qos-profile-overrides-path', '{tmp}/qos.yaml'],
     "ar-tracking bag play: error: {tmp}/qos.yaml: not valid YAML: line 2, column 3: expected ',' or '}}', but got ':'"),
    # An override of a topic the bag does not have was ignored without a word.
    ('QoS override of a misspelt topic', {'qos.yaml': '/chater: {reliability: best_effort}\n'},
     ['--qos-profile-overrides-path', '{tmp}/qos.yaml'],
     'ar-tracking bag play: error: {tmp}/qos.yaml: QoS overrides: topic /chater is not in the bag {tmp}/bag; '
     "did you mean '/chatter'?"),
    # Played from beyond its end, the bag published nothing and exited 0.
    ('start offset beyond the end', {}, ['--start-offset', '100'],
     'ar-tracking bag play: error: start offset 100 s is at or beyond the end of the bag, which lasts 2.000 s'),
]


@pytest.mark.ros
@pytest.mark.parametrize('what, files, options, line', BAD_PLAY, ids=[b[0] for b in BAD_PLAY])
def test_bad_play_input_fails_with_one_line_before_playing(tmp_path, what, files, options, line):
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        bag.write('/chatter', 10**9, String(data='hello'))
        bag.write('/chatter', 3 * 10**9, String(data='bye'))
    for name, content in files.items():
        path = tmp_path / name
        path.write_bytes(content) if isinstance(content, bytes) else path.write_text(content)
    # stdin not a terminal, as under cron, CI or a pipe.
    result = subprocess.run([*CLI, 'play', str(tmp_path / 'bag'), *(o.format(tmp=tmp_path) for o in options)],
                            stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert (result.returncode, result.stdout, result.stderr) == (2, '', line.format(tmp=tmp_path) + '\n')


@pytest.mark.ros
def test_the_progress_bar_counts_the_messages_a_window_plays(tmp_path):
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        for k in range(11):
            bag.write('/chatter', 10**9 + k * 100_000_000, String(data=str(k)))
    result = subprocess.run([*CLI, 'play', str(tmp_path / 'bag'), '--rate', 'max', '--start-offset', '0.2',
                             '--duration', '0.5', '--json'],
                            stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)['published'] == {'/chatter': 5}
    # The bar's first state, before anything is published; its total was all 11 messages of the bag.
    assert '| 0/5 [' in result.stderr, result.stderr


def source_bag(path: Path) -> dict:
    """Three topics of different sizes and QoS; per topic the CDR bytes in order."""
    rng = np.random.default_rng(11)
    raw = {'/camera/image_raw': [], '/imu/data_raw': [], '/status': []}
    with BagWriter(path, storage='mcap') as bag:
        bag.add_topic('/camera/image_raw', 'sensor_msgs/msg/Image', qos=DEFAULT_QOS)
        bag.add_topic('/imu/data_raw', 'sensor_msgs/msg/Imu', qos=DEFAULT_QOS._replace(depth=100))
        bag.add_topic('/status', 'std_msgs/msg/String', qos=LATCHED)
        for k in range(200):
            time_ns = 10**9 + k * 5_000_000
            imu = Imu()
            imu.header.stamp.nanosec = time_ns % 10**9
            imu.linear_acceleration.z = 9.81 + 0.01 * k
            raw['/imu/data_raw'].append(serialize_message(imu))
            bag.write('/imu/data_raw', time_ns, raw['/imu/data_raw'][-1])
            if k % 10 == 0:
                image = array_to_image(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8), 'rgb8',
                                       stamp_ns=time_ns, frame_id='camera_optical_frame')
                raw['/camera/image_raw'].append(serialize_message(image))
                bag.write('/camera/image_raw', time_ns, raw['/camera/image_raw'][-1])
            if k % 50 == 0:
                raw['/status'].append(serialize_message(String(data=f'phase {k // 50}')))
                bag.write('/status', time_ns, raw['/status'][-1])
    return raw


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out waiting for {what}')


@pytest.mark.ros
@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_a_bag_recorded_from_a_played_bag_holds_the_same_messages(tmp_path, storage):
    raw = source_bag(tmp_path / 'source')
    out = tmp_path / 'recorded'
    env = dict(os.environ)
    recorder = subprocess.Popen([*CLI, 'record', '--out', str(out), '--storage', storage, '--json', *raw],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        player = subprocess.run([*CLI, 'play', str(tmp_path / 'source'), '--rate', 'max',
                                 '--wait-for-subscribers', '20', '--json'],
                                capture_output=True, text=True, timeout=60, env=env)
        assert player.returncode == 0, player.stderr
        played = json.loads(player.stdout)
        assert played['published'] == {topic: len(records) for topic, records in raw.items()}
        assert played['ack_timeouts'] == 0
    finally:
        recorder.send_signal(signal.SIGTERM)
        stdout, stderr = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, stderr
    assert json.loads(stdout)['recorded'] == {topic: len(records) for topic, records in raw.items()}

    with open_bag(out) as bag:
        assert bag.storage == storage
        recorded = {t.name: [] for t in bag.topics}
        for record in bag.messages():
            recorded[record.topic].append(record.raw)
        qos = {t.name: t.qos for t in bag.topics}
    assert recorded == raw  # same count, same bytes, same order per topic
    (status_qos,) = qos['/status']
    assert (status_qos.reliability, status_qos.durability) == (QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    assert not list(tmp_path.glob('.recorded.*'))  # the staging folder is gone


@pytest.mark.ros
def test_record_closes_cleanly_on_sigint_with_nothing_received(tmp_path):
    recorder = subprocess.Popen([*CLI, 'record', '--out', str(tmp_path / 'idle'), '/nobody/publishes/this'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: any(tmp_path.glob('.idle.*')), 20, 'the recorder to start')
    recorder.send_signal(signal.SIGINT)
    _, stderr = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, stderr
    with open_bag(tmp_path / 'idle') as bag:
        assert bag.message_count == 0 and bag.topics == []


def looping_player(tmp_path: Path) -> subprocess.Popen:
    """`bag play --loop` of a 2 s bag (/imu/data_raw at 200 Hz, /status at 5 Hz): a publisher that never stops."""
    with BagWriter(tmp_path / 'live') as bag:
        bag.add_topic('/imu/data_raw', 'sensor_msgs/msg/Imu')
        bag.add_topic('/status', 'std_msgs/msg/String')
        for k in range(400):
            bag.write('/imu/data_raw', 10**9 + k * 5_000_000, Imu())
            if k % 40 == 0:
                bag.write('/status', 10**9 + k * 5_000_000, String(data=str(k)))
    return subprocess.Popen([*CLI, 'play', str(tmp_path / 'live'), '--loop'],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.mark.ros
@pytest.mark.parametrize('signals', [[signal.SIGINT], [signal.SIGTERM], [signal.SIGINT, signal.SIGINT]],
                         ids=['sigint', 'sigterm', 'second-sigint'])
def test_record_stops_on_a_signal_while_a_publisher_keeps_publishing(tmp_path, capsys, signals):
    player = looping_player(tmp_path)
    stderr_path = tmp_path / 'record.err'
    try:
        with open(stderr_path, 'w') as stderr:
            recorder = subprocess.Popen([*CLI, 'record', '--out', str(tmp_path / 'rec'), '--json',
                                         '/imu/data_raw', '/status'],
                                        stdout=subprocess.PIPE, stderr=stderr, text=True)
        try:
            wait_for(lambda: stderr_path.read_text().count('] [bag_recorder]: recording /') == 2, 30,
                     'the recorder to subscribe both topics')
            time.sleep(1.0)
            signalled = time.monotonic()
            for sig in signals:
                recorder.send_signal(sig)
                time.sleep(0.05)
            stdout, _ = recorder.communicate(timeout=10)
            stopped_s = time.monotonic() - signalled
        finally:
            if recorder.poll() is None:
                recorder.kill()
                recorder.wait()
    finally:
        player.send_signal(signal.SIGINT)
        player.wait(timeout=30)
    assert recorder.returncode == 0, stderr_path.read_text()
    assert stopped_s < 4.0
    recorded = json.loads(stdout)['recorded']
    assert recorded['/imu/data_raw'] > 100 and recorded['/status'] > 0
    code, out, _ = run_cli(capsys, 'info', str(tmp_path / 'rec'), '--verify', '--json')
    info = json.loads(out)
    assert code == 0 and info['messages'] == sum(recorded.values())
    assert {t['name']: (t['count'], t['read']) for t in info['topics']} == {
        topic: (count, count) for topic, count in recorded.items()}


@pytest.mark.ros
def test_space_pauses_and_resumes_play_on_a_terminal(tmp_path):
    import pty
    import select
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        for k in range(11):
            bag.write('/chatter', 10**9 + k * 100_000_000, String(data=str(k)))  # 1 s of bag time
    pid, fd = pty.fork()
    if pid == 0:  # the child: play on the terminal pty made
        os.execv(sys.executable, [sys.executable, '-m', 'ar_tracking.cli.main', 'bag', 'play', str(tmp_path / 'bag'),
                                  '--json'])
    output = b''

    def read_for(seconds):
        nonlocal output
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if select.select([fd], [], [], 0.05)[0]:
                try:
                    output += os.read(fd, 4096)
                except OSError:  # the child closed the terminal
                    return

    deadline = time.monotonic() + 30
    while b'space: pause' not in output and time.monotonic() < deadline:
        read_for(0.1)
    os.write(fd, b' ')
    paused_at = time.monotonic()
    read_for(1.5)
    os.write(fd, b' ')
    read_for(10)
    _, status = os.waitpid(pid, 0)
    ended_s = time.monotonic() - paused_at
    text = output.decode(errors='replace')
    assert os.waitstatus_to_exitcode(status) == 0, text
    assert 'paused' in text and 'playing' in text
    summary = json.loads(text[text.index('{'):text.rindex('}') + 1])
    assert summary['published'] == {'/chatter': 11} and summary['done']
    # 1 s of bag time plus the 1.5 s pause (paused near the start): without the pause it ends after ~1 s.
    assert ended_s >= 2.2


@pytest.mark.ros
def test_record_onto_an_existing_bag_fails_with_one_line(tmp_path, capsys):
    (tmp_path / 'taken').mkdir()
    code, out, err = run_cli(capsys, 'record', '--out', str(tmp_path / 'taken'), '/chatter')
    assert code == 2 and out == ''
    assert f'{tmp_path / "taken"} exists already; a bag is never overwritten' in err
