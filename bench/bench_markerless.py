"""Markerless tracker speed (issue 6).

Prints: tracking frames/s at 640x480 for a ~500-triangle model on one core; detection time
over +-30 deg longitude/latitude, full roll, 0.8-2.5 m (target <= 0.3 s), how many random
poses it finds (translation within 1 % of the distance; rotation error up to the subject's
symmetries), on how many it reports a wrong pose instead, and how many frames without the
object it wrongly reports a pose in; how many of the same frames, refined from the true pose, end more
than 1 % of the distance off (what the edges make of the truth); and the node's tracker from the same
poses, moving: how often it locks and how many tracked frames are off. Detection is judged at the
score the node and track-model demand (DETECT_MIN_SCORE) and, for comparison, at the Detector's own
default. And OpenCV matchTemplate over the same views, rotations and scales as the baseline, with the
ratio.
Threads are pinned to one (OpenCV, BLAS) and times are CPU times of this process, so other
load on the machine does not inflate them; wall times are printed beside. The compiled (numba)
kernels run once before anything is timed: a fresh install compiles them on first use (the time is
printed) and caches them on disk.
"""
import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from ar_tracking.camera.model import CameraModel  # noqa: E402
from ar_tracking.geometry.transforms import (make_transform, matrix_from_rpy, rotation_angle_deg,  # noqa: E402
                                             rotvec_to_matrix)
from ar_tracking.markerless.detect import (DETECT_MIN_SCORE, FINAL_ITERATIONS, FINAL_SCHEDULE, Detector,  # noqa: E402
                                           PoseRange, train)
from ar_tracking.markerless.model import load_object_model  # noqa: E402
from ar_tracking.markerless.refine import edge_pyramid, refine_pose  # noqa: E402
from ar_tracking.markerless.scenes import SceneObject, render_frame, textured_background  # noqa: E402
from ar_tracking.markerless.tracker import ObjectTracker  # noqa: E402

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


def tool_mesh() -> trimesh.Trimesh:
    """A handle (box) with a round shaft (cylinder) and a head (box): ~500 triangles, creases and silhouettes."""
    handle = trimesh.creation.box(extents=[0.16, 0.05, 0.04]).subdivide().subdivide()
    shaft = trimesh.creation.cylinder(radius=0.012, height=0.12, sections=64)
    shaft.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    shaft.apply_translation([0.14, 0, 0])
    head = trimesh.creation.box(extents=[0.03, 0.06, 0.03]).subdivide()
    head.apply_translation([0.215, 0, 0])
    return trimesh.util.concatenate([handle, shaft, head])


class Clock:
    def __enter__(self):
        self.cpu, self.wall = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.cpu, self.wall = time.process_time() - self.cpu, time.perf_counter() - self.wall


# Rotations (model frame) that map each subject onto itself: the box's three half turns; the tool's
# handle, shaft and head are all symmetric about its long (x) axis.
HALF_TURNS = [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
SYMMETRIES = {'tool': [np.eye(3), HALF_TURNS[0]], 'box': [np.eye(3)] + HALF_TURNS}


def random_pose(rng: np.random.Generator) -> np.ndarray:
    """T_camera_model inside the detection range of main(): 0.9-2.3 m, within 25 degrees of the reference
    orientation out of plane, any roll, the object anywhere in the middle of the image."""
    d = rng.uniform(0.9, 2.3)
    R = matrix_from_rpy(*np.radians([30 + rng.uniform(-25, 25), 30 + rng.uniform(-25, 25), rng.uniform(-180, 180)]))
    return make_transform(R, [rng.uniform(-0.1, 0.1) * d, rng.uniform(-0.08, 0.08) * d, d])


def detection_trials(model, detector, background, trials: int = 10):
    """Median CPU s, poses found, wrong poses reported, the found ones' rotation errors (deg), the scenes and
    their poses, over random poses of the range."""
    rng = np.random.default_rng(1)
    cpu, found, wrong, rotation_errors, scenes, poses = [], 0, 0, [], [], []
    for _ in range(trials):
        T = random_pose(rng)
        poses.append(T)
        d = T[2, 3]
        frame = render_frame(CAMERA, [SceneObject(model.vertices, model.faces, T)], background, rng=rng)
        scenes.append(frame)
        with Clock() as clock:
            result = detector.detect(edge_pyramid(frame))
        cpu.append(clock.cpu)
        if result is None:
            continue
        if np.linalg.norm(result.T_camera_model[:3, 3] - T[:3, 3]) < 0.01 * d:
            found += 1
            rotation_errors.append(min(rotation_angle_deg(result.T_camera_model[:3, :3].T @ T[:3, :3] @ S)
                                       for S in SYMMETRIES[model.name]))
        else:
            wrong += 1
    return float(np.median(cpu)), found, wrong, rotation_errors, scenes, poses


def refined_from_truth(model, scenes: list, poses: list) -> tuple:
    """Each scene refined from its true pose with a detection's last passes: how many end more than 1 % of the
    distance off, and the worst, % of the distance. What the edges make of the truth, whatever the search."""
    errors = []
    for frame, T in zip(scenes, poses):
        result = refine_pose(model, CAMERA, edge_pyramid(frame), T, schedule=FINAL_SCHEDULE,
                             iterations=FINAL_ITERATIONS)
        errors.append(np.linalg.norm(result.T_camera_model[:3, 3] - T[:3, 3]) / T[2, 3] * 100)
    return int(np.sum(np.array(errors) > 1)), float(np.max(errors))


def tracking_trials(model, detector, background, poses: list, frames: int = 20):
    """What the node does from ``poses``, each then moving 1.5 mm and 0.3 deg a frame (a random
    direction and axis): the tracker detects, confirms and tracks. Sequences locked (any frame tracked), the
    median frame of the first lock, frames tracked, and of them the frames and the sequences tracked more than
    1 % of the distance off."""
    rng = np.random.default_rng(2)
    locked, first_locks, tracked, off, sequences_off = 0, [], 0, 0, 0
    for T in poses:
        axis, step = rng.normal(size=3), rng.normal(size=3)
        dR = rotvec_to_matrix(np.radians(0.3) * axis / np.linalg.norm(axis))
        step *= 0.0015 / np.linalg.norm(step)
        tracker = ObjectTracker(model, CAMERA, detector)
        tracked_here, off_here = [], 0
        for k in range(frames):
            frame = render_frame(CAMERA, [SceneObject(model.vertices, model.faces, T)], background, rng=rng)
            state = tracker.update(edge_pyramid(frame))
            if state.state == 'tracking':
                tracked_here.append(k)
                off_here += np.linalg.norm(state.T_camera_model[:3, 3] - T[:3, 3]) > 0.01 * T[2, 3]
            T = make_transform(dR @ T[:3, :3], T[:3, 3] + step)
        locked += bool(tracked_here)
        first_locks += tracked_here[:1]
        tracked += len(tracked_here)
        off += int(off_here)
        sequences_off += off_here > 0
    return locked, (float(np.median(first_locks)) if first_locks else float('nan')), tracked, off, sequences_off


def false_detections(detector, frames: int = 10) -> int:
    """How many frames of bare textured background (no object) the detector reports a pose in."""
    return sum(detector.detect(edge_pyramid(textured_background(CAMERA, seed=k).astype(np.uint8))) is not None
               for k in range(frames))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=10,
                        help='random poses per subject and object-free frames (default 10); more for a tighter rate')
    trials = parser.parse_args().trials
    cv2.setNumThreads(1)
    path = os.path.join(tempfile.mkdtemp(), 'tool.stl')
    tool_mesh().export(path)
    model = load_object_model(path, units='m')
    print(f'model: {len(model.faces)} triangles, {len(model.edge_points)} candidate edges; one thread')
    background = textured_background(CAMERA)
    frames, truth = [], []
    for k in range(120):
        T = make_transform(matrix_from_rpy(0.6 + 0.004 * k, 0.5, 0.3 + 0.003 * k), [0.0005 * k, -0.0003 * k, 0.8])
        frames.append(render_frame(CAMERA, [SceneObject(model.vertices, model.faces, T)], background,
                                   rng=np.random.default_rng(k)))
        truth.append(T)
    with Clock() as clock:
        warm_up = ObjectTracker(model, CAMERA)
        warm_up.init_pose(truth[0])
        warm_up.update(edge_pyramid(frames[0]))
    print(f'first refinement (compiles the kernels unless cached): {clock.wall:.2f} s')
    tracker = ObjectTracker(model, CAMERA)
    tracker.init_pose(truth[0])
    errors = []
    with Clock() as clock:
        for frame, T in zip(frames, truth):
            state = tracker.update(edge_pyramid(frame))
            if state.T_camera_model is not None:
                errors.append(np.linalg.norm(state.T_camera_model[:3, 3] - T[:3, 3]) * 1000)
    print(f'tracking 640x480: {len(frames) / clock.cpu:.0f} frames/s CPU ({len(frames) / clock.wall:.0f} wall), '
          f'target >= 60; median position error {np.median(errors):.2f} mm, {len(errors)}/{len(frames)} tracked')

    pose_range = PoseRange(longitude_deg=(-30, 30), latitude_deg=(-30, 30), roll_deg=(-180, 180),
                           distance_m=(0.8, 2.5), reference_rpy_deg=(30, 30, 0))
    box_path = os.path.join(os.path.dirname(path), 'box.stl')
    trimesh.creation.box(extents=[0.2, 0.15, 0.1]).export(box_path)
    for subject in (model, load_object_model(box_path, units='m')):
        with Clock() as clock:
            shape = train(subject, CAMERA, pose_range, progress=False)
            detector = Detector(subject, CAMERA, shape, DETECT_MIN_SCORE)
        detector.detect(edge_pyramid(frames[0]))   # the timed trials start with the kernels compiled
        print(f'training {subject.name}: {len(shape.views)} views -> {detector.n_templates} templates in '
              f'{clock.cpu:.2f} s CPU')
        detect_s, found, wrong, rotation_errors, scenes, poses = detection_trials(subject, detector, background, trials)
        print(f'detection of {subject.name} over the full range, min score {DETECT_MIN_SCORE:g} (the node\'s): '
              f'median {detect_s:.3f} s CPU per image (target <= 0.3 s); {found}/{trials} found within 1 % of the '
              f'distance, {wrong} wrong poses, {trials - found - wrong} no pose; rotation error of those found '
              f'median {np.median(rotation_errors):.1f} deg, max {np.max(rotation_errors):.1f} deg; '
              f'{false_detections(detector, trials)}/{trials} frames without the object give a pose')
        truth_off, truth_worst = refined_from_truth(subject, scenes, poses)
        print(f'  refined from the true poses: {truth_off}/{trials} end more than 1 % of the distance off (worst '
              f'{truth_worst:.2f} %)')
        locked, first_lock, tracked, off, sequences_off = tracking_trials(subject, detector, background, poses)
        print(f'  the node\'s tracker on those poses moving 1.5 mm and 0.3 deg a frame, 20 frames: {locked}/{trials} '
              f'locked (first lock median frame {first_lock:.0f}, the first is 0); {tracked} frames tracked, '
              f'{off} of them more than 1 % of the distance off, in {sequences_off} of the sequences')
        for label, other in (('min score 0.5 (the Detector\'s default)', Detector(subject, CAMERA, shape)),
                             (f'effort thorough (twice the matches at every stage), min score {DETECT_MIN_SCORE:g}',
                              Detector(subject, CAMERA, shape, DETECT_MIN_SCORE, effort='thorough'))):
            other_s, other_found, other_wrong, *_ = detection_trials(subject, other, background, trials)
            print(f'  {label}: median {other_s:.3f} s CPU, {other_found}/{trials} found, {other_wrong} wrong poses')

    # Baseline (on the last subject, the box): matchTemplate of each trained view's edge template on the Canny
    # image at 10-degree roll steps and 6 scales over 0.8-2.5 m, i.e. the same pose range searched exhaustively.
    n_roll = 36
    scales = shape.distance_m / np.geomspace(0.8, 2.5, 6)
    with Clock() as clock:
        edges = cv2.Canny(scenes[0], 40, 120).astype(np.float32)
        coarse = shape.pose_range.view_angles()
        for view in (v for v in shape.views if np.abs(np.array(coarse) - v.angles_deg).max(axis=1).min() < 1e-6):
            for s in scales:
                for r in np.linspace(0, 2 * np.pi, n_roll, endpoint=False):
                    c, si = np.cos(r), np.sin(r)
                    q = (view.offsets_px * s) @ np.array([[c, si], [-si, c]])
                    size = int(np.ceil(np.abs(q).max())) * 2 + 3
                    if size >= min(edges.shape):
                        continue
                    template = np.zeros((size, size), np.float32)
                    ij = np.rint(q + size // 2).astype(int)
                    template[ij[:, 1], ij[:, 0]] = 1
                    cv2.matchTemplate(edges, template, cv2.TM_CCORR)
    print(f'baseline cv2.matchTemplate: {clock.cpu:.2f} s CPU per image for {len(coarse)} views x {n_roll} '
          f'rolls x {len(scales)} scales; ours is {clock.cpu / detect_s:.1f}x faster')


if __name__ == '__main__':
    main()
