"""Frame sources over cv2.VideoCapture (V4L2 device, video file) and image folders, with reconnection.

Pure: no ROS. ``Capture.poll()`` is called once per frame period by the node; it returns a
frame or None, reopens a lost source with exponential backoff, and keeps the statistics a
person needs to see a gap (requested vs actual fps, dropped periods, reconnects).
"""
import glob
import os
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.errors import ArTrackingError

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.pgm', '.ppm')
SOURCE_KINDS = ('auto', 'device', 'video', 'images')
# Window over which the actual frame rate is measured.
FPS_WINDOW_S = 2.0


class CaptureError(ArTrackingError):
    """A capture source that cannot be configured (bad name, kind or format)."""


def classify_source(source: str) -> str:
    """'device' for an index or /dev/video*, 'images' for a folder, glob or image file, else 'video'."""
    if source.isdigit() or source.startswith('/dev/video'):
        return 'device'
    if os.path.isdir(source) or glob.has_magic(source) or source.lower().endswith(IMAGE_SUFFIXES):
        return 'images'
    return 'video'


class VideoCaptureSource:
    """A V4L2 device or a video file through cv2.VideoCapture.

    A looping video is reopened by path at its end rather than rewound, so a file that was
    replaced is picked up and a file that was removed shows as a lost source.
    """

    def __init__(self, source: str, kind: str, width: int = 0, height: int = 0, fps: float = 0.0,
                 pixel_format: str = '', loop: bool = False):
        if pixel_format and len(pixel_format) != 4:
            raise CaptureError(f'pixel_format {pixel_format!r} is not a FourCC such as MJPG or YUYV')
        self.source, self.kind = source, kind
        self.width, self.height, self.fps, self.pixel_format, self.loop = width, height, fps, pixel_format, loop
        self.finished = False
        self.unreadable = 0   # as ImageFolderSource's; a stream has no undecodable files to skip
        self._cap = None

    def open(self) -> bool:
        self.release()
        if self.kind == 'device':
            target = int(self.source) if self.source.isdigit() else self.source
            cap = cv2.VideoCapture(target, cv2.CAP_V4L2)
            if self.pixel_format:
                cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*self.pixel_format))
            for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, self.width), (cv2.CAP_PROP_FRAME_HEIGHT, self.height),
                                (cv2.CAP_PROP_FPS, self.fps)):
                if value:
                    cap.set(prop, value)
        else:
            if not os.path.isfile(self.source):
                return False
            cap = cv2.VideoCapture(self.source)
        if not cap.isOpened():
            cap.release()
            return False
        self._cap = cap
        return True

    def read(self) -> np.ndarray | None:
        ok, frame = self._cap.read()
        if ok:
            return frame
        if self.kind == 'video':
            if self.loop:
                return self.read() if self.open() else None
            self.finished = True
        return None

    def release(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class ImageFolderSource:
    """The images of a folder or glob, in name order; relisted at each loop, so new files join."""

    def __init__(self, source: str, loop: bool = False, grayscale: bool = False):
        self.source, self.loop = source, loop
        self.flags = cv2.IMREAD_GRAYSCALE if grayscale else cv2.IMREAD_COLOR
        self.finished = False
        self.unreadable = 0   # files that exist but do not decode: skipped
        self._files, self._next = [], 0

    def _list(self) -> list:
        if os.path.isdir(self.source):
            return sorted(str(p) for p in Path(self.source).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        return sorted(glob.glob(self.source))

    def open(self) -> bool:
        self._files, self._next = self._list(), 0
        return bool(self._files)

    def read(self) -> np.ndarray | None:
        while True:
            if self._next >= len(self._files):
                if not self.loop:
                    self.finished = True
                    return None
                if not self.open():
                    return None
            path = self._files[self._next]
            self._next += 1
            frame = cv2.imread(path, self.flags)
            if frame is not None:
                return frame
            if not os.path.exists(path):
                return None  # removed since the listing: the source is lost, relist on reopen
            self.unreadable += 1

    def release(self) -> None:
        self._files, self._next = [], 0


def _check_exists(source: str, kind: str) -> None:
    """A file or folder missing at start is a typo in the configuration, and so is a video file that OpenCV
    cannot open (not a video, or one of a codec this build lacks): unlike a device, which may be plugged in
    later, each is refused rather than retried forever. (Removed later, it is a lost source.)"""
    if kind == 'video':
        if not os.path.isfile(source):
            raise CaptureError(f'{source}: video file not found')
        cap = cv2.VideoCapture(source)
        opened = cap.isOpened()
        cap.release()
        if not opened:
            raise CaptureError(f'{source}: not a video file OpenCV can open')
    if kind != 'images':
        return
    if glob.has_magic(source):
        folder = os.path.dirname(source)
        if folder and not glob.has_magic(folder) and not os.path.isdir(folder):
            raise CaptureError(f'{source}: folder {folder} of the image glob not found')
    elif not os.path.exists(source):
        what = 'image file' if source.lower().endswith(IMAGE_SUFFIXES) else 'image folder'
        raise CaptureError(f'{source}: {what} not found')


def make_source(source: str, kind: str = 'auto', **options):
    if kind not in SOURCE_KINDS:
        raise CaptureError(f'source kind {kind!r} is not one of {SOURCE_KINDS}')
    if not source:
        raise CaptureError('no capture source given (a device index, /dev/videoN, a video file, a folder or a glob)')
    kind = classify_source(source) if kind == 'auto' else kind
    _check_exists(source, kind)
    if kind == 'images':
        return ImageFolderSource(source, loop=options.get('loop', False), grayscale=options.get('grayscale', False))
    options.pop('grayscale', None)
    return VideoCaptureSource(source, kind, **options)


@dataclass
class CaptureStats:
    requested_fps: float
    actual_fps: float
    frames: int
    dropped: int
    reconnects: int
    reconnect_attempts: int
    unreadable: int  # image files skipped because they do not decode
    state: str   # streaming | reconnecting | finished


class Capture:
    """Polls a source once per period; reopens it with exponential backoff when lost."""

    def __init__(self, source, requested_fps: float, backoff_initial_s: float = 0.1, backoff_max_s: float = 5.0,
                 clock=time.monotonic):
        if not requested_fps > 0:
            raise CaptureError(f'requested fps {requested_fps} is not positive')
        self.source = source
        self.requested_fps = requested_fps
        self.backoff_initial_s, self.backoff_max_s = backoff_initial_s, backoff_max_s
        self.clock = clock
        self.frames = self.dropped = self.reconnects = self.reconnect_attempts = 0
        self._open = False
        self._ever_opened = False
        self._backoff_s = backoff_initial_s
        self._next_attempt_s = clock()
        self._arrivals = deque()
        self._first_frame_s = None

    @property
    def state(self) -> str:
        if self.source.finished:
            return 'finished'
        return 'streaming' if self._open else 'reconnecting'

    def _try_open(self) -> None:
        now = self.clock()
        if now < self._next_attempt_s:
            return
        opened = self.source.open()
        # Every attempt is a retry but a first one that works: a device absent at start counts from its first.
        if not opened or self._ever_opened or self.reconnect_attempts:
            self.reconnect_attempts += 1
        if opened:
            self.reconnects += int(self._ever_opened)
            self._open = self._ever_opened = True
            self._backoff_s = self.backoff_initial_s
        else:
            self._next_attempt_s = now + self._backoff_s
            self._backoff_s = min(2 * self._backoff_s, self.backoff_max_s)

    def poll(self) -> np.ndarray | None:
        if self.source.finished:
            return None
        if not self._open:
            self._try_open()
            if not self._open:
                self.dropped += 1
                return None
        frame = self.source.read()
        if frame is None:
            if not self.source.finished:
                self.dropped += 1
                self._lost()
            return None
        self.frames += 1
        now = self.clock()
        if self._first_frame_s is None:
            self._first_frame_s = now
        self._arrivals.append(now)
        self._trim(now)
        return frame

    def _lost(self) -> None:
        self.source.release()
        self._open = False
        self._next_attempt_s = self.clock() + self._backoff_s
        self._backoff_s = min(2 * self._backoff_s, self.backoff_max_s)

    def _trim(self, now: float) -> None:
        while self._arrivals and self._arrivals[0] < now - FPS_WINDOW_S:
            self._arrivals.popleft()

    def actual_fps(self) -> float:
        """Frames over the last FPS_WINDOW_S (or since the first frame); a stalled source decays to 0."""
        if self._first_frame_s is None:
            return 0.0
        now = self.clock()
        self._trim(now)
        span = min(FPS_WINDOW_S, now - self._first_frame_s)
        return len(self._arrivals) / span if span > 0 else 0.0

    def stats(self) -> CaptureStats:
        return CaptureStats(self.requested_fps, self.actual_fps(), self.frames, self.dropped, self.reconnects,
                            self.reconnect_attempts, self.source.unreadable, self.state)

    def close(self) -> None:
        self.source.release()


ENCODINGS = ('bgr8', 'rgb8', 'mono8')
_CONVERSIONS = {(3, 'rgb8'): cv2.COLOR_BGR2RGB, (3, 'mono8'): cv2.COLOR_BGR2GRAY, (1, 'bgr8'): cv2.COLOR_GRAY2BGR,
                (1, 'rgb8'): cv2.COLOR_GRAY2RGB, (4, 'bgr8'): cv2.COLOR_BGRA2BGR, (4, 'rgb8'): cv2.COLOR_BGRA2RGB,
                (4, 'mono8'): cv2.COLOR_BGRA2GRAY}


def convert_frame(frame: np.ndarray, encoding: str) -> np.ndarray:
    """An OpenCV frame (BGR, BGRA or grey) in the published encoding."""
    channels = 1 if frame.ndim == 2 else frame.shape[2]
    code = _CONVERSIONS.get((channels, encoding))
    return frame if code is None else cv2.cvtColor(frame, code)
