"""StampSynchronizer: exact and approximate matching with a bounded wait, table-driven."""
import numpy as np
import pytest

from ar_tracking.errors import ArTrackingError
from ar_tracking.sync.stamp_sync import StampSynchronizer

MS = 1_000_000


def run(sync, arrivals):
    """Feed (key, stamp_ms) arrivals (the item is 'key@stamp_ms'); return the emitted sets as tuples in key order."""
    out = []
    for key, stamp_ms in arrivals:
        for matched in sync.add(key, stamp_ms * MS, f'{key}@{stamp_ms}'):
            out.append(tuple(matched[k] for k in sync.keys))
    return out


CASES = [
    # (name, synchronizer arguments, arrivals, expected sets in emission order, expected dropped)
    ('exact: image + camera_info in order',
     dict(keys=('image', 'info')),
     [('image', 0), ('info', 0), ('image', 33), ('info', 33)],
     [('image@0', 'info@0'), ('image@33', 'info@33')], {}),
    ('exact: info before image, out of order',
     dict(keys=('image', 'info')),
     [('info', 33), ('info', 0), ('image', 0), ('image', 33)],
     [('image@0', 'info@0'), ('image@33', 'info@33')], {}),
    ('exact: a pose 50 ms late still pairs with its own frame',
     dict(keys=('image', 'pose'), max_wait_ns=100 * MS),
     [('image', 0), ('image', 33), ('pose', 33), ('image', 66), ('pose', 0), ('pose', 66)],
     [('image@33', 'pose@33'), ('image@0', 'pose@0'), ('image@66', 'pose@66')], {}),
    ('exact: a near but different stamp never pairs',
     dict(keys=('image', 'info'), max_wait_ns=50 * MS),
     [('image', 0), ('info', 1), ('image', 100), ('info', 100)],
     [('image@100', 'info@100')], {'image': 1, 'info': 1}),
    ('exact: three streams',
     dict(keys=('image', 'info', 'pose')),
     [('pose', 10), ('image', 10), ('info', 10)],
     [('image@10', 'info@10', 'pose@10')], {}),
    ('approximate: nearest pose within the slop, settled by the next pose',
     dict(keys=('image', 'pose'), slop_ns=5 * MS),
     [('image', 100), ('pose', 97), ('pose', 101), ('pose', 105)],
     [('image@100', 'pose@101')], {'pose': 0}),
    ('approximate: waits for a nearer pose that may still come',
     dict(keys=('image', 'pose'), slop_ns=5 * MS),
     [('image', 100), ('pose', 96), ('pose', 99), ('pose', 103)],
     [('image@100', 'pose@99')], {}),
    ('approximate: nothing within the slop drops the frame after the wait',
     dict(keys=('image', 'pose'), slop_ns=5 * MS, max_wait_ns=50 * MS),
     [('image', 0), ('pose', 10), ('pose', 20), ('image', 60), ('pose', 61), ('pose', 70)],
     [('image@60', 'pose@61')], {'image': 1, 'pose': 1}),  # pose@10 can no longer match anything
    ('approximate: a late pose within the wait still pairs',
     dict(keys=('image', 'pose'), slop_ns=2 * MS, max_wait_ns=100 * MS),
     [('image', 0), ('image', 33), ('pose', 34), ('pose', 40), ('pose', 1)],
     [('image@33', 'pose@34'), ('image@0', 'pose@1')], {}),
    ('too late: an item older than the wait is dropped on arrival',
     dict(keys=('image', 'info'), max_wait_ns=50 * MS),
     [('image', 100), ('info', 40), ('info', 100)],
     [('image@100', 'info@100')], {'info': 1}),
    ('queue overflow drops the oldest',
     dict(keys=('image', 'info'), queue_size=2, max_wait_ns=10**12),
     [('image', 0), ('image', 10), ('image', 20), ('info', 0), ('info', 10), ('info', 20)],
     [('image@10', 'info@10'), ('image@20', 'info@20')], {'image': 1}),
]


@pytest.mark.parametrize('name, kwargs, arrivals, expected, dropped', CASES, ids=[c[0] for c in CASES])
def test_matching(name, kwargs, arrivals, expected, dropped):
    sync = StampSynchronizer(**kwargs)
    got = run(sync, arrivals)
    assert got == expected
    assert {k: v for k, v in sync.dropped.items() if v} == {k: v for k, v in dropped.items() if v}
    assert sync.matched == len(expected)


def test_expire_emits_a_complete_set_whose_wait_ended_and_drops_the_rest():
    sync = StampSynchronizer(('image', 'pose'), slop_ns=5 * MS, max_wait_ns=40 * MS)
    assert sync.add('image', 100 * MS, 'a') == []
    assert sync.add('pose', 98 * MS, 'p') == []      # a nearer pose could still come
    assert sync.add('image', 200 * MS, 'b') == [{'image': 'a', 'pose': 'p'}]  # now = 200 ms: the wait is over
    assert sync.expire(239 * MS) == [] and sync.pending == {'image': 1, 'pose': 0}
    assert sync.expire(240 * MS) == []
    assert sync.pending == {'image': 0, 'pose': 0} and sync.dropped['image'] == 1 and sync.matched == 1


def test_expire_with_a_clock_settles_an_approximate_set():
    sync = StampSynchronizer(('image', 'info'), slop_ns=3 * MS, max_wait_ns=20 * MS)
    sync.add('info', 9 * MS, 'i')
    sync.add('image', 10 * MS, 'a')   # info at 9 ms: a nearer one could come until 11 ms
    assert sync.expire(29 * MS) == []
    assert sync.expire(30 * MS) == [{'image': 'a', 'info': 'i'}]


def test_image_and_poses_streams_match_their_true_nearest_pose():
    """30 Hz frames, 100 Hz poses with stamp jitter, the poses arriving 0-50 ms late (bursts; each stream
    keeps its own order, as DDS delivers one publisher's messages), interleaved with the frames."""
    rng = np.random.default_rng(7)
    frames = np.arange(60) * 33_333_333 + 1_000_000_000
    poses = np.sort(np.arange(200) * 10 * MS + 1_000_000_000 + rng.integers(-2 * MS, 2 * MS, 200))
    slop_ns = 5 * MS
    truth = {}
    for f in frames:
        nearest = poses[np.argmin(np.abs(poses - f))]
        if abs(nearest - f) <= slop_ns:
            truth[int(f)] = int(nearest)
    pose_arrivals = np.maximum.accumulate(poses + rng.integers(0, 50 * MS, poses.size))
    arrivals = [('image', int(f), int(f)) for f in frames] + \
               [('pose', int(p), int(t)) for p, t in zip(poses, pose_arrivals)]
    arrivals.sort(key=lambda a: a[2])
    sync = StampSynchronizer(('image', 'pose'), slop_ns=slop_ns, max_wait_ns=100 * MS)
    got = {}
    for key, stamp, _ in arrivals:
        for matched in sync.add(key, stamp, stamp):
            got[matched['image']] = matched['pose']
    for matched in sync.expire(int(frames[-1]) + 200 * MS):
        got[matched['image']] = matched['pose']
    assert len(truth) > 40
    assert got == truth
    assert sync.dropped['image'] == len(frames) - len(truth)


@pytest.mark.parametrize('kwargs, text', [
    (dict(keys=('image',)), 'at least two distinct keys'),
    (dict(keys=('a', 'a')), 'at least two distinct keys'),
    (dict(keys=('a', 'b'), slop_ns=-1), 'must be >= 0'),
    (dict(keys=('a', 'b'), queue_size=0), 'queue_size 0 >= 1'),
    (dict(keys=('a', 'b'), max_wait_ns=2 * MS, time_jump_ns=MS), 'time_jump_ns 1000000 must exceed max_wait_ns'),
])
def test_bad_configuration(kwargs, text):
    with pytest.raises(ArTrackingError, match=text):
        StampSynchronizer(**kwargs)


def test_unknown_key():
    with pytest.raises(ArTrackingError, match="unknown key 'imu'"):
        StampSynchronizer(('image', 'info')).add('imu', 0, None)


def test_time_jumping_back_restarts_matching():
    """A looped bag: stamps start again from the beginning; matching must not refuse them all as late."""
    sync = StampSynchronizer(('image', 'info'), max_wait_ns=100 * MS)
    first = run(sync, [('image', 5000), ('info', 5000), ('image', 5033)])
    assert first == [('image@5000', 'info@5000')]
    again = run(sync, [('image', 0), ('info', 0), ('info', 33), ('image', 33)])
    assert again == [('image@0', 'info@0'), ('image@33', 'info@33')]
    assert sync.resets == 1 and (sync.dropped['image'], sync.dropped['info']) == (1, 0)  # image@5033 was pending
    # Late by less than the jump threshold (but more than the wait): dropped, not a reset.
    assert run(sync, [('image', 33 + 500)]) == [] and run(sync, [('info', 33 + 300)]) == []
    assert sync.resets == 1 and sync.dropped['info'] == 1
