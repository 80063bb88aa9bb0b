"""augment at 640x480 (target: at least 30 frames/s).

Measures the core (occluder layer + compositing) with a camera-fixed boom (rendered once, then
composited) and with a world-fixed boom re-rendered at every frame from the camera pose (2x
supersampled, the default, and not supersampled), and the whole `ar-tracking augment` over
simulator bags (read, decode, draw, encode, write), raw and JPEG. Wall and CPU rates are printed.
"""
import contextlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.cli.main import main as cli
from ar_tracking.evaluation.augment import composite, load_occluders, render_occluders
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.sim import Scenario
from ar_tracking.sim.bag_output import write_bag

ROOT = Path(__file__).resolve().parent.parent
MESH = str(ROOT / 'bags' / 'meshes' / 'boom.obj')
BOOM_POSE = {'position': [0.0, 0.23, 0.54], 'rpy_deg': [30, 0, 0]}


def timed(func, n):
    wall, cpu = time.perf_counter(), time.process_time()
    for k in range(n):
        func(k)
    return n / (time.perf_counter() - wall), n / (time.process_time() - cpu)


def occluder_files(tmp):
    files = {'camera-fixed': {'occluders': [{'mesh': MESH, 'frame': 'camera', 'offset_m': BOOM_POSE['position'],
                                             'rpy_deg': BOOM_POSE['rpy_deg']}]}}
    for ss in (2, 1):
        files[f'world-fixed, supersample {ss}'] = {
            'supersample': ss, 'camera_pose': {'topic': '/mocap/camera/pose'},
            'occluders': [{'mesh': MESH, 'frame': 'mocap', 'pose': BOOM_POSE}]}
    paths = {}
    for k, (name, doc) in enumerate(files.items()):
        paths[name] = tmp / f'occluder{k}.yaml'
        paths[name].write_text(yaml.safe_dump(doc))
    return paths


def core(files):
    camera = load_camera_yaml(ROOT / 'bags' / 'cameras' / 'sim_640x480.yaml')
    image = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    fixed = render_occluders(camera, load_occluders(files['camera-fixed']))
    fps = timed(lambda k: composite(image, 'bgr8', fixed), 200)
    print(f'core, camera-fixed boom (layer rendered once): {fps[0]:.0f} frames/s wall, {fps[1]:.0f} CPU')
    # The camera wanders near the boom: it covers several per cent of the view.
    poses = [make_transform(matrix_from_rpy(0.01 * k, -0.005 * k, 0.0), [0.002 * k, 0.0, -0.001 * k])
             for k in range(60)]
    for name in [n for n in files if n.startswith('world')]:
        spec = load_occluders(files[name])
        fps = timed(lambda k: composite(image, 'bgr8', render_occluders(camera, spec, poses[k])), 60)
        cover = np.mean([render_occluders(camera, spec, poses[k]).mask.mean() for k in (0, 30, 59)])
        print(f'core, {name} boom re-rendered per frame ({100 * cover:.0f} % of the view): '
              f'{fps[0]:.0f} frames/s wall, {fps[1]:.0f} CPU')


def end_to_end(tmp, files):
    doc = yaml.safe_load((ROOT / 'bags' / 'scenarios' / 'straight_in.yaml').read_text())
    doc['duration_s'] = 6.0          # 90 frames at 15 Hz, with IMU, mocap and camera_info as recorded
    scenario = Scenario.from_text(yaml.safe_dump(doc), base_dir=ROOT / 'bags' / 'scenarios')
    for compressed in (False, True):
        bag = tmp / f'bag_{compressed}'
        counts = write_bag(scenario, bag, compressed=compressed, progress=False)
        frames = counts['/camera/image_raw/compressed' if compressed else '/camera/image_raw']
        others = sum(counts.values()) - frames
        for k, (name, occluder) in enumerate(files.items()):
            out = tmp / f'out_{compressed}_{k}'
            wall, cpu = time.perf_counter(), time.process_time()
            with open(os.devnull, 'w') as sink, contextlib.redirect_stdout(sink):
                cli(['augment', str(bag), '--occluder', str(occluder), '--out', str(out), '--quiet'])
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            kind = 'JPEG CompressedImage' if compressed else 'raw Image'
            print(f'augment CLI, {kind}, {name} boom, {frames} frames + {others} other messages: '
                  f'{frames / wall:.0f} frames/s wall, {frames / cpu:.0f} CPU (target >= 30)')


if __name__ == '__main__':
    with tempfile.TemporaryDirectory() as tmp:
        paths = occluder_files(Path(tmp))
        core(paths)
        end_to_end(Path(tmp), paths)
