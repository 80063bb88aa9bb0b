"""Compile the package's numba kernels ahead of use: ``python -m ar_tracking.compile_kernels``.

The rasteriser's, the markerless refinement's and detection's inner loops are compiled on first
use and cached on disk (numba's cache, beside the modules or in the user's cache directory). A
first use costs tens of seconds on a slow machine: a node would stall on its first frame and a test
that waits for a node's output would time out. The set-up (``make``) runs this once after
installing. It runs the real code paths on a small rendered scene (a non-convex model detected,
then tracked with its motion prior), so every kernel is compiled for the argument types it meets.
"""
import tempfile
import time
from pathlib import Path


def main() -> None:
    import numpy as np
    import trimesh

    from ar_tracking.camera.model import CameraModel
    from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
    from ar_tracking.markerless.detect import Detector, PoseRange, train
    from ar_tracking.markerless.model import load_object_model
    from ar_tracking.markerless.scenes import SceneObject, render_frame, textured_background
    from ar_tracking.markerless.tracker import MultiTracker, ObjectTracker

    start = time.perf_counter()
    camera = CameraModel.from_intrinsics(320, 240, 300.0, 300.0, 159.5, 119.5)
    # Two boxes side by side: non-convex, so the self-occlusion z-buffer runs too.
    mesh = trimesh.util.concatenate([trimesh.creation.box(extents=[0.1, 0.06, 0.04]),
                                     trimesh.creation.box(extents=[0.04, 0.04, 0.08]).apply_translation([0.07, 0, 0])])
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'kernels.stl'
        mesh.export(path)
        model = load_object_model(path, units='m')
    pose_range = PoseRange(longitude_deg=(-10, 10), latitude_deg=(-10, 10), roll_deg=(-180, 180),
                           distance_m=(0.5, 0.7), reference_rpy_deg=(30, 30, 0))
    detector = Detector(model, camera, train(model, camera, pose_range, progress=False))
    background = textured_background(camera)
    tracker = MultiTracker([ObjectTracker(model, camera, detector)])
    for k in range(4):
        T = make_transform(matrix_from_rpy(*np.radians([30, 30, 2 * k])), [0.002 * k, 0, 0.6])
        tracker.update(render_frame(camera, [SceneObject(model.vertices, model.faces, T)], background,
                                    rng=np.random.default_rng(k)))
    print(f'ar_tracking: kernels compiled (or loaded from the cache) in {time.perf_counter() - start:.1f} s')


if __name__ == '__main__':
    main()
