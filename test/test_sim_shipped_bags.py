"""The bags in bags/ are what `ar-tracking simulate` makes of their scenario files today."""
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.bag import open_bag
from ar_tracking.sim import render_frame
from ar_tracking.sim.bag_output import CUSTOM_SCENARIO, CUSTOM_SEED, scenario_from_bag
from msg_adapters.image import compressed_to_bgr

REPO = Path(__file__).resolve().parents[1]
BAGS = sorted(p for p in (REPO / 'bags').iterdir() if (p / 'metadata.yaml').is_file())


def test_bags_folder_stays_small():
    total = sum(f.stat().st_size for f in (REPO / 'bags').rglob('*') if f.is_file())
    assert total < 40e6, f'bags/ holds {total / 1e6:.1f} MB'
    assert sum(f.stat().st_size for f in (REPO / 'bags' / 'demo').rglob('*')) <= 15e6


@pytest.mark.parametrize('path', BAGS, ids=[p.name for p in BAGS])
def test_shipped_bag_matches_its_scenario_file(path):
    scenario_file = REPO / 'bags' / 'scenarios' / f'{path.name}.yaml'
    with open_bag(path) as bag:
        assert bag.custom_data[CUSTOM_SCENARIO] == scenario_file.read_text(), \
            f'{path.name} is stale: regenerate it with ar-tracking simulate {scenario_file} --compressed'
        scenario = scenario_from_bag(bag)
        seed = int(bag.custom_data[CUSTOM_SEED])
        counts = {t.name: t.count for t in bag.topics}
        frames = scenario.frame_times_ns()
        assert counts['/camera/image_raw/compressed'] == len(frames) == counts['/camera/camera_info']
        k = len(frames) // 2
        records = bag.messages(['/camera/image_raw/compressed'])
        for _ in range(k):
            next(records)
        record = next(records)
    assert record.log_time_ns == frames[k]
    decoded = compressed_to_bgr(record.message)
    expected = render_frame(scenario, int(frames[k]), np.random.default_rng([seed, 1, k]))
    assert np.mean(np.abs(decoded.astype(float) - expected)) < 4.0
