"""Hold camera frames until every annotation source has spoken for that exact stamp.

Unlike a synchronizer that drops incomplete sets, the overlay must still show a frame whose
tracker was late or silent: after ``max_wait_ns`` the frame is released with what arrived
(the missing sources are named), and an annotation for a frame already released or never
received is counted, never drawn on another frame.
"""
from collections import Counter, OrderedDict
from dataclasses import dataclass, field


@dataclass
class ReadyFrame:
    stamp_ns: int
    frame: object
    annotations: dict = field(default_factory=dict)     # source -> item
    missing: list = field(default_factory=list)         # sources that did not report in time


class FrameSync:
    def __init__(self, sources, max_wait_ns: int, max_frames: int = 60):
        self.sources = list(sources)
        self.max_wait_ns = int(max_wait_ns)
        self.max_frames = max_frames
        self._frames = OrderedDict()          # stamp -> ReadyFrame, in arrival order
        self._early = {}                      # stamp -> {source: item}: annotations ahead of their frame
        self._released = OrderedDict()        # recent released stamps, to recognise late annotations
        self.newest_ns = None
        self.counts = Counter()

    def add_frame(self, stamp_ns: int, frame) -> list:
        self._note_time(stamp_ns)
        ready = ReadyFrame(stamp_ns, frame, self._early.pop(stamp_ns, {}))
        self._frames[stamp_ns] = ready
        out = self._release_complete()
        while len(self._frames) > self.max_frames:
            out.append(self._release(next(iter(self._frames))))
            self.counts['released_overflow'] += 1
        return out + self.expire(self.newest_ns)

    def add_annotation(self, source, stamp_ns: int, item) -> list:
        if stamp_ns in self._frames:
            self._frames[stamp_ns].annotations[source] = item
            return self._release_complete()
        if stamp_ns in self._released:
            self.counts[f'late_{source}'] += 1
            return []
        self._early.setdefault(stamp_ns, {})[source] = item
        return []

    def expire(self, now_ns: int | None) -> list:
        """Release frames older than the wait, relative to ``now_ns`` (newest stamp, or a clock)."""
        if now_ns is None:
            return []
        # Annotations for frames that never came are forgotten after the wait.
        for stamp in [s for s in self._early if s < now_ns - self.max_wait_ns]:
            self.counts['orphan_annotations'] += len(self._early.pop(stamp))
        out = []
        for stamp in [s for s in self._frames if s < now_ns - self.max_wait_ns]:
            out.append(self._release(stamp))
            self.counts['released_incomplete'] += 1
        return out

    def flush(self) -> list:
        return [self._release(s) for s in list(self._frames)]

    def _note_time(self, stamp_ns: int) -> None:
        if self.newest_ns is not None and stamp_ns < self.newest_ns - 10 * max(self.max_wait_ns, 1):
            # A bag played in a loop: start afresh rather than call every frame late.
            self._frames.clear()
            self._early.clear()
            self._released.clear()
            self.counts['resets'] += 1
            self.newest_ns = stamp_ns
        self.newest_ns = stamp_ns if self.newest_ns is None else max(self.newest_ns, stamp_ns)

    def _release_complete(self) -> list:
        done = [s for s, f in self._frames.items() if all(src in f.annotations for src in self.sources)]
        return [self._release(s) for s in done]

    def _release(self, stamp_ns: int) -> ReadyFrame:
        ready = self._frames.pop(stamp_ns)
        ready.missing = [s for s in self.sources if s not in ready.annotations]
        self._released[stamp_ns] = True
        while len(self._released) > 4 * self.max_frames:
            self._released.popitem(last=False)
        self.counts['frames'] += 1
        return ready
