"""Printed planar targets as textures with their geometry: markers, marker maps, ChArUco,
chessboards and template images.

A :class:`PlanarTexture` is an albedo image in [0, 1] plus where it lies in its target's
frame: texture coordinates (metres from the image's top-left edge, x along columns, y along
rows) map to ``origin + x * u_axis + y * v_axis``. Marker frames follow OpenCV's aruco
(centre of the black square, x right, y up, z out of the face); boards follow OpenCV's
board frame (top-left, x right, y down, z into the board).
"""
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from ar_tracking.errors import ArTrackingError
from ar_tracking.markers.dictionaries import APRILTAG_FAMILIES, get_dictionary


class TextureError(ArTrackingError):
    """A target that cannot be made into a texture (unknown dictionary, bad id, bad size)."""


# Texels per marker cell at the finest mip level: enough for a marker filling a 640 px view.
_PX_PER_CELL = 32


@dataclass(eq=False)
class PlanarTexture:
    image: np.ndarray                 # float32 (H, W) grey or (H, W, 3) BGR, albedo in [0, 1]
    size_m: tuple                     # (width, height) of the whole image in metres
    origin: np.ndarray                # target-frame point of the image's top-left edge
    u_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    v_axis: np.ndarray = field(default_factory=lambda: np.array([0.0, -1.0, 0.0]))
    _mips: list = field(default_factory=list, repr=False)

    def corners_target(self) -> np.ndarray:
        """(4, 3) the image's outer corners in the target frame: TL, TR, BR, BL."""
        w, h = self.size_m
        o, u, v = np.asarray(self.origin, float), self.u_axis, self.v_axis
        return np.array([o, o + w * u, o + w * u + h * v, o + h * v])

    def normal(self) -> np.ndarray:
        """The printed side's normal in the target frame (towards a viewer who reads it)."""
        n = np.cross(self.u_axis, self.v_axis)
        return -n / np.linalg.norm(n)

    def mip(self, level: int) -> np.ndarray:
        """(h, w, C + 1) float32: the texture averaged down by 2**level (area filter) with an
        all-ones coverage channel appended, ready to warp."""
        if not self._mips:
            image = np.asarray(self.image, dtype=np.float32)
            image = image[..., None] if image.ndim == 2 else image
            self._mips.append(np.ascontiguousarray(np.dstack([image, np.ones(image.shape[:2], np.float32)])))
        while len(self._mips) <= level:
            prev = self._mips[-1]
            if min(prev.shape[:2]) <= 2:
                break
            size = (max(1, prev.shape[1] // 2), max(1, prev.shape[0] // 2))
            self._mips.append(cv2.resize(prev, size, interpolation=cv2.INTER_AREA))
        return self._mips[min(level, len(self._mips) - 1)]


def aruco_dictionary(name: str):
    """cv2.aruco dictionary from 'DICT_4X4_50', '4X4_50', 'APRILTAG_36h11', ...: the marker tracker's names."""
    key = str(name)
    if not key.upper().startswith('DICT_'):
        key = 'DICT_' + key
    key = 'DICT_' + key[5:].upper()
    canonical = next((n for n in APRILTAG_FAMILIES if n.upper() == key), key)
    return get_dictionary(canonical).cv_dictionary


def marker_texture(dictionary: str, marker_id: int, size_m: float, margin_cells: float = 1.0,
                   border_bits: int = 1) -> PlanarTexture:
    """One marker: black square of side ``size_m`` with a white quiet zone of ``margin_cells`` cells."""
    d = aruco_dictionary(dictionary)
    count = d.bytesList.shape[0]
    if not 0 <= int(marker_id) < count:
        raise TextureError(f'marker id {marker_id} is outside dictionary {dictionary} (0..{count - 1})')
    if not size_m > 0:
        raise TextureError(f'marker size {size_m} m is not positive')
    image = _marker_image(int(d.markerSize), int(marker_id), _dictionary_key(dictionary), border_bits,
                          float(margin_cells))
    cells = d.markerSize + 2 * border_bits
    cell_m = size_m / cells
    side_m = size_m + 2 * margin_cells * cell_m
    half = side_m / 2
    return PlanarTexture(image, (side_m, side_m), np.array([-half, half, 0.0]))


def _dictionary_key(name):
    return str(name)


@lru_cache(maxsize=256)
def _marker_image(marker_size, marker_id, dictionary, border_bits, margin_cells):
    d = aruco_dictionary(dictionary)
    cells = marker_size + 2 * border_bits
    img = cv2.aruco.generateImageMarker(d, marker_id, cells * _PX_PER_CELL, borderBits=border_bits)
    pad = int(round(margin_cells * _PX_PER_CELL))
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    out = img.astype(np.float32) / 255.0
    out.flags.writeable = False
    return out


def marker_corners_target(size_m: float) -> np.ndarray:
    """(4, 3) the black square's corners in the marker frame, OpenCV order TL, TR, BR, BL."""
    h = size_m / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def chessboard_texture(cols: int, rows: int, square_m: float, margin_m: float | None = None) -> PlanarTexture:
    """A board of ``cols`` x ``rows`` squares (inner corners (cols-1) x (rows-1)); frame at the first inner corner."""
    if cols < 2 or rows < 2 or not square_m > 0:
        raise TextureError(f'chessboard {cols}x{rows} squares of {square_m} m: '
                           'need at least 2x2 squares of positive size')
    margin_m = square_m if margin_m is None else margin_m
    px = _PX_PER_CELL
    pad = int(round(margin_m / square_m * px))
    board = (np.indices((rows, cols)).sum(axis=0) % 2 == 1).astype(np.float32)
    img = np.kron(board, np.ones((px, px), np.float32))
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=1.0)
    origin = np.array([-square_m - margin_m, -square_m - margin_m, 0.0])
    return PlanarTexture(img, (cols * square_m + 2 * margin_m, rows * square_m + 2 * margin_m), origin,
                         v_axis=np.array([0.0, 1.0, 0.0]))


def chessboard_corners_target(cols: int, rows: int, square_m: float) -> np.ndarray:
    """Inner corners in OpenCV's order (row by row), ((cols-1)*(rows-1), 3)."""
    j, i = np.mgrid[0:rows - 1, 0:cols - 1]
    return np.stack([i.ravel() * square_m, j.ravel() * square_m, np.zeros(i.size)], axis=1)


def charuco_board(cols: int, rows: int, square_m: float, marker_m: float, dictionary: str):
    if not 0 < marker_m < square_m:
        raise TextureError(f'ChArUco marker size {marker_m} m must be positive and smaller than the square '
                           f'{square_m} m')
    return cv2.aruco.CharucoBoard((int(cols), int(rows)), float(square_m), float(marker_m),
                                  aruco_dictionary(dictionary))


def charuco_texture(cols, rows, square_m, marker_m, dictionary, margin_m=None) -> PlanarTexture:
    """OpenCV's ChArUco board image; frame = OpenCV's board frame (top-left of the squares, y down)."""
    board = charuco_board(cols, rows, square_m, marker_m, dictionary)
    margin_m = square_m / 2 if margin_m is None else margin_m
    px = _PX_PER_CELL * 2
    img = board.generateImage((cols * px, rows * px), marginSize=0, borderBits=1)
    pad = int(round(margin_m / square_m * px))
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255).astype(np.float32) / 255
    return PlanarTexture(img, (cols * square_m + 2 * margin_m, rows * square_m + 2 * margin_m),
                         np.array([-margin_m, -margin_m, 0.0]), v_axis=np.array([0.0, 1.0, 0.0]))


def image_texture(image: np.ndarray, width_m: float) -> PlanarTexture:
    """A template picture (uint8 BGR or grey) printed ``width_m`` wide; frame at its centre, x right, y up."""
    if image is None or image.size == 0:
        raise TextureError('template image is empty')
    if not width_m > 0:
        raise TextureError(f'template width {width_m} m is not positive')
    img = image.astype(np.float32) / (255.0 if image.dtype == np.uint8 else 1.0)
    height_m = width_m * img.shape[0] / img.shape[1]
    return PlanarTexture(img, (width_m, height_m), np.array([-width_m / 2, height_m / 2, 0.0]))
