"""What to play and when: topic selection, time window, rate and pause, without ROS.

Bag time maps to wall time as ``wall = anchor_wall + (bag - anchor_bag) / rate``; a pause
moves the anchor, so playback resumes where it stopped. ``rate=None`` means as fast as
the subscribers take the messages (the player then waits for acknowledgements, not time).
"""
import fnmatch
import re
from dataclasses import dataclass

from ar_tracking.bag.errors import BagError
from ar_tracking.bag.reader import TopicInfo

NS_PER_S = 1_000_000_000


# The fastest factor of recorded speed the player takes (beyond it, use 'max').
MAX_RATE = 1000.0


def parse_rate(text: str) -> float | None:
    """'max' -> None (as fast as subscribers take); else a positive factor of recorded speed."""
    if str(text).lower() == 'max':
        return None
    try:
        rate = float(text)
    except ValueError:
        raise BagError(f"rate {text!r} is neither a number nor 'max'") from None
    if not 0.0 < rate <= MAX_RATE:
        raise BagError(f"rate must be a number in (0, {MAX_RATE:g}] or 'max', got {text!r}")
    return rate


# A ROS topic name: tokens of letters, digits and _ (not starting with a digit) between slashes, relative
# (or ~-private) or absolute; rcl refuses any other with an error that names no option.
_TOPIC_NAME = re.compile(r'(/|~/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')


def check_topic_name(name: str, what: str = 'topic') -> str:
    """``name``, or a BagError saying it is no topic name."""
    if not _TOPIC_NAME.fullmatch(name):
        raise BagError(f'{what} {name!r} is not a topic name (letters, digits and _ between slashes)')
    return name


def parse_remaps(items) -> dict[str, str]:
    """['/a:=/b', ...] -> {'/a': '/b'}."""
    remaps = {}
    for item in items or ():
        source, sep, target = item.partition(':=')
        if not sep or not source or not target:
            raise BagError(f'remap {item!r} is not of the form FROM:=TO')
        remaps[check_topic_name(source, 'remap source')] = check_topic_name(target, 'remap target')
    return remaps


def select_topics(topics: list[TopicInfo], include=None, exclude=None) -> list[TopicInfo]:
    """Topics named by ``include`` (all when empty), minus ``exclude``; names may use shell wildcards."""
    def matches(name, patterns):
        return any(fnmatch.fnmatchcase(name, p) for p in patterns)

    for pattern in include or ():
        if not any(matches(t.name, [pattern]) for t in topics):
            raise BagError(f'topic {pattern} is not in the bag (it has {", ".join(t.name for t in topics)})')
    return [t for t in topics
            if (not include or matches(t.name, include)) and not matches(t.name, exclude or ())]


@dataclass(frozen=True)
class TimeWindow:
    start_ns: int | None  # None: from the first message
    stop_ns: int | None   # None: to the last message


def time_window(bag_start_ns: int | None, bag_end_ns: int | None, start_offset_s: float = 0.0,
                duration_s: float | None = None) -> TimeWindow:
    """The window of a bag with messages from ``bag_start_ns`` to ``bag_end_ns`` (both None: no messages)."""
    if start_offset_s < 0:
        raise BagError(f'start offset must be >= 0 s, got {start_offset_s}')
    if duration_s is not None and duration_s <= 0:
        raise BagError(f'duration must be > 0 s, got {duration_s}')
    if bag_start_ns is None:
        return TimeWindow(None, None)
    offset_ns = round(start_offset_s * NS_PER_S)
    if offset_ns and offset_ns >= bag_end_ns - bag_start_ns:
        # Playback would end at once, with nothing (or only the last message) published and no word said.
        raise BagError(f'start offset {start_offset_s:g} s is at or beyond the end of the bag, '
                       f'which lasts {(bag_end_ns - bag_start_ns) / NS_PER_S:.3f} s')
    start_ns = bag_start_ns + offset_ns if offset_ns else None
    stop_ns = None
    if duration_s is not None:
        stop_ns = (start_ns if start_ns is not None else bag_start_ns) + round(duration_s * NS_PER_S)
    return TimeWindow(start_ns, stop_ns)


class PlaybackClock:
    """Bag time <-> wall time at ``rate``, with pause and resume (all integer nanoseconds)."""

    def __init__(self, rate: float, bag_start_ns: int, wall_now_ns: int):
        if not rate > 0:
            raise BagError(f'playback rate must be > 0, got {rate}')
        self.rate = rate
        self.restart(bag_start_ns, wall_now_ns)

    def restart(self, bag_start_ns: int, wall_now_ns: int) -> None:
        self._anchor_bag_ns = bag_start_ns
        self._anchor_wall_ns = wall_now_ns
        self._paused_at_ns = None

    @property
    def paused(self) -> bool:
        return self._paused_at_ns is not None

    def pause(self, wall_now_ns: int) -> None:
        if self._paused_at_ns is None:
            self._paused_at_ns = wall_now_ns

    def resume(self, wall_now_ns: int) -> None:
        if self._paused_at_ns is not None:
            self._anchor_wall_ns += wall_now_ns - self._paused_at_ns
            self._paused_at_ns = None

    def toggle(self, wall_now_ns: int) -> bool:
        """Pause if playing, resume if paused; True when now paused."""
        if self.paused:
            self.resume(wall_now_ns)
        else:
            self.pause(wall_now_ns)
        return self.paused

    def bag_now_ns(self, wall_now_ns: int) -> int:
        wall = self._paused_at_ns if self._paused_at_ns is not None else wall_now_ns
        return self._anchor_bag_ns + round((wall - self._anchor_wall_ns) * self.rate)

    def wall_due_ns(self, bag_ns: int) -> int:
        """When (wall clock) the message logged at ``bag_ns`` is due; meaningless while paused."""
        return self._anchor_wall_ns + round((bag_ns - self._anchor_bag_ns) / self.rate)
