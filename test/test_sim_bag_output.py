"""`ar-tracking simulate` writes a real rosbag2 bag whose content is the scenario's truth."""
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.bag import open_bag
from ar_tracking.cli.main import main
from ar_tracking.sim import Scenario, render_frame
from ar_tracking.sim import bag_output
from ar_tracking.sim.bag_output import CUSTOM_SCENARIO, CUSTOM_SEED, scenario_from_bag
from msg_adapters.camera_info import camera_info_to_model
from msg_adapters.image import compressed_to_bgr, image_to_array
from msg_adapters.imu import imu_to_sample
from msg_adapters.navsat import navsat_to_fix
from msg_adapters.pose import pose_stamped_to_pose

REPO = Path(__file__).resolve().parents[1]

SCENARIO = """
name: small
duration_s: 1.0
seed: 4
camera:
  info: ../cameras/sim_640x480.yaml
  resolution: [320, 240]
  rate_hz: 10
  noise: {gaussian_sigma: 0.01, shot_full_well: 2000}
  trajectory:
    waypoints:
      - {t_s: 0, position: [0.1, 0.0, 0.8], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 1, position: [0.0, 0.1, 0.6], look_at: [0, 0, 0], up: [0, 1, 0]}
objects:
  - {name: m, type: marker, dictionary: DICT_4X4_50, id: 1, size_m: 0.1}
  - {name: ball, type: mesh, shape: {type: sphere, radius_m: 0.05}, pose: {position: [0.12, 0, 0]}}
imu: {rate_hz: 100, gyro_noise_density: 1.0e-3, accel_noise_density: 1.0e-2, time_offset_s: 0.005}
gps: {rate_hz: 5, datum: [46.2, 6.1, 400.0], sigma_h_m: 0.02, sigma_v_m: 0.04}
mocap: {rate_hz: 100, time_offset_s: 0.01}
"""


@pytest.fixture
def scenario_file(tmp_path):
    folder = tmp_path / 'scenarios'
    folder.mkdir()
    (tmp_path / 'cameras').mkdir()
    (tmp_path / 'cameras' / 'sim_640x480.yaml').write_text((REPO / 'bags/cameras/sim_640x480.yaml').read_text())
    path = folder / 'small.yaml'
    path.write_text(SCENARIO)
    return path


def simulate(scenario_file, out, *extra):
    assert main(['simulate', str(scenario_file), '--out', str(out), '--quiet', *extra]) == 0


def test_bag_holds_every_stream_stamped_in_order_with_the_scenario(scenario_file, tmp_path):
    out = tmp_path / 'bag'
    simulate(scenario_file, out)
    with open_bag(out) as bag:
        counts = {t.name: t.count for t in bag.topics}
        assert counts == {'/camera/image_raw': 10, '/camera/camera_info': 10, '/imu/data_raw': 100, '/gps/fix': 5,
                          '/mocap/camera/pose': 100, '/mocap/m/pose': 100, '/mocap/ball/pose': 100}
        assert bag.custom_data[CUSTOM_SCENARIO] == SCENARIO and bag.custom_data[CUSTOM_SEED] == '4'
        scenario = scenario_from_bag(bag, base_dir=scenario_file.parent)
        records = list(bag.messages())
    times = [r.log_time_ns for r in records]
    assert times == sorted(times)
    s = Scenario.from_yaml(scenario_file)
    by_topic = {}
    for r in records:
        by_topic.setdefault(r.topic, []).append(r)
    image = image_to_array(by_topic['/camera/image_raw'][3].message)
    assert image.shape == (240, 320, 3)
    expected = render_frame(s, 300_000_000, np.random.default_rng([4, 1, 3]))
    assert np.array_equal(image, expected)
    info = camera_info_to_model(by_topic['/camera/camera_info'][0].message)
    assert (info.width, info.height) == (320, 240) and np.allclose(info.K, s.camera_model.K)
    assert np.allclose(scenario.camera_model.K, s.camera_model.K)
    imu = imu_to_sample(by_topic['/imu/data_raw'][0].message)
    assert imu.orientation_xyzw is None and imu.stamp_ns == 5_000_000
    assert imu.angular_velocity_covariance[0, 0] == pytest.approx(1e-6 * 100)
    fix = navsat_to_fix(by_topic['/gps/fix'][0].message)
    assert fix.status == 2 and abs(fix.latitude_deg - 46.2) < 1e-4 and fix.covariance[0, 0] == pytest.approx(4e-4)
    pose = pose_stamped_to_pose(by_topic['/mocap/camera/pose'][20].message)
    assert pose.frame_id == 'mocap' and pose.stamp_ns == 210_000_000
    assert np.allclose(pose.T, scenario.truth(200_000_000)['camera'], atol=1e-9)


def test_same_seed_same_content_other_seed_other_noise(scenario_file, tmp_path):
    def contents(out):
        with open_bag(out) as bag:
            return [(r.topic, r.log_time_ns, bytes(r.raw)) for r in bag.messages()]
    simulate(scenario_file, tmp_path / 'a')
    simulate(scenario_file, tmp_path / 'b', '--storage', 'mcap')
    simulate(scenario_file, tmp_path / 'c', '--seed', '5')
    a, b, c = contents(tmp_path / 'a'), contents(tmp_path / 'b'), contents(tmp_path / 'c')
    assert a == b
    assert [x[:2] for x in a] == [x[:2] for x in c] and a != c


def test_compressed_images_decode_to_the_scene(scenario_file, tmp_path):
    simulate(scenario_file, tmp_path / 'jpeg', '--compressed')
    s = Scenario.from_yaml(scenario_file)
    with open_bag(tmp_path / 'jpeg') as bag:
        assert '/camera/image_raw' not in {t.name for t in bag.topics}
        first = next(bag.messages(['/camera/image_raw/compressed']))
        image = compressed_to_bgr(first.message)
    expected = render_frame(s, 0, np.random.default_rng([4, 1, 0]))
    assert image.shape == expected.shape
    assert np.mean(np.abs(image.astype(float) - expected)) < 4.0


def test_a_failure_mid_way_leaves_no_bag(scenario_file, tmp_path, monkeypatch):
    calls = []

    def failing_render(scenario, t_ns, rng):
        calls.append(t_ns)
        if len(calls) == 4:
            raise RuntimeError('renderer died')
        return render_frame(scenario, t_ns, rng)

    monkeypatch.setattr(bag_output, 'render_frame', failing_render)
    with pytest.raises(RuntimeError):
        bag_output.write_bag(Scenario.from_yaml(scenario_file), tmp_path / 'bag', progress=False)
    assert len(calls) == 4
    # Neither the bag nor its staging folder remains.
    assert sorted(p.name for p in tmp_path.iterdir()) == ['cameras', 'scenarios']


def test_cli_reports_bad_scenario_in_one_line_and_writes_nothing(scenario_file, tmp_path, capsys):
    scenario_file.write_text(SCENARIO.replace('DICT_4X4_50', 'DICT_NOPE'))
    assert main(['simulate', str(scenario_file), '--out', str(tmp_path / 'bag'), '--quiet']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'objects[0].dictionary' in err[0] and 'DICT_NOPE' in err[0]
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize('preview', ['{tmp}', '{tmp}/p.xyz', '{tmp}/no-such-folder/p.png'])
def test_cli_refuses_a_preview_it_cannot_write_before_writing_the_bag(scenario_file, tmp_path, capsys, preview):
    path = preview.format(tmp=tmp_path)
    assert main(['simulate', str(scenario_file), '--out', str(tmp_path / 'bag'), '--quiet', '--preview', path]) == 2
    assert 'cannot write the preview there' in capsys.readouterr().err
    assert not (tmp_path / 'bag').exists()
