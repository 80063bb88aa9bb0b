"""Scenario -> rosbag2 bag: rendered frames, camera_info, IMU, GPS and mocap, in stamp order.

Header stamps are acquisition times in scenario time (ns from 0; log time = stamp). The
bag's metadata custom_data holds the scenario YAML, the camera_info YAML and the seed, so
``scenario_from_bag`` rebuilds the exact truth. Each stream draws from its own seeded
generator, so the same seed gives the same bag content. The bag appears only when
complete (BagWriter stages it and renames on success).
"""
import heapq
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ar_tracking.bag import BagWriter
from ar_tracking.camera.model import load_camera_yaml, save_camera_yaml
from ar_tracking.resources import data_path
from ar_tracking.sim.scenario import Scenario
from ar_tracking.sim.scene import render_frame
from ar_tracking.sim.sensors import gps_series, imu_covariances, imu_series, mocap_series
from msg_adapters.camera_info import model_to_camera_info
from msg_adapters.factory import RosbagsFactory
from msg_adapters.image import array_to_compressed, array_to_image
from msg_adapters.imu import ImuSample, sample_to_imu
from msg_adapters.navsat import GnssFix, fix_to_navsat
from msg_adapters.pose import StampedPose, pose_to_pose_stamped

IMAGE_TOPIC = '/camera/image_raw'
COMPRESSED_TOPIC = '/camera/image_raw/compressed'
CAMERA_INFO_TOPIC = '/camera/camera_info'
IMU_TOPIC = '/imu/data_raw'
GPS_TOPIC = '/gps/fix'
CUSTOM_SCENARIO = 'ar_tracking.scenario'
CUSTOM_CAMERA_INFO = 'ar_tracking.camera_info'
CUSTOM_SEED = 'ar_tracking.seed'
CUSTOM_SOURCE = 'ar_tracking.scenario_file'

# Stream ids for the per-stream generators.
_CAMERA, _IMU, _GPS = 1, 2, 3


def mocap_topic(body: str) -> str:
    return f'/mocap/{body}/pose'


def write_bag(scenario: Scenario, out, seed: int | None = None, storage: str = 'sqlite3',
              compressed: bool = False, progress: bool = True) -> dict:
    """Write the scenario's bag at ``out``; returns {topic: message count}."""
    seed = scenario.seed if seed is None else int(seed)
    factory = RosbagsFactory()
    im = scenario.imaging
    custom = {CUSTOM_SCENARIO: scenario.text, CUSTOM_CAMERA_INFO: _camera_yaml_text(scenario.camera_model),
              CUSTOM_SEED: str(seed), CUSTOM_SOURCE: Path(scenario.source).name}
    events = _sensor_events(scenario, seed, factory)
    frames = scenario.frame_times_ns()
    image_topic = COMPRESSED_TOPIC if compressed else IMAGE_TOPIC
    with BagWriter(out, storage=storage, custom_data=custom) as bag:
        bag.add_topic(image_topic, 'sensor_msgs/msg/CompressedImage' if compressed else 'sensor_msgs/msg/Image')
        bag.add_topic(CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo')
        for topic, msgtype in _sensor_topics(scenario):
            bag.add_topic(topic, msgtype)
        bar = tqdm(total=len(frames), desc=f'simulate {scenario.name}', unit='frame', file=sys.stderr,
                   disable=not progress, leave=False)
        for k, t_ns in enumerate(frames):
            t_ns = int(t_ns)
            while events and events[0][0] <= t_ns:
                stamp, _, topic, make = heapq.heappop(events)
                bag.write(topic, stamp, make())
            image = render_frame(scenario, t_ns, np.random.default_rng([seed, _CAMERA, k]))
            if compressed:
                msg = array_to_compressed(image, 'jpeg', im.jpeg_quality, t_ns, im.frame_id,
                                          encoding=im.encoding, factory=factory)
            else:
                msg = array_to_image(image, im.encoding, t_ns, im.frame_id, factory=factory)
            bag.write(image_topic, t_ns, msg)
            bag.write(CAMERA_INFO_TOPIC, t_ns, model_to_camera_info(scenario.camera_model, t_ns, im.frame_id, factory))
            bar.update()
        while events:
            stamp, _, topic, make = heapq.heappop(events)
            bag.write(topic, stamp, make())
        bar.close()
        counts = dict(bag.counts)
    return counts


def _camera_yaml_text(model) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'camera.yaml'
        save_camera_yaml(model, path)
        return path.read_text()


def _sensor_topics(scenario: Scenario):
    if scenario.imu is not None:
        yield IMU_TOPIC, 'sensor_msgs/msg/Imu'
    if scenario.gps is not None:
        yield GPS_TOPIC, 'sensor_msgs/msg/NavSatFix'
    if scenario.mocap is not None:
        for body in scenario.mocap.bodies:
            yield mocap_topic(body), 'geometry_msgs/msg/PoseStamped'


def _sensor_events(scenario: Scenario, seed: int, factory) -> list:
    """A heap of (stamp_ns, tie, topic, message maker); messages are built when written."""
    events = []
    tie = 0

    def push(stamp, topic, make):
        nonlocal tie
        if stamp >= 0:   # a negative time offset pushes the first samples before the bag starts
            events.append((int(stamp), tie, topic, make))
            tie += 1

    if scenario.imu is not None:
        cfg = scenario.imu
        imu = imu_series(scenario, np.random.default_rng([seed, _IMU]))
        gyro_cov, accel_cov = imu_covariances(scenario)
        for k, stamp in enumerate(imu.stamps_ns):
            sample = ImuSample(int(stamp), cfg.frame_id, None, None, imu.gyro[k], gyro_cov, imu.accel[k], accel_cov)
            push(stamp, IMU_TOPIC, lambda s=sample: sample_to_imu(s, factory))
    if scenario.gps is not None:
        cfg = scenario.gps
        gps = gps_series(scenario, np.random.default_rng([seed, _GPS]))
        for k, stamp in enumerate(gps.stamps_ns):
            lat, lon, alt = gps.lla[k]
            fix = GnssFix(int(stamp), cfg.frame_id, float(lat), float(lon), float(alt), status=cfg.status, service=1,
                          covariance=gps.covariance, covariance_type=2)
            push(stamp, GPS_TOPIC, lambda f=fix: fix_to_navsat(f, factory))
    if scenario.mocap is not None:
        cfg = scenario.mocap
        for body in cfg.bodies:
            stamps, T = mocap_series(scenario, body)
            topic = mocap_topic(body)
            for stamp, pose in zip(stamps, T):
                push(stamp, topic, lambda s=int(stamp), p=pose: pose_to_pose_stamped(
                    StampedPose(s, cfg.frame_id, p, child_frame_id=body), factory))
    heapq.heapify(events)
    return events


def scenario_from_bag(reader, base_dir=None) -> Scenario:
    """The scenario a simulated bag was made from (truth included), from its custom_data.

    Mesh and image files resolve against ``base_dir`` (default: this repository's
    bags/scenarios); the camera model comes from the bag itself.
    """
    from ar_tracking.sim.scenario import ScenarioError
    custom = reader.custom_data
    if CUSTOM_SCENARIO not in custom:
        where = getattr(reader, 'path', 'bag')
        raise ScenarioError(f'{where}: not made by ar-tracking simulate (no {CUSTOM_SCENARIO} in custom_data)')
    if base_dir is None:
        base_dir = data_path('bags/scenarios')
    model = None
    if custom.get(CUSTOM_CAMERA_INFO):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / 'camera.yaml'
            path.write_text(custom[CUSTOM_CAMERA_INFO])
            model = load_camera_yaml(path)
    return Scenario.from_text(custom[CUSTOM_SCENARIO], base_dir=base_dir,
                              source=custom.get(CUSTOM_SOURCE, 'bag scenario'), camera_model=model)
