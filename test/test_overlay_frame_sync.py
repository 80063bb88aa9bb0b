"""Each annotation lands on its own frame; late or silent sources never shift it to another."""
import pytest

from ar_tracking.overlay.frame_sync import FrameSync

MS = 1_000_000

CASES = [
    # (events, expected released [(stamp_ms, annotations, missing)])
    ('in order', [('f', 0), ('a', 0), ('b', 0)], [(0, {'a', 'b'}, [])]),
    ('annotation first', [('a', 0), ('b', 0), ('f', 0)], [(0, {'a', 'b'}, [])]),
    ('pose 50 ms late pairs with its frame',
     [('f', 0), ('b', 0), ('f', 33), ('b', 33), ('a', 0), ('a', 33)], [(0, {'a', 'b'}, []), (33, {'a', 'b'}, [])]),
    ('silent source released after the wait',
     [('f', 0), ('a', 0), ('f', 100), ('a', 100), ('f', 250)], [(0, {'a'}, ['b']), (100, {'a'}, ['b'])]),
]


@pytest.mark.parametrize('name,events,expected', CASES, ids=[c[0] for c in CASES])
def test_release_order_and_contents(name, events, expected):
    sync = FrameSync(['a', 'b'], max_wait_ns=120 * MS)
    released = []
    for source, stamp_ms in events:
        if source == 'f':
            released += sync.add_frame(stamp_ms * MS, f'frame{stamp_ms}')
        else:
            released += sync.add_annotation(source, stamp_ms * MS, f'{source}{stamp_ms}')
    got = [(r.stamp_ns // MS, set(r.annotations), r.missing) for r in released]
    assert got == expected
    for r in released:
        assert r.frame == f'frame{r.stamp_ns // MS}'
        assert all(item.endswith(str(r.stamp_ns // MS)) for item in r.annotations.values())


def test_annotation_for_a_released_frame_is_counted_not_drawn():
    sync = FrameSync(['a'], max_wait_ns=50 * MS)
    sync.add_frame(0, 'f0')
    out = sync.add_frame(100 * MS, 'f100')
    assert [r.stamp_ns for r in out] == [0]
    assert sync.add_annotation('a', 0, 'a0') == []
    assert sync.counts['late_a'] == 1


def test_annotation_for_a_frame_never_received_is_an_orphan():
    sync = FrameSync(['a'], max_wait_ns=50 * MS)
    sync.add_annotation('a', 7 * MS, 'x')
    sync.add_frame(200 * MS, 'f')
    sync.add_annotation('a', 200 * MS, 'y')
    assert sync.counts['orphan_annotations'] == 1
