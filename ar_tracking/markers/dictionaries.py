"""Marker dictionaries by OpenCV name, and custom binary dictionaries from YAML.

Whatever the backend, a dictionary is named as OpenCV names it (``DICT_4X4_50`` ...
``DICT_APRILTAG_36h11``). A custom dictionary is a YAML file::

    name: course_5x5
    marker_size_bits: 5        # the inner bit grid is 5 x 5
    border_bits: 1             # black border width, in bits
    max_correction_bits: 1     # bit errors corrected on read-out
    markers:                   # id -> rows of the bit grid, top row first, 1 = white
      0: ["10011", "00000", "11010", "01101", "10100"]

The id of a marker is its key; ids need not be consecutive.
"""
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.errors import read_yaml
from ar_tracking.markers import MarkerConfigError

# AprilTag 3 family of each OpenCV AprilTag dictionary.
APRILTAG_FAMILIES = {
    'DICT_APRILTAG_16h5': 'tag16h5',
    'DICT_APRILTAG_25h9': 'tag25h9',
    'DICT_APRILTAG_36h10': 'tag36h10',
    'DICT_APRILTAG_36h11': 'tag36h11',
}


def predefined_names() -> list[str]:
    """Every predefined dictionary OpenCV knows, in OpenCV's own spelling."""
    names = [n for n in dir(cv2.aruco) if n.startswith('DICT_') and isinstance(getattr(cv2.aruco, n), int)]
    # OpenCV also exports upper-case aliases (DICT_APRILTAG_36H11); keep the documented spelling.
    by_lower = {}
    for n in names:
        if n.lower() not in by_lower or n != n.upper():
            by_lower[n.lower()] = n
    return sorted(by_lower.values())


@dataclass
class MarkerDictionary:
    """A set of coded square markers: the cv2 dictionary plus what the detectors need."""
    name: str
    cv_dictionary: object  # cv2.aruco.Dictionary
    marker_size_bits: int
    border_bits: int = 1
    # id in the dictionary (row of cv_dictionary) -> id the user gave; identity for predefined ones.
    ids: tuple = ()

    @property
    def apriltag_family(self) -> str | None:
        return APRILTAG_FAMILIES.get(self.name)

    @property
    def size(self) -> int:
        return len(self.ids)

    def marker_image(self, marker_id: int, side_px: int) -> np.ndarray:
        """The printed marker (with its black border), uint8, side_px x side_px."""
        if marker_id not in self.ids:
            raise MarkerConfigError(f'dictionary {self.name}: no marker with id {marker_id}')
        index = self.ids.index(marker_id)
        return cv2.aruco.generateImageMarker(self.cv_dictionary, index, side_px, borderBits=self.border_bits)


def get_dictionary(name: str) -> MarkerDictionary:
    """A predefined dictionary by its OpenCV name, e.g. ``DICT_4X4_50`` or ``DICT_APRILTAG_36h11``."""
    value = getattr(cv2.aruco, name, None) if name.startswith('DICT_') else None
    if not isinstance(value, int):
        raise MarkerConfigError(f'unknown marker dictionary {name!r}; OpenCV names are {", ".join(predefined_names())}'
                                ' (or give a custom dictionary YAML file)')
    cv_dict = cv2.aruco.getPredefinedDictionary(value)
    canonical = next((n for n in APRILTAG_FAMILIES if n.lower() == name.lower()), name)
    return MarkerDictionary(name=canonical, cv_dictionary=cv_dict, marker_size_bits=int(cv_dict.markerSize),
                            ids=tuple(range(cv_dict.bytesList.shape[0])))


def load_custom_dictionary(path) -> MarkerDictionary:
    """Read a custom binary dictionary (see the module docstring)."""
    path = Path(path)
    data = read_yaml(path, MarkerConfigError, 'dictionary')
    if not isinstance(data, dict) or not isinstance(data.get('markers'), dict) or not data['markers']:
        raise MarkerConfigError(f'{path}: expected a mapping with marker_size_bits and a non-empty "markers" mapping')
    bits = data.get('marker_size_bits')
    if not isinstance(bits, int) or bits < 2:
        raise MarkerConfigError(f'{path}: marker_size_bits must be an integer >= 2, got {bits!r}')
    border = data.get('border_bits', 1)
    # A border wider than the code is no printable marker, and the detector allocates for its square.
    if not isinstance(border, int) or not 1 <= border <= bits:
        raise MarkerConfigError(f'{path}: border_bits must be an integer from 1 to marker_size_bits ({bits}), '
                                f'got {border!r}')
    grids, ids = [], []
    for marker_id, rows in data['markers'].items():
        if not isinstance(marker_id, int) or marker_id < 0:
            raise MarkerConfigError(f'{path}: marker id {marker_id!r} is not a non-negative integer')
        try:
            grid = np.array([[int(c) for c in str(row)] for row in rows], dtype=np.uint8)
        except (TypeError, ValueError) as exc:
            raise MarkerConfigError(f'{path}: marker {marker_id}: rows must be strings of 0 and 1') from exc
        if grid.shape != (bits, bits) or grid.max() > 1:
            raise MarkerConfigError(f'{path}: marker {marker_id}: expected {bits} rows of {bits} bits (0/1), '
                                    f'got shape {grid.shape}')
        grids.append(grid)
        ids.append(marker_id)
    _check_distinct(path, ids, grids)
    correction = data.get('max_correction_bits', 0)
    if not isinstance(correction, int) or correction < 0:
        raise MarkerConfigError(f'{path}: max_correction_bits must be a non-negative integer')
    distance = _smallest_distance(grids)
    if correction > (distance - 1) // 2:
        # Beyond that a read-out lies as near one code as another, and every textured square reads as some id.
        raise MarkerConfigError(f'{path}: max_correction_bits {correction} is more than these codes can correct: '
                                f'the nearest two (rotations included) differ in {distance} bits, so at most '
                                f'{(distance - 1) // 2}')
    bytes_list = np.concatenate([cv2.aruco.Dictionary.getByteListFromBits(g) for g in grids], axis=0)
    cv_dict = cv2.aruco.Dictionary(bytes_list, bits, correction)
    return MarkerDictionary(name=str(data.get('name', path.stem)), cv_dictionary=cv_dict,
                            marker_size_bits=bits, border_bits=border, ids=tuple(ids))


def _check_distinct(path, ids, grids) -> None:
    """Two codes equal under some rotation would be read as each other: refuse them."""
    seen = {}
    for marker_id, grid in zip(ids, grids):
        for k in range(4):
            key = np.rot90(grid, k).tobytes()
            if key in seen and seen[key] != marker_id:
                raise MarkerConfigError(f'{path}: markers {seen[key]} and {marker_id} have the same code '
                                        f'(rotated by {90 * k} deg)')
        seen[grid.tobytes()] = marker_id


def _smallest_distance(grids) -> int:
    """The fewest bits in which a code differs from another code or from itself turned by 90, 180 or 270 deg."""
    smallest = grids[0].size
    for i, grid in enumerate(grids):
        for j, other in enumerate(grids[i:], start=i):
            for k in range(1 if i == j else 0, 4):
                smallest = min(smallest, int(np.count_nonzero(grid != np.rot90(other, k))))
    return smallest


def resolve_dictionary(name_or_path: str) -> MarkerDictionary:
    """An OpenCV name, or the path of a custom dictionary YAML file."""
    if name_or_path.endswith(('.yaml', '.yml')):
        return load_custom_dictionary(name_or_path)
    path = Path(name_or_path)
    if not name_or_path.startswith('DICT_') and path.is_file():
        # An existing file is meant as a dictionary file: the list of OpenCV names would not say what is wrong.
        named = f'is *{path.suffix}' if path.suffix else 'has no suffix'
        raise MarkerConfigError(f'{path}: not a dictionary YAML: a custom dictionary file is named *.yaml or *.yml, '
                                f'this one {named} (else give an OpenCV name such as DICT_4X4_50)')
    return get_dictionary(name_or_path)
