"""Zhang's planar calibration through OpenCV, with rejection of blurred and near-duplicate views."""
from dataclasses import dataclass, field

import cv2
import numpy as np

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.patterns import Detection
from ar_tracking.camera.model import CameraModel

MIN_VIEWS = 3
# A view whose RMS exceeds this multiple of the median view's has a mis-refined corner
# (left02 of OpenCV's sample set: 1.2 px against a 0.19 px median) and is dropped once.
OUTLIER_VIEW_RATIO = 3.0
# Order of calibrateCameraExtended's stdDeviationsIntrinsics for the plumb_bob model.
INTRINSIC_NAMES = ('fx', 'fy', 'cx', 'cy', 'k1', 'k2', 'p1', 'p2', 'k3')
COVERAGE_CELLS = (10, 10)


@dataclass
class ViewSelection:
    used: list = field(default_factory=list)      # Detection
    rejected: list = field(default_factory=list)  # (name, reason)


@dataclass
class CalibrationReport:
    model: CameraModel
    rms_px: float
    per_view_rms_px: dict           # view name -> px
    std_dev: dict                   # intrinsic name -> one standard deviation
    coverage: float                 # fraction of image cells holding a used feature
    views_used: list
    views_rejected: list            # (name, reason)

    def to_json(self) -> dict:
        return {
            'rms': self.rms_px,
            'camera_matrix': self.model.K.tolist(),
            'distortion': self.model.D.tolist(),
            'views_used': len(self.views_used),
            'views_rejected': len(self.views_rejected),
            'rejected': [{'view': n, 'reason': r} for n, r in self.views_rejected],
            'per_view_rms': self.per_view_rms_px,
            'std_dev': self.std_dev,
            'coverage': self.coverage,
        }


def _mean_shift_px(a: Detection, b: Detection) -> float | None:
    """Mean displacement of the features two views share, None when they share too few to compare."""
    common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
    if common.size < 0.8 * min(a.ids.size, b.ids.size):
        return None
    return float(np.linalg.norm(a.image_points[ia] - b.image_points[ib], axis=1).mean())


def select_views(detections: list, image_size: tuple, max_blur_px: float = 5.0,
                 duplicate_fraction: float = 0.01) -> ViewSelection:
    """Drop blurred views, then near-duplicates (mean feature shift below a fraction of the image diagonal).

    Among near-duplicates the sharpest view is kept: a duplicate adds weight to one pose
    without adding constraint, and a blurred one adds corner error.
    """
    selection = ViewSelection()
    sharp = []
    for det in detections:
        if det.blur_px > max_blur_px:
            selection.rejected.append((det.name, f'blurred: edge width {det.blur_px:.1f} px > {max_blur_px:g} px'))
        else:
            sharp.append(det)
    duplicate_px = duplicate_fraction * float(np.hypot(*image_size))
    for det in sorted(sharp, key=lambda d: d.blur_px):
        twin = None
        for kept in selection.used:
            shift = _mean_shift_px(det, kept)
            if shift is not None and shift < duplicate_px:
                twin = (kept, shift)
                break
        if twin is None:
            selection.used.append(det)
        else:
            selection.rejected.append(
                (det.name, f'near-duplicate of {twin[0].name}: mean shift {twin[1]:.1f} px < {duplicate_px:.1f} px'))
    order = {d.name: k for k, d in enumerate(detections)}
    selection.used.sort(key=lambda d: order[d.name])
    return selection


def coverage(views: list, image_size: tuple) -> float:
    width, height = image_size
    cols, rows = COVERAGE_CELLS
    hit = np.zeros((rows, cols), bool)
    for det in views:
        u = np.clip((det.image_points[:, 0] / width * cols).astype(int), 0, cols - 1)
        v = np.clip((det.image_points[:, 1] / height * rows).astype(int), 0, rows - 1)
        hit[v, u] = True
    return float(hit.mean())


def _calibrate_once(views, image_size, fix_aspect_ratio):
    flags = cv2.CALIB_FIX_ASPECT_RATIO if fix_aspect_ratio else 0
    # With FIX_ASPECT_RATIO OpenCV keeps the fx/fy of the initial matrix: 1.
    object_points = [v.object_points.astype(np.float32).reshape(-1, 1, 3) for v in views]
    image_points = [v.image_points.astype(np.float32).reshape(-1, 1, 2) for v in views]
    rms, K, D, _, _, std_intrinsics, _, per_view = cv2.calibrateCameraExtended(
        object_points, image_points, tuple(int(s) for s in image_size), np.eye(3), np.zeros(5), flags=flags)
    return float(rms), K, D.reshape(-1)[:5], std_intrinsics.reshape(-1), per_view.reshape(-1)


def _too_few(selection: ViewSelection) -> CalibrationError:
    reasons = '; '.join(f'{n}: {r}' for n, r in selection.rejected) or 'none'
    return CalibrationError(f'{len(selection.used)} usable view(s), need at least {MIN_VIEWS} '
                            f'({len(selection.rejected)} rejected: {reasons})')


def calibrate(selection: ViewSelection, image_size: tuple, fix_aspect_ratio: bool = False,
              camera_name: str = 'camera', outlier_view_ratio: float = OUTLIER_VIEW_RATIO) -> CalibrationReport:
    """Zhang's method (cv2.calibrateCameraExtended, plumb_bob) on the selected views.

    Views with an outlying reprojection error are rejected and the rest recalibrated once.
    """
    if len(selection.used) < MIN_VIEWS:
        raise _too_few(selection)
    result = _calibrate_once(selection.used, image_size, fix_aspect_ratio)
    per_view = result[4]
    limit = outlier_view_ratio * float(np.median(per_view))
    outliers = [k for k, e in enumerate(per_view) if e > limit]
    if outliers and len(selection.used) - len(outliers) >= MIN_VIEWS:
        selection = ViewSelection(
            used=[v for k, v in enumerate(selection.used) if k not in outliers],
            rejected=selection.rejected + [
                (selection.used[k].name, f'outlier: view RMS {per_view[k]:.2f} px > {outlier_view_ratio:g} x median')
                for k in outliers])
        result = _calibrate_once(selection.used, image_size, fix_aspect_ratio)
    rms, K, D, std, per_view = result
    views = selection.used
    model = CameraModel(width=int(image_size[0]), height=int(image_size[1]), K=K, D=D, camera_name=camera_name)
    return CalibrationReport(
        model=model, rms_px=rms,
        per_view_rms_px={v.name: float(e) for v, e in zip(views, per_view)},
        std_dev={name: float(std[k]) for k, name in enumerate(INTRINSIC_NAMES)},
        coverage=coverage(views, image_size),
        views_used=[v.name for v in views], views_rejected=list(selection.rejected))
