"""Match messages of several streams by header stamp (message_filters is not available).

The first key is the reference stream (the camera frames): every reference item is
matched with, for each other key, the item whose stamp is nearest to its own and at most
``slop_ns`` away (``slop_ns == 0``: identical stamps). Each item is used at most once.

Waiting is bounded in stamp time: "now" is the newest stamp seen on any key (or what
``expire(now_ns)`` is given). A reference item is emitted as soon as its set is complete
and settled, i.e. no later arrival could give a nearer partner (each stream is assumed to
arrive in stamp order; an identical stamp is always settled). Once ``now`` is
``max_wait_ns`` past its stamp, a complete set is emitted with the partners at hand and an
incomplete one is dropped. Items that arrive more than ``max_wait_ns`` behind ``now``,
overflow ``queue_size`` or can no longer match anything are dropped too; ``dropped``
counts them per key, ``matched`` counts emitted sets. Out-of-order arrivals within the
wait (a pose 50 ms late) still pair with their own frame.

A stamp more than ``time_jump_ns`` behind "now" is taken as time jumping back (a looped
bag, a restarted simulation): the pending items are dropped, ``resets`` counts it, and
matching starts afresh from that stamp instead of refusing everything from then on.
"""
import bisect
from collections import Counter

from ar_tracking.errors import ArTrackingError


class StampSynchronizer:
    def __init__(self, keys, slop_ns: int = 0, max_wait_ns: int = 100_000_000, queue_size: int = 30,
                 time_jump_ns: int | None = None):
        self.keys = tuple(keys)
        if len(self.keys) < 2 or len(set(self.keys)) != len(self.keys):
            raise ArTrackingError(f'StampSynchronizer needs at least two distinct keys, got {self.keys}')
        if slop_ns < 0 or max_wait_ns < 0 or queue_size < 1:
            raise ArTrackingError(f'StampSynchronizer: slop_ns {slop_ns} and max_wait_ns {max_wait_ns} must be >= 0 '
                                  f'and queue_size {queue_size} >= 1')
        self.slop_ns = int(slop_ns)
        self.max_wait_ns = int(max_wait_ns)
        self.queue_size = int(queue_size)
        self.time_jump_ns = max(1_000_000_000, 2 * self.max_wait_ns) if time_jump_ns is None else int(time_jump_ns)
        if self.time_jump_ns <= self.max_wait_ns:
            raise ArTrackingError(f'StampSynchronizer: time_jump_ns {self.time_jump_ns} must exceed max_wait_ns '
                                  f'{self.max_wait_ns}')
        self.dropped = Counter()
        self.resets = 0
        self.matched = 0
        # Per key, (stamp_ns, arrival number, item) sorted by stamp.
        self._queues = {key: [] for key in self.keys}
        self._latest = dict.fromkeys(self.keys)
        self._now = None
        self._arrivals = 0

    @property
    def pending(self) -> dict:
        """How many items wait, per key."""
        return {key: len(queue) for key, queue in self._queues.items()}

    def add(self, key, stamp_ns: int, item) -> list[dict]:
        """Take one item; return the sets (dicts key -> item) it completes or settles."""
        if key not in self._queues:
            raise ArTrackingError(f'StampSynchronizer: unknown key {key!r}, expected one of {self.keys}')
        stamp_ns = int(stamp_ns)
        if self._now is not None and stamp_ns < self._now - self.time_jump_ns:
            self.reset()
            self.resets += 1
        if self._now is not None and stamp_ns < self._now - self.max_wait_ns:
            self.dropped[key] += 1  # arrived after its wait was over
            return []
        queue = self._queues[key]
        self._arrivals += 1
        bisect.insort(queue, (stamp_ns, self._arrivals, item), key=lambda entry: entry[:2])
        if len(queue) > self.queue_size:
            queue.pop(0)
            self.dropped[key] += 1
        if self._latest[key] is None or stamp_ns > self._latest[key]:
            self._latest[key] = stamp_ns
        if self._now is None or stamp_ns > self._now:
            self._now = stamp_ns
        return self._collect()

    def reset(self) -> None:
        """Forget every pending item (counted as dropped) and the notion of "now"."""
        for key, queue in self._queues.items():
            self.dropped[key] += len(queue)
            queue.clear()
        self._latest = dict.fromkeys(self.keys)
        self._now = None

    def expire(self, now_ns: int) -> list[dict]:
        """Advance "now" (same time base as the stamps); return the sets whose wait ended."""
        if self._now is None or now_ns > self._now:
            self._now = int(now_ns)
        return self._collect()

    def _nearest(self, key, stamp_ns: int):
        """Index of the item of ``key`` nearest to stamp_ns within the slop, or None."""
        queue = self._queues[key]
        i = bisect.bisect_left(queue, stamp_ns, key=lambda entry: entry[0])
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(queue):
                distance = abs(queue[j][0] - stamp_ns)
                if distance <= self.slop_ns and (best is None or distance < abs(queue[best][0] - stamp_ns)):
                    best = j
        return best

    def _collect(self) -> list[dict]:
        reference, others = self.keys[0], self.keys[1:]
        out = []
        kept = []
        for entry in self._queues[reference]:
            stamp_ns = entry[0]
            partners = {key: self._nearest(key, stamp_ns) for key in others}
            complete = all(index is not None for index in partners.values())
            waited_out = self._now - stamp_ns >= self.max_wait_ns
            settled = complete and all(
                self._latest[key] - stamp_ns >= abs(self._queues[key][index][0] - stamp_ns)
                for key, index in partners.items())
            if complete and (settled or waited_out):
                matched = {reference: entry[2]}
                for key, index in partners.items():
                    matched[key] = self._queues[key].pop(index)[2]
                out.append(matched)
                self.matched += 1
            elif waited_out:
                self.dropped[reference] += 1
            else:
                kept.append(entry)
        self._queues[reference] = kept
        # An item older than this can only pair with a reference item that would arrive too late.
        horizon = self._now - self.max_wait_ns - self.slop_ns
        for key in others:
            queue = self._queues[key]
            stale = bisect.bisect_left(queue, horizon, key=lambda entry: entry[0])
            if stale:
                del queue[:stale]
                self.dropped[key] += stale
        return out
