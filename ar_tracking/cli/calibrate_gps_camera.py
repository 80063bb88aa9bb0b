"""`ar-tracking calibrate gps-camera BAG --params FILE`: GPS -> camera-world alignment with its residuals.

The bag is fused with the given fusion parameters (vision where the bag has it, else
odometry + IMU); every GPS fix is paired with the fused position at its stamp (only
vision-tracked positions when there are any), and p_world = R p_enu + t is fitted with
RANSAC. A single rotation hides a drifting heading, so the yaw is also fitted per time
segment: a spread above ``--drift-threshold-deg`` is reported as heading drift.
"""
import numpy as np

from ar_tracking.cli.main import number, png_path, print_json, warn
from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.alignment import align_gps, heading_drift
from ar_tracking.fusion.bag_replay import fuse_bag
from ar_tracking.fusion.gps import Datum, check_fix
from ar_tracking.fusion.params import load_params

# A segment's yaw needs a path this long under it: a shorter one turns GPS noise into heading.
MIN_SEGMENT_SPAN_M = 10.0


def add_arguments(parser) -> None:
    parser.add_argument('bag', help='bag with GPS fixes and the inputs of the fusion parameters')
    parser.add_argument('--params', required=True, help='fusion params file giving the camera world trajectory')
    parser.add_argument('--gps-topic', help='NavSatFix topic (default: gps_topic of the params, else /gps/fix)')
    parser.add_argument('--full-rotation', action='store_true', help='fit a 3D rotation, not only a yaw')
    parser.add_argument('--first-point-relative', action='store_true',
                        help="the course's form: positions relative to the first pair instead of centred sets")
    parser.add_argument('--inlier-threshold', type=number(0, low_open=True), default=5.0, help='RANSAC inlier distance, m (default 5)')
    parser.add_argument('--segment-s', type=number(0, low_open=True), default=60.0, help='segment length of the drift check (default 60)')
    parser.add_argument('--drift-threshold-deg', type=number(0, low_open=True), default=5.0,
                        help='segment yaw spread reported as heading drift (default 5)')
    parser.add_argument('--plot', type=png_path, metavar='PNG', help='write aligned GPS and the world trajectory here')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def paired_positions(result, fixes):
    """(stamps_s, p_enu, p_world, datum) for the fixes that fall inside the fused trajectory."""
    usable = []
    for fix in fixes:
        try:
            if fix.covariance is None:
                continue
            check_fix(fix.status, fix.latitude_deg, fix.longitude_deg, fix.altitude_m, fix.covariance)
        except ArTrackingError:
            continue
        usable.append(fix)
    if len(usable) < 4:
        raise ArTrackingError(f'{len(usable)} usable GPS fixes (of {len(fixes)}), need at least 4')
    outputs = result.outputs
    tracked = [o for o in outputs if o.source in ('vision', 'hybrid')]
    outputs = sorted(tracked or outputs, key=lambda o: o.stamp_ns)
    stamps = np.array([o.stamp_ns for o in outputs], dtype=np.int64)
    positions = np.array([o.T_world_output[:3, 3] for o in outputs])
    datum = Datum(usable[0].latitude_deg, usable[0].longitude_deg, usable[0].altitude_m)
    fix_ns = np.array([f.stamp_ns for f in usable], dtype=np.int64)
    # A fix pairs with the trajectory only where an output lies within 0.2 s on both sides.
    idx = np.searchsorted(stamps, fix_ns)
    ok = (idx > 0) & (idx < len(stamps))
    ok[ok] &= (fix_ns[ok] - stamps[idx[ok] - 1] < 2e8) & (stamps[idx[ok]] - fix_ns[ok] < 2e8)
    if np.count_nonzero(ok) < 4:
        raise ArTrackingError(f'only {np.count_nonzero(ok)} GPS fixes fall inside the fused trajectory')
    t = (fix_ns[ok] - stamps[0]) * 1e-9
    p_world = np.stack([np.interp(t, (stamps - stamps[0]) * 1e-9, positions[:, k]) for k in range(3)], axis=1)
    p_enu = np.array([datum.to_enu(f.latitude_deg, f.longitude_deg, f.altitude_m)
                      for f, keep in zip(usable, ok) if keep])
    return t, p_enu, p_world, datum


def _plot(path, p_enu, p_world, alignment):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    aligned = alignment.apply(p_enu)
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(p_world[:, 0], p_world[:, 1], label='camera world (fused)')
    ax.plot(aligned[:, 0], aligned[:, 1], '.', ms=2, label=f'GPS aligned (yaw {alignment.yaw_deg:.1f} deg)')
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.grid(True)
    ax.legend()
    fig.savefig(path, dpi=100, bbox_inches='tight')
    plt.close(fig)


def run(args) -> int:
    params = load_params(args.params)
    gps_topic = args.gps_topic or params['gps_topic'] or '/gps/fix'
    result = fuse_bag(args.bag, params, collect_gps_topic=gps_topic, desc='gps-camera')
    t, p_enu, p_world, datum = paired_positions(result, result.gps_fixes)
    yaw_only = not args.full_rotation
    alignment = align_gps(p_enu, p_world, yaw_only=yaw_only, first_point_relative=args.first_point_relative,
                          inlier_threshold_m=args.inlier_threshold)
    all_residual = np.linalg.norm(alignment.apply(p_enu) - p_world, axis=1)
    single = align_gps(p_enu, p_world, yaw_only=yaw_only, first_point_relative=args.first_point_relative,
                       inlier_threshold_m=np.inf, iterations=0)
    drift = heading_drift(t, p_enu, p_world, segment_s=args.segment_s, min_span_m=MIN_SEGMENT_SPAN_M,
                          threshold_deg=args.drift_threshold_deg)
    if len(drift.segment_yaw_deg) < 2:
        # One yaw or none has no spread: the drift this command exists to expose would pass unseen.
        duration_s = float(t[-1] - t[0])
        raise ArTrackingError(
            f'--segment-s {args.segment_s:g}: {len(drift.segment_yaw_deg)} of the '
            f'{max(1, int(np.ceil(duration_s / args.segment_s)))} segments of this {duration_s:.0f} s run have '
            f'>= 3 fixes spanning >= {MIN_SEGMENT_SPAN_M:g} m; the heading drift check needs 2 (a segment must last '
            f'long enough to cover {MIN_SEGMENT_SPAN_M:g} m and at most half the run)')
    document = {
        'datum': {'latitude_deg': datum.latitude_deg, 'longitude_deg': datum.longitude_deg,
                  'altitude_m': datum.altitude_m},
        'alignment': alignment.to_dict(),
        'residual_all_pairs_rms_m': round(float(np.sqrt(np.mean(all_residual**2))), 4),
        'single_rotation_all_pairs': single.to_dict(),
        'heading_drift': drift.to_dict(),
        'method': ('first-point-relative' if args.first_point_relative else 'umeyama') +
                  (', yaw only' if yaw_only else ', full rotation'),
    }
    if drift.drift_detected:
        document['warning'] = (f'heading drift: the segment-wise yaw spans {drift.drift_deg:.1f} deg; '
                               'one rotation cannot align this run (IMU heading drift or a wrong compass)')
    if args.plot:
        _plot(args.plot, p_enu, p_world, single)
        document['plot'] = args.plot
    if args.json:
        print_json(document)
    else:
        a = document['alignment']
        print(f'yaw {a["yaw_deg"]:.3f} deg  t {a["t"]}  inliers {a["inliers"]}/{a["pairs"]}  rms {a["rms_m"]:.3f} m')
        print(f'single rotation over all pairs: rms {document["single_rotation_all_pairs"]["rms_m"]:.3f} m')
        print(f'segment yaws {drift.to_dict()["segment_yaw_deg"]} deg, spread {drift.drift_deg:.2f} deg')
        if 'warning' in document:
            warn(args, document['warning'])
    return 0
