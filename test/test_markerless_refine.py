"""Accuracy of the edge-based 6-DoF refinement on rendered frames with noise and lighting changes.

Truth is the pose the frame was rendered at (simulator rasteriser). Thresholds are the
acceptance figures of issue 6.
"""
import numpy as np
import pytest
import trimesh

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, rotation_angle_deg, rotvec_to_matrix
from ar_tracking.markerless.model import load_object_model
from ar_tracking.markerless.detect import FINAL_ITERATIONS, FINAL_SCHEDULE
from ar_tracking.markerless.edges import sample_visible
from ar_tracking.markerless.refine import (SEPARATION_PX, _limbs, _nearest_edges, edge_pyramid, refine_pose,
                                           search_edges)
from ar_tracking.markerless.scenes import (Lighting, SceneObject, box_mesh, occluder_texture, render_frame,
                                           textured_background)
from ar_tracking.markerless.tracker import ObjectTracker

PAL = CameraModel.from_intrinsics(720, 576, 800.0, 800.0, 359.5, 287.5, D=(-0.05, 0.02, 0, 0, 0))
VGA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
BOX_SIZE = (0.2, 0.15, 0.1)
MIN_SCORE = 0.5


@pytest.fixture(scope='module')
def box(tmp_path_factory):
    path = tmp_path_factory.mktemp('models') / 'box.stl'
    trimesh.Trimesh(*box_mesh(BOX_SIZE)).export(path)
    return load_object_model(path, units='m')


def perturbed(T, rng, trans_m=0.01, rot_deg=2.0):
    axis = rng.normal(size=3)
    axis *= np.radians(rot_deg) / np.linalg.norm(axis)
    return make_transform(rotvec_to_matrix(axis) @ T[:3, :3], T[:3, 3] + rng.normal(size=3) * trans_m / np.sqrt(3))


@pytest.mark.parametrize('distance_m', [1.0, 1.3, 1.5, 2.0])
def test_distance_from_camera_within_half_a_percent(box, distance_m):
    rng = np.random.default_rng(int(distance_m * 10))
    background = textured_background(PAL)
    errors = []
    for k, (gain, gamma) in enumerate([(1.0, 1.0), (0.6, 1.6), (1.3, 0.7)]):
        R = matrix_from_rpy(0.4 + 0.1 * k, 0.6, 0.3 * k)
        T = make_transform(R, [0.04 * k, -0.03, 0.0])
        T[2, 3] = np.sqrt(distance_m ** 2 - T[0, 3] ** 2 - T[1, 3] ** 2)
        frame = render_frame(PAL, [SceneObject(*box_mesh(BOX_SIZE), T)], background, Lighting(gain=gain, gamma=gamma),
                             noise_sigma=3.0, rng=rng)
        result = refine_pose(box, PAL, edge_pyramid(frame, 4), perturbed(T, rng, 0.005 * distance_m, 1.5),
                             schedule=((2, 6), (1, 6), (0, 4), (0, 2)))
        assert result.score >= MIN_SCORE
        errors.append(np.linalg.norm(result.T_camera_model[:3, 3]) / distance_m - 1)
    print(f'distance {distance_m} m: errors {np.round(np.array(errors) * 100, 3).tolist()} %')
    assert np.max(np.abs(errors)) <= 0.005, errors


def test_rotation_between_three_positions_within_a_degree(box):
    """The object turns 34 then 65 degrees about a tilted axis; each rest position is measured while tracking."""
    rng = np.random.default_rng(5)
    background = textured_background(VGA, seed=3)
    base = matrix_from_rpy(0.5, 0.3, 0.0)
    axis = np.array([0.2, 1.0, 0.3]) / np.linalg.norm([0.2, 1.0, 0.3])
    angles_deg = [0.0, 34.0, 99.0]
    poses = [make_transform(rotvec_to_matrix(axis * np.radians(a)) @ base, [0.02, -0.01, 1.2]) for a in angles_deg]
    tracker = ObjectTracker(box, VGA)
    tracker.init_pose(perturbed(poses[0], rng))
    estimates = []
    for k, T in enumerate(poses):
        start = angles_deg[max(k - 1, 0)]
        # Move between the rest positions in ~2-degree steps, as a real sequence would.
        for a in np.linspace(start, angles_deg[k], max(2, int(abs(angles_deg[k] - start) / 2)))[1:] if k else [0.0]:
            Ts = make_transform(rotvec_to_matrix(axis * np.radians(a)) @ base, T[:3, 3])
            frame = render_frame(VGA, [SceneObject(*box_mesh(BOX_SIZE), Ts)], background,
                                 Lighting(gain=0.8 + 0.004 * a), noise_sigma=2.0, rng=rng)
            state = tracker.update(edge_pyramid(frame, 4))
            assert state.state == 'tracking'
        estimates.append(state.T_camera_model)
    for (i, j) in [(0, 1), (1, 2)]:
        measured = rotation_angle_deg(estimates[i][:3, :3].T @ estimates[j][:3, :3])
        print(f'rotation {angles_deg[j] - angles_deg[i]:g} deg measured {measured:.3f} deg')
        assert abs(measured - (angles_deg[j] - angles_deg[i])) <= 1.0, (i, j, measured)


def _occluder_for(fraction, T_box, background):
    """A textured plate in front of the box, slid in from the left until it hides ``fraction`` of the silhouette."""
    plate = trimesh.creation.box(extents=[0.4, 0.4, 0.002])
    V, F = np.asarray(plate.vertices), np.asarray(plate.faces)
    texture = occluder_texture(VGA)
    _, (full,) = render_frame(VGA, [SceneObject(*box_mesh(BOX_SIZE), T_box)], background, noise_sigma=0,
                              supersample=1, return_masks=True)
    lo, hi = -0.45, 0.0
    for _ in range(14):
        x = 0.5 * (lo + hi)
        occ = SceneObject(V, F, make_transform(np.eye(3), [x, 0.0, 0.4]), texture=texture)
        _, (seen, _) = render_frame(VGA, [SceneObject(*box_mesh(BOX_SIZE), T_box), occ], background, noise_sigma=0,
                                    supersample=1, return_masks=True)
        hidden = 1 - seen.sum() / full.sum()
        lo, hi = (x, hi) if hidden < fraction else (lo, x)
    return occ


OCCLUSION_CASES = [  # hidden fraction of the silhouette, max median error (mm, degrees): issue 6
    (0.15, 1.0, 0.5),
    (0.30, 2.0, 1.0),
    (0.40, 4.0, 2.0),
]


def test_occlusion_by_a_textured_plate(box):
    background = textured_background(VGA, seed=7)
    T_box = make_transform(matrix_from_rpy(0.5, 0.5, 0.2), [0.0, 0.0, 0.5])
    median_scores = []
    for fraction, max_mm, max_deg in OCCLUSION_CASES:
        rng = np.random.default_rng(int(fraction * 100))
        occluder = _occluder_for(fraction, T_box, background)
        tracker = ObjectTracker(box, VGA, min_score=0.2)
        tracker.init_pose(perturbed(T_box, rng, 0.005, 1.0))
        t_err, r_err, scores = [], [], []
        for k in range(8):
            T = T_box.copy()
            T[:3, 3] += [0.002 * np.sin(k), 0.002 * np.cos(k), 0.0]
            frame = render_frame(VGA, [SceneObject(*box_mesh(BOX_SIZE), T), occluder], background,
                                 Lighting(gain=1.0 + 0.1 * np.sin(k)), noise_sigma=2.0, rng=rng)
            state = tracker.update(edge_pyramid(frame, 4))
            t_err.append(np.linalg.norm(state.T_camera_model[:3, 3] - T[:3, 3]) * 1000)
            r_err.append(rotation_angle_deg(state.T_camera_model[:3, :3].T @ T[:3, :3]))
            scores.append(state.score)
        print(f'occlusion {fraction:.0%}: median {np.median(t_err):.2f} mm, {np.median(r_err):.3f} deg, '
              f'score {np.median(scores):.3f}')
        assert np.median(t_err) <= max_mm and np.median(r_err) <= max_deg, (fraction, np.median(t_err),
                                                                             np.median(r_err))
        median_scores.append(np.median(scores))
    # The score is the fraction of model edge points matched: it falls as the occluder hides more.
    assert all(a > b for a, b in zip(median_scores, median_scores[1:])), median_scores


def test_still_object_tracks_as_well_as_a_moving_one(box):
    background = textured_background(VGA, seed=11)
    errors = {}
    for motion in ('still', 'moving'):
        rng = np.random.default_rng(0)
        T0 = make_transform(matrix_from_rpy(0.4, 0.5, 0.1), [0.0, 0.0, 1.0])
        tracker = ObjectTracker(box, VGA)
        tracker.init_pose(perturbed(T0, rng))
        e = []
        for k in range(15):
            T = T0.copy()
            if motion == 'moving':
                T[:3, 3] += [0.004 * k, -0.002 * k, 0.003 * k]
            frame = render_frame(VGA, [SceneObject(*box_mesh(BOX_SIZE), T)], background, noise_sigma=2.0, rng=rng)
            state = tracker.update(edge_pyramid(frame, 4))
            e.append(np.linalg.norm(state.T_camera_model[:3, 3] - T[:3, 3]) * 1000)
        errors[motion] = np.median(e[3:])
    print(f'median position error: still {errors["still"]:.3f} mm, moving {errors["moving"]:.3f} mm')
    assert errors['still'] <= max(1.5 * errors['moving'], 1.0), errors
    assert errors['still'] <= 2.0, errors


def test_distance_of_a_thin_flange_seen_from_afar():
    """The demo's tool (a thin flange with rounded rims on a shaft) at 1.3-1.75 m on a plain floor: the
    flange's near rim runs a pixel or two inside its outline, the cylinders' outlines are limb-darkened.
    Refined from the true pose, the distance stays within the issue's half a percent (median)."""
    from pathlib import Path

    camera = CameraModel.from_intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    tool = load_object_model(Path(__file__).parents[1] / 'bags' / 'meshes' / 'tool.stl', units='m')
    floor = np.full((camera.height, camera.width), 120.0, np.float32)
    rng = np.random.default_rng(0)
    errors = []
    for k in range(12):
        R = matrix_from_rpy(*np.radians([180 + rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-30, 30)]))
        T = make_transform(R, [0.0, 0.0, 1.3 + 0.04 * k])
        T[:3, 3] -= R @ tool.reference_point
        frame = render_frame(camera, [SceneObject(tool.vertices, tool.faces, T, albedo=0.4)], floor, rng=rng)
        result = refine_pose(tool, camera, edge_pyramid(frame), T, schedule=((0, 3), (0, 3), (0, 2), (0, 1), (0, 1)),
                             iterations=12)
        errors.append(np.linalg.norm(result.T_camera_model[:3, 3]) / np.linalg.norm(T[:3, 3]) - 1)
    print(f'thin flange: distance errors {np.round(np.array(errors) * 100, 2).tolist()} %')
    assert np.median(np.abs(errors)) <= 0.005, errors


@pytest.fixture(scope='module')
def shaft(tmp_path_factory):
    """A round shaft of the bench tool's radius (12 mm), 0.3 m long along the model's x."""
    cylinder = trimesh.creation.cylinder(radius=0.012, height=0.3, sections=256)
    cylinder.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    path = tmp_path_factory.mktemp('models') / 'shaft.stl'
    cylinder.export(path)
    return load_object_model(path, units='m')


def _shaft_scene(model, distance_m, floor):
    """The shaft across the image at ``distance_m`` on a plain floor of grey ``floor``, lit by the scenes' default
    light: its pose and the frame."""
    T = make_transform(np.eye(3), [0.0, 0.0, distance_m])
    return T, render_frame(VGA, [SceneObject(model.vertices, model.faces, T)],
                           np.full((VGA.height, VGA.width), floor, np.float32), rng=np.random.default_rng(0))


def _limb_edges(model, distance_m, floor, step_only):
    """Per limb sample of the middle of the shaft's scene (``_shaft_scene``): whether it is the dark limb (the
    lower: its normal faces away from the light, shaded at the ambient's 71), whether an edge was found, and the
    nearest one's offset into the shaft. ``step_only``: the same for every sample (None: no mask)."""
    T, frame = _shaft_scene(model, distance_m, floor)
    samples = sample_visible(model, VGA, T, 3.0)
    samples = samples.subset(~model.edge_is_crease[samples.edge_index] & (np.abs(samples.pixels[:, 0] - VGA.cx) < 60))
    offsets, found = search_edges(edge_pyramid(frame)[0], samples, 3,
                                  step_only=None if step_only is None else np.full(len(samples), step_only))
    nearest = np.argmin(np.where(found, np.abs(offsets), np.inf), axis=1)
    rows = np.arange(len(samples))
    inward = np.sign((VGA.cy - samples.pixels[:, 1]) * samples.normals[:, 1])
    return samples.pixels[:, 1] > VGA.cy, found[rows, nearest], offsets[rows, nearest] * inward


@pytest.mark.parametrize('distance_m, floor', [(1.5, 71.0), (2.0, 71.0), (2.0, 60.0)])
def test_a_dark_limbs_shading_is_no_edge(shaft, distance_m, floor):
    """The dark limb of a round shaft on a floor of its own shade shows no contour; the shading ramp inside it
    peaks 1-2 px in, broader than a step. The full-resolution search for a fit, which marks the limbs' samples
    step_only, takes none of those peaks, and keeps every edge of the lit limb where it was; unmarked samples
    are searched as before."""
    dark, found, inward = _limb_edges(shaft, distance_m, floor, step_only=None)
    assert np.all(found[dark]) and np.median(inward[dark]) > 1.0
    _, unmarked_found, unmarked_inward = _limb_edges(shaft, distance_m, floor, step_only=False)
    np.testing.assert_array_equal(unmarked_found, found)
    np.testing.assert_array_equal(unmarked_inward, inward)
    dark, step_found, step_inward = _limb_edges(shaft, distance_m, floor, step_only=True)
    assert not np.any(step_found[dark] & (step_inward[dark] > 0.5))
    np.testing.assert_array_equal(step_found[~dark], found[~dark])
    np.testing.assert_allclose(step_inward[~dark], inward[~dark])


def test_a_dark_limbs_contour_against_a_brighter_floor_is_kept(shaft):
    """Against a floor brighter than its shade the dark limb's contour is a step, and the search for a fit finds
    it on (almost) every sample as the plain search does."""
    dark, found, _ = _limb_edges(shaft, 1.5, 120.0, step_only=None)
    _, step_found, _ = _limb_edges(shaft, 1.5, 120.0, step_only=True)
    assert np.count_nonzero(step_found[dark]) >= 0.9 * np.count_nonzero(found[dark])


def test_distance_of_the_bench_tool_within_half_a_percent(bench_markerless, tmp_path):
    """The bench's tool (a handle, a 12 mm shaft and a head; grazing light, mid-grey textured floor) at the
    issue's 1.0, 1.3, 1.5 and 2.0 m in ten random orientations each, refined from the true pose as a detection's
    last passes do: the median distance error within the issue's 0.5 % at each, and no pose beyond the bench's
    1 % (found). Fitting the dark limbs' shading ramps, the refinement put the tool up to 1.3 % off at 2 m on
    these frames (4 % on others)."""
    path = tmp_path / 'tool.stl'
    bench_markerless.tool_mesh().export(path)
    tool = load_object_model(path, units='m')
    camera = bench_markerless.CAMERA
    background = textured_background(camera)
    rng = np.random.default_rng(0)
    errors = {}
    for distance_m in (1.0, 1.3, 1.5, 2.0):
        errors[distance_m] = []
        for _ in range(10):
            R = matrix_from_rpy(*np.radians([30 + rng.uniform(-25, 25), 30 + rng.uniform(-25, 25),
                                             rng.uniform(-180, 180)]))
            T = make_transform(R, -R @ tool.reference_point + [0.0, 0.0, distance_m])
            frame = render_frame(camera, [SceneObject(tool.vertices, tool.faces, T)], background, rng=rng)
            result = refine_pose(tool, camera, edge_pyramid(frame), T, schedule=FINAL_SCHEDULE,
                                 iterations=FINAL_ITERATIONS)
            found = result.T_camera_model[:3, :3] @ tool.reference_point + result.T_camera_model[:3, 3]
            errors[distance_m].append(abs(np.linalg.norm(found) / distance_m - 1))
    print('bench tool, distance error median / max %: ' + ', '.join(
        f'{d:g} m {np.median(e) * 100:.3f} / {np.max(e) * 100:.2f}' for d, e in errors.items()))
    for distance_m, e in errors.items():
        assert np.median(e) <= 0.005 and np.max(e) <= 0.01, (distance_m, e)


def test_fit_statistics_are_of_the_edges_the_fit_takes(shaft):
    """At the true pose of the shaft 3 m away on a floor of its dark limb's shade, the residual (and with it the
    covariance) comes from the edges the fit takes: the dark limb's shading ramps, found 1.3-1.5 px inside its
    contour, count for the score (the shaft is there) but claim nothing on the pose."""
    T, frame = _shaft_scene(shaft, 3.0, 71.0)
    pyramid = edge_pyramid(frame)
    result = refine_pose(shaft, VGA, pyramid, T, schedule=())
    samples = sample_visible(shaft, VGA, T, 3.0, 500, None, SEPARATION_PX)
    rms = {}
    for label, step_only in (('every edge', None), ('step-like on the limbs', _limbs(shaft, samples))):
        offset, _, matched = _nearest_edges(pyramid[0], samples, step_only)
        rms[label] = float(np.sqrt(np.mean(offset[matched] ** 2)))
    print(f'shaft at its true pose: score {result.score:.2f}, residual {result.residual_px:.3f} px; RMS of {rms}')
    assert result.score > 0.9
    assert result.residual_px == pytest.approx(rms['step-like on the limbs'])
    assert rms['step-like on the limbs'] < 0.5 * rms['every edge']
