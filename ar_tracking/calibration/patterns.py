"""Calibration boards and their detection in one image (chessboard, ChArUco, circle grid)."""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.calibration import CalibrationError

PATTERNS = ('chessboard', 'charuco', 'circles')
# Corner refinement window of cv2.cornerSubPix, as OpenCV's calibration sample uses.
SUBPIX_WINDOW = (11, 11)
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)


@dataclass(frozen=True)
class BoardSpec:
    """A planar target. cols/rows count inner corners (chessboard), circles (circles) or squares (charuco)."""
    pattern: str
    cols: int
    rows: int
    square_m: float
    marker_m: float | None = None
    dictionary: str = 'DICT_5X5_100'

    def __post_init__(self):
        if self.pattern not in PATTERNS:
            raise CalibrationError(f'pattern {self.pattern!r} is not one of {PATTERNS}')
        if self.cols < 2 or self.rows < 2:
            raise CalibrationError(f'a {self.pattern} needs at least 2x2 features, got {self.cols}x{self.rows}')
        if not self.square_m > 0:
            raise CalibrationError(f'square size {self.square_m} m is not positive')
        if self.pattern == 'charuco':
            if self.marker_m is None or not 0 < self.marker_m < self.square_m:
                raise CalibrationError(
                    f'a ChArUco board needs --marker between 0 and the square size {self.square_m} m, '
                    f'got {self.marker_m}')
            if not hasattr(cv2.aruco, self.dictionary):
                raise CalibrationError(f'unknown ArUco dictionary {self.dictionary!r}')

    def object_points(self) -> np.ndarray:
        """(N, 3) board points in metres, z = 0, in the order detect() returns them (all ids for ChArUco)."""
        if self.pattern == 'charuco':
            return np.asarray(self.charuco_board().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
        grid = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.square_m
        return np.hstack([grid, np.zeros((grid.shape[0], 1))])

    def charuco_board(self):
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_m, self.marker_m, dictionary)

    @property
    def min_points(self) -> int:
        # A partial ChArUco view still constrains the homography; 6 corners keep it well posed.
        return 6 if self.pattern == 'charuco' else self.cols * self.rows


@dataclass
class Detection:
    """The board found in one view: matching image and object points, and how blurred the view is."""
    name: str
    image_points: np.ndarray   # (N, 2) px
    object_points: np.ndarray  # (N, 3) m
    ids: np.ndarray            # (N,) feature ids, stable across views
    blur_px: float


def edge_width_px(gray: np.ndarray, points: np.ndarray) -> float:
    """Width of the board's edges in px: contrast over the steepest gradient, inside the board's hull.

    For a step blurred by a Gaussian of sigma s this is about 2.5 s, whatever the pattern,
    so one threshold rejects blurred chessboard, ChArUco and circle views alike.
    """
    mask = np.zeros(gray.shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, cv2.convexHull(points.astype(np.int32)), 1)
    inside = mask > 0
    image = gray.astype(np.float32)
    # Sobel 3x3 sums 8x the central difference.
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    values = image[inside]
    steepest = float(np.percentile(np.hypot(gx, gy)[inside], 99))
    contrast = float(np.percentile(values, 95) - np.percentile(values, 5))
    return contrast / steepest if steepest > 0 else float('inf')


def to_gray(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


def detect(image: np.ndarray, board: BoardSpec, name: str = '') -> Detection | None:
    """Find the board with subpixel features; None where it is not (fully, for grids) visible."""
    gray = to_gray(image)
    if board.pattern == 'chessboard':
        found, corners = cv2.findChessboardCorners(
            gray, (board.cols, board.rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not found:
            return None
        corners = cv2.cornerSubPix(gray, corners, SUBPIX_WINDOW, (-1, -1), SUBPIX_CRITERIA)
        ids = np.arange(board.cols * board.rows)
    elif board.pattern == 'circles':
        found, corners = cv2.findCirclesGrid(gray, (board.cols, board.rows), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        if not found:
            return None
        ids = np.arange(board.cols * board.rows)
    else:
        corners, charuco_ids, _, _ = cv2.aruco.CharucoDetector(board.charuco_board()).detectBoard(gray)
        if charuco_ids is None or len(charuco_ids) < board.min_points:
            return None
        ids = charuco_ids.reshape(-1)
    points = corners.reshape(-1, 2).astype(np.float64)
    return Detection(name=name, image_points=points, object_points=board.object_points()[ids], ids=ids,
                     blur_px=edge_width_px(gray, points))
