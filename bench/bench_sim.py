"""Simulator speed: one 640x480 frame (5k-triangle CAD object + marker map), and the 30 s demo bag.

Targets (issue 3): <= 15 ms per frame on one core; the 30 s demo scenario generated in < 1 min.
Run: .venv/bin/python bench/bench_sim.py
"""
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.meshes import load_mesh
from ar_tracking.render import render_depth
from ar_tracking.sim import Scenario, render_frame
from ar_tracking.sim.bag_output import write_bag

REPO = Path(__file__).resolve().parents[1]

FRAME_SCENE = f"""
name: bench_frame
duration_s: 1
camera:
  info: {REPO / 'bags/cameras/sim_640x480.yaml'}
  pose: {{position: [0.1, -0.15, 0.75], look_at: [0, 0, 0], up: [0, 1, 0]}}
  # noise
objects:
  - name: map
    type: marker_map
    dictionary: DICT_APRILTAG_36h11
    grid: {{cols: 3, rows: 2, size_m: 0.06, gap_m: 0.015}}
    pose: {{position: [0.1, 0.05, 0.0]}}
  - name: tool
    type: mesh
    mesh: {REPO / 'bags/meshes/tool.stl'}
    texture: {{cell_m: 0.015}}
    pose: {{position: [-0.12, -0.02, 0.0], rpy_deg: [60, 0, 30]}}
"""


def timed(func, repeats):
    """(median CPU ms, median wall ms) per call; CPU time is the per-core cost on a shared machine."""
    func()  # warm caches (distortion maps, textures)
    cpu, wall = [], []
    for _ in range(repeats):
        c0, t0 = time.thread_time(), time.perf_counter()
        func()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    return np.median(cpu) * 1e3, np.median(wall) * 1e3


def main():
    cv2.setNumThreads(1)  # the target is per core
    scene = Scenario.from_text(FRAME_SCENE, source='bench_frame.yaml')
    noisy = Scenario.from_text(FRAME_SCENE.replace('# noise', 'noise: {gaussian_sigma: 0.01, shot_full_well: 4000}'),
                               source='bench_noisy.yaml')
    mesh = scene.object('tool').mesh
    print(f'frame: 640x480, distorted camera, {len(mesh.faces)}-triangle CAD object + 6-marker map, 1 OpenCV thread')
    print(f'  machine load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall time includes waiting)')
    cpu, wall = timed(lambda: render_frame(scene, 0, None), 40)
    print(f'  render_frame, no noise:          {cpu:6.2f} ms CPU  ({wall:6.2f} ms wall)  target <= 15 ms  '
          f'{"OK" if cpu <= 15 else "MISSED"}')
    cpu, wall = timed(lambda: render_frame(noisy, 0, np.random.default_rng(0)), 40)
    print(f'  render_frame, shot + read noise: {cpu:6.2f} ms CPU  ({wall:6.2f} ms wall)')
    tool = load_mesh(REPO / 'bags/meshes/tool.stl')
    T = make_transform(matrix_from_rpy(1.0, 0.2, 0.5), [0, 0, 0.35])
    cpu, wall = timed(lambda: render_depth(scene.camera_model, T, tool), 40)
    print(f'  render_depth, tool filling ~1/4 of the view: {cpu:6.2f} ms CPU  ({wall:6.2f} ms wall)')

    demo = Scenario.from_yaml(REPO / 'bags/scenarios/demo.yaml')
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'demo'
        t0 = time.perf_counter()
        c0 = time.process_time()
        counts = write_bag(demo, out, storage='sqlite3', compressed=True, progress=True)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        size = sum(f.stat().st_size for f in out.rglob('*') if f.is_file())
    frames = counts['/camera/image_raw/compressed']
    print(f'demo bag: {demo.duration_s:.0f} s, {frames} frames 640x480 JPEG, {sum(counts.values())} messages, '
          f'{size / 1e6:.1f} MB')
    print(f'  generated in {wall:5.1f} s wall, {cpu:5.1f} s CPU ({1e3 * cpu / frames:.1f} ms CPU per frame)  '
          f'target < 60 s  {"OK" if wall < 60 else "MISSED"}')


if __name__ == '__main__':
    main()
