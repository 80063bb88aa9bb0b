"""Capture sources and the reconnect/backoff logic, on real files (video through cv2.VideoCapture, images)."""
import os

import cv2
import numpy as np
import pytest

from ar_tracking.camera.capture import (Capture, CaptureError, ImageFolderSource, classify_source, convert_frame,
                                        make_source)


class Clock:
    """Time the test advances by hand, so backoff waits are exact."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.mark.parametrize('source, kind', [
    ('0', 'device'), ('/dev/video2', 'device'), ('clip.avi', 'video'), ('rtsp://cam/stream', 'video'),
    ('frames/*.png', 'images'), ('one.JPG', 'images'),
])
def test_classify_source(source, kind):
    assert classify_source(source) == kind


def test_folder_is_a_folder(tmp_path):
    assert classify_source(str(tmp_path)) == 'images'


@pytest.mark.parametrize('kwargs, match', [
    (dict(source='', kind='auto'), 'no capture source'),
    (dict(source='x.avi', kind='webcam'), 'not one of'),
    (dict(source='0', kind='auto', pixel_format='MJPEG'), 'FourCC'),
])
def test_bad_source_configuration(kwargs, match):
    with pytest.raises(CaptureError, match=match):
        make_source(**kwargs)


# A file or folder missing at start is a typo, not a camera that may still appear: each was retried forever.
@pytest.mark.parametrize('source, kind, reason', [
    ('missing.avi', 'video', 'video file not found'),
    ('missing.avi', 'auto', 'video file not found'),
    ('frames', 'images', 'image folder not found'),
    ('one.png', 'auto', 'image file not found'),
    ('frames/*.png', 'auto', 'folder {tmp}/frames of the image glob not found'),
])
def test_a_missing_file_or_folder_is_refused_at_start(tmp_path, source, kind, reason):
    path = str(tmp_path / source)
    with pytest.raises(CaptureError) as error:
        make_source(path, kind)
    assert str(error.value) == f'{path}: {reason.format(tmp=tmp_path)}'


# A video file OpenCV cannot open was retried forever too, warning on every attempt.
@pytest.mark.parametrize('name, content', [
    ('notes.avi', b'this is no video'),
    ('empty.mp4', b''),
    ('frame.mkv', bytes(range(256)) * 64),
])
def test_a_video_file_opencv_cannot_open_is_refused_at_start(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(CaptureError) as error:
        make_source(str(path), 'auto')
    assert str(error.value) == f'{path}: not a video file OpenCV can open'


def test_an_absent_device_is_kept_and_every_open_attempt_counts(tmp_path):
    clock = Clock()
    capture = Capture(make_source('/dev/video_not_plugged_in', 'device'), requested_fps=10.0,
                      backoff_initial_s=0.1, backoff_max_s=0.4, clock=clock)
    for _ in range(10):          # attempts at +0, +0.1, +0.3, +0.7 s
        assert capture.poll() is None
        clock.now += 0.1
    assert capture.state == 'reconnecting' and capture.stats().reconnect_attempts == 4


def write_frames(folder, count, start=0):
    frames = []
    for k in range(start, start + count):
        f = np.full((48, 64, 3), (10 * k) % 250, np.uint8)
        cv2.imwrite(str(folder / f'f{k:03d}.png'), f)
        frames.append(f)
    return frames


def test_image_folder_in_name_order_then_finished(tmp_path):
    frames = write_frames(tmp_path, 3)
    (tmp_path / 'notes.txt').write_text('not an image')
    (tmp_path / 'f001b.png').write_bytes(b'truncated, not a PNG')
    capture = Capture(make_source(str(tmp_path)), requested_fps=10.0, clock=Clock())
    got = [capture.poll() for _ in range(5)]
    for g, f in zip(got[:3], frames):
        np.testing.assert_array_equal(g, f)
    assert got[3] is None and got[4] is None
    stats = capture.stats()
    assert (stats.frames, stats.dropped, stats.state, stats.reconnect_attempts) == (3, 0, 'finished', 0)
    assert capture.source.unreadable == 1


def test_empty_folder_is_retried_with_exponential_backoff_until_files_appear(tmp_path):
    clock = Clock()
    source = ImageFolderSource(str(tmp_path / '*.png'), loop=True)
    opens = []
    source.open = lambda real_open=source.open: opens.append(clock.now) or real_open()
    capture = Capture(source, requested_fps=10.0, backoff_initial_s=0.1, backoff_max_s=0.4, clock=clock)
    opened_at = []
    for _ in range(30):          # 3 s of 0.1 s periods
        if capture.poll() is not None:
            break
        clock.now += 0.1
    assert capture.state == 'reconnecting' and capture.dropped == 30
    write_frames(tmp_path, 2)
    for _ in range(10):
        frame = capture.poll()
        if frame is not None:
            opened_at.append(clock.now)
            break
        clock.now += 0.1
    # Waits 0.1, 0.2, 0.4, 0.4, ... : the next attempt comes within 0.4 s of the files appearing.
    assert opened_at and opened_at[0] - 103.0 <= 0.4 + 1e-9
    assert capture.stats().reconnects == 0  # never open before: a first open is not a reconnect
    # Every attempt counts, from the first: the folder was empty from the start (counted only after a first open).
    assert len(opens) > 5 and capture.stats().reconnect_attempts == len(opens)


def test_lost_video_reopens_with_backoff_and_counts_one_reconnect(tmp_path):
    path = tmp_path / 'clip.avi'

    def write(value, n=3):
        tmp = str(tmp_path / 'part.avi')
        writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*'MJPG'), 10.0, (64, 48))
        for _ in range(n):
            writer.write(np.full((48, 64, 3), value, np.uint8))
        writer.release()
        os.replace(tmp, path)

    write(50)
    clock = Clock()
    capture = Capture(make_source(str(path), loop=True), requested_fps=10.0, backoff_initial_s=0.1,
                      backoff_max_s=1.0, clock=clock)
    for _ in range(4):           # 3 frames, then the loop reopens the file
        assert capture.poll() is not None
        clock.now += 0.1
    os.remove(path)
    polls = 0
    while capture.poll() is not None:
        polls += 1
        clock.now += 0.1
    assert polls <= 3 and capture.state == 'reconnecting'
    attempts_before = capture.reconnect_attempts
    for _ in range(40):          # 4 s: attempts at +0.1, +0.3, +0.7, +1.5, +2.5, +3.5 s at most
        assert capture.poll() is None
        clock.now += 0.1
    assert 4 <= capture.reconnect_attempts - attempts_before <= 7
    write(200)
    for _ in range(12):
        frame = capture.poll()
        clock.now += 0.1
        if frame is not None:
            break
    assert frame is not None and abs(int(frame.mean()) - 200) < 5
    assert capture.stats().reconnects == 1 and capture.state == 'streaming'


def test_actual_fps_follows_arrivals_and_decays_when_stalled(tmp_path):
    write_frames(tmp_path, 40)
    clock = Clock()
    capture = Capture(make_source(str(tmp_path)), requested_fps=20.0, clock=clock)
    for _ in range(40):
        assert capture.poll() is not None
        clock.now += 0.05
    assert capture.actual_fps() == pytest.approx(20.0, rel=0.05)
    clock.now += 2.5
    assert capture.actual_fps() == 0.0


@pytest.mark.parametrize('channels, encoding, shape', [(3, 'bgr8', (4, 5, 3)), (3, 'rgb8', (4, 5, 3)),
                                                       (3, 'mono8', (4, 5)), (1, 'bgr8', (4, 5, 3))])
def test_convert_frame(channels, encoding, shape):
    frame = np.arange(4 * 5 * channels, dtype=np.uint8).reshape((4, 5, channels) if channels > 1 else (4, 5))
    out = convert_frame(frame, encoding)
    assert out.shape == shape
    if encoding == 'rgb8':
        np.testing.assert_array_equal(out, frame[:, :, ::-1])
