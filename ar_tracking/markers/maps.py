"""Rigid multi-marker targets: grid boards, ChArUco boards and arbitrary marker maps.

A map is a set of markers, each with its four corners in the target frame (OpenCV order,
see ``pose``). Boards follow the marker frame convention too: origin at the board centre,
x right and y up as printed, z out of the printed face. A single marker is a map of one.

YAML (``params/markers/example_map.yaml``)::

    maps:
      - name: site                      # an arbitrary map: marker poses in the target frame
        markers:
          - {id: 10, size_m: 0.10, xyz: [0.0, 0.0, 0.0], rpy_deg: [0, 0, 0]}
      - name: board
        grid_board: {cols: 4, rows: 3, marker_size_m: 0.04, separation_m: 0.01, first_id: 20}
      - name: charuco
        charuco_board: {squares_x: 5, squares_y: 4, square_m: 0.04, marker_m: 0.03, first_id: 40}
    pairs:                              # tangible measuring tools
      - {name: ruler, from: marker_1, to: marker_2}
    tools:                              # active while their target is seen
      - {name: pointer, target: marker_5, hold_frames: 2}
"""
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.errors import read_yaml
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, transform_points
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.dictionaries import MarkerDictionary
from ar_tracking.markers.pose import (IppeBranches, PoseSolution, ippe_planar, lone_marker_poses, project, refine_pose,
                                      square_corners)


@dataclass
class MarkerMap:
    name: str
    markers: dict  # marker id -> (4, 3) corners in the target frame
    kind: str = 'map'

    @property
    def ids(self) -> list[int]:
        return list(self.markers)

    @cached_property
    def size_m(self) -> float:
        """The target's extent (a single marker's side)."""
        points = np.concatenate(list(self.markers.values()))
        if len(self.markers) == 1:
            return float(np.linalg.norm(points[1] - points[0]))
        return float(np.max(np.ptp(points, axis=0)))

    @cached_property
    def plain_square_size_m(self) -> float:
        """The side of a map of one marker in its own frame (IPPE's square solver applies), else 0."""
        if len(self.markers) != 1:
            return 0.0
        corners = next(iter(self.markers.values()))
        side = float(np.linalg.norm(corners[1] - corners[0]))
        return side if np.allclose(corners, square_corners(side), atol=1e-9) else 0.0


def single_marker(name: str, marker_id: int, size_m: float) -> MarkerMap:
    return MarkerMap(name=name, markers={int(marker_id): square_corners(size_m)}, kind='marker')


def map_from_poses(name: str, entries) -> MarkerMap:
    """entries: (marker id, size_m, T_target_marker)."""
    markers = {}
    for marker_id, size_m, T_target_marker in entries:
        if marker_id in markers:
            raise MarkerConfigError(f'map {name!r}: marker id {marker_id} appears twice')
        markers[int(marker_id)] = transform_points(T_target_marker, square_corners(size_m))
    marker_map = MarkerMap(name=name, markers=markers)
    check_no_overlap(marker_map)
    return marker_map


def _from_opencv_board(name: str, board, kind: str, dictionary: MarkerDictionary) -> MarkerMap:
    # OpenCV boards have y down from the top-left corner; re-express them in the marker convention.
    points = np.asarray(board.getObjPoints(), dtype=np.float64)
    lo, hi = points.reshape(-1, 3).min(0), points.reshape(-1, 3).max(0)
    if kind == 'charuco_board':
        sx, sy = board.getChessboardSize()
        lo, hi = np.zeros(3), np.array([sx * board.getSquareLength(), sy * board.getSquareLength(), 0.0])
    centre = 0.5 * (lo + hi)
    converted = np.stack([points[..., 0] - centre[0], centre[1] - points[..., 1], np.zeros(points.shape[:2])], axis=-1)
    # The board holds rows of the dictionary; the map holds the ids the user gave them.
    return MarkerMap(name=name, kind=kind,
                     markers={dictionary.ids[int(i)]: c for i, c in zip(board.getIds().ravel(), converted)})


def grid_board(name: str, dictionary: MarkerDictionary, cols: int, rows: int, marker_size_m: float,
               separation_m: float, first_id: int = 0):
    """A cv2.aruco.GridBoard and its map (ids first_id ... first_id + cols*rows - 1)."""
    _check_board(name, 'grid_board', (cols, rows), 1, {'marker_size_m': marker_size_m}, {'separation_m': separation_m})
    ids = np.arange(cols * rows, dtype=np.int32) + first_id
    _check_ids_in_dictionary(name, ids, dictionary)
    board = cv2.aruco.GridBoard((cols, rows), marker_size_m, separation_m, dictionary.cv_dictionary,
                                np.array([dictionary.ids.index(i) for i in ids], np.int32))
    return board, _from_opencv_board(name, board, 'grid_board', dictionary)


def charuco_board(name: str, dictionary: MarkerDictionary, squares_x: int, squares_y: int, square_m: float,
                  marker_m: float, first_id: int = 0):
    """A cv2.aruco.CharucoBoard and the map of its markers."""
    _check_board(name, 'charuco_board', (squares_x, squares_y), 2, {'square_m': square_m, 'marker_m': marker_m}, {})
    if marker_m >= square_m:
        raise MarkerConfigError(f'charuco board {name!r}: marker_m {marker_m} must be smaller than square_m {square_m}')
    count = (squares_x * squares_y) // 2
    ids = np.arange(count, dtype=np.int32) + first_id
    _check_ids_in_dictionary(name, ids, dictionary)
    board = cv2.aruco.CharucoBoard((squares_x, squares_y), square_m, marker_m, dictionary.cv_dictionary,
                                   np.array([dictionary.ids.index(i) for i in ids], np.int32))
    return board, _from_opencv_board(name, board, 'charuco_board', dictionary)


def _check_board(name, kind: str, counts, least: int, positive: dict, non_negative: dict) -> None:
    """The board's counts are integers of at least ``least`` and its sizes finite, as cv2.aruco needs (it
    fails with a SystemError otherwise)."""
    if not all(isinstance(c, (int, np.integer)) and c >= least for c in counts):
        raise MarkerConfigError(f'{kind} {name!r}: the counts {list(counts)} must be integers of at least {least}')
    for key, value in positive.items():
        if not (np.isfinite(value) and value > 0):
            raise MarkerConfigError(f'{kind} {name!r}: {key} {value} must be a positive length, m')
    for key, value in non_negative.items():
        if not (np.isfinite(value) and value >= 0):
            raise MarkerConfigError(f'{kind} {name!r}: {key} {value} must be zero or a positive length, m')


def _check_ids_in_dictionary(name, ids, dictionary: MarkerDictionary) -> None:
    missing = [int(i) for i in ids if int(i) not in dictionary.ids]
    if missing:
        raise MarkerConfigError(f'map {name!r}: ids {missing[:5]} are not in dictionary {dictionary.name} '
                                f'({dictionary.size} markers)')


def check_no_overlap(marker_map: MarkerMap) -> None:
    """Refuse two markers of one map that share part of their square (a typo in the map)."""
    items = list(marker_map.markers.items())
    for i, (id_a, a) in enumerate(items):
        normal_a = np.cross(a[1] - a[0], a[3] - a[0])
        normal_a /= np.linalg.norm(normal_a)
        axes = np.stack([(a[1] - a[0]) / np.linalg.norm(a[1] - a[0]), np.cross(normal_a, a[1] - a[0])])
        axes[1] /= np.linalg.norm(axes[1])
        for id_b, b in items[i + 1:]:
            in_plane = np.abs((b - a[0]) @ normal_a) < 1e-4
            if not np.all(in_plane):
                continue
            area, _ = cv2.intersectConvexConvex(((a - a[0]) @ axes.T).astype(np.float32),
                                                ((b - a[0]) @ axes.T).astype(np.float32))
            if area > 1e-10:
                raise MarkerConfigError(f'map {marker_map.name!r}: markers {id_a} and {id_b} overlap '
                                        f'({area * 1e4:.2f} cm^2 in common)')


@dataclass
class PairConfig:
    name: str
    from_target: str
    to_target: str


@dataclass
class ToolConfig:
    name: str
    target: str
    hold_frames: int = 0


@dataclass
class TargetsConfig:
    maps: list = field(default_factory=list)
    pairs: list = field(default_factory=list)
    tools: list = field(default_factory=list)
    boards: dict = field(default_factory=dict)  # name -> cv2 board, for drawing and printing


def load_targets_yaml(path, dictionary: MarkerDictionary) -> TargetsConfig:
    path = Path(path)
    data = read_yaml(path, MarkerConfigError, 'marker map') or {}
    if not isinstance(data, dict):
        raise MarkerConfigError(f'{path}: expected a mapping with maps, pairs and tools')
    config = TargetsConfig()
    try:
        for entry in data.get('maps', []) or []:
            name = str(entry['name'])
            if 'grid_board' in entry:
                board, marker_map = grid_board(name, dictionary, **entry['grid_board'])
                config.boards[name] = board
            elif 'charuco_board' in entry:
                board, marker_map = charuco_board(name, dictionary, **entry['charuco_board'])
                config.boards[name] = board
            else:
                marker_map = map_from_poses(name, [_marker_in_map(name, m) for m in entry['markers']])
            check_no_overlap(marker_map)
            _check_ids_in_dictionary(name, marker_map.ids, dictionary)
            config.maps.append(marker_map)
        config.pairs = [PairConfig(str(p['name']), str(p['from']), str(p['to'])) for p in data.get('pairs', []) or []]
        config.tools = [ToolConfig(str(t['name']), str(t['target']), int(t.get('hold_frames', 0)))
                        for t in data.get('tools', []) or []]
    except MarkerConfigError as exc:
        raise MarkerConfigError(f'{path}: {exc}') from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise MarkerConfigError(f'{path}: malformed entry ({type(exc).__name__}: {exc}); see the format in '
                                'ar_tracking/markers/maps.py') from exc
    _check_unique(path, config)
    for target in config.maps + config.pairs + config.tools:
        if not _TOPIC_TOKEN.fullmatch(target.name):
            raise MarkerConfigError(f'{path}: target name {target.name!r} cannot be part of a topic name (letters, '
                                    'digits and _, starting with a letter)')
    return config


# A target's name is a topic's last token (markers/<name>/pose, markers/tools/<name>/distance).
_TOPIC_TOKEN = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


def _marker_in_map(map_name: str, entry: dict) -> tuple:
    """(id, size_m, T_map_marker) of one marker of a map, its size positive and its pose finite."""
    size_m = float(entry['size_m'])
    xyz = np.asarray(entry.get('xyz', [0, 0, 0]), float)
    rpy_deg = np.asarray(entry.get('rpy_deg', [0, 0, 0]), float)
    if not (np.isfinite(size_m) and size_m > 0):
        raise MarkerConfigError(f'map {map_name!r}: marker {entry["id"]} size_m {size_m} must be a positive length, m')
    if xyz.shape != (3,) or rpy_deg.shape != (3,) or not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(rpy_deg))):
        raise MarkerConfigError(f'map {map_name!r}: marker {entry["id"]} xyz and rpy_deg must be three finite '
                                'numbers each')
    return int(entry['id']), size_m, make_transform(matrix_from_rpy(*np.radians(rpy_deg)), xyz)


def _check_unique(path, config: TargetsConfig) -> None:
    owner = {}
    for marker_map in config.maps:
        for marker_id in marker_map.markers:
            if marker_id in owner:
                raise MarkerConfigError(f'{path}: marker {marker_id} is in both {owner[marker_id]!r} and '
                                        f'{marker_map.name!r}')
            owner[marker_id] = marker_map.name
    names = [m.name for m in config.maps]
    if len(set(names)) != len(names):
        raise MarkerConfigError(f'{path}: two maps share a name ({names})')


@dataclass
class MapPose:
    """Where a map is, before the final joint refinement (which the tracker batches)."""
    T_camera_target: np.ndarray
    inlier_ids: list
    outlier_ids: list
    ambiguous: bool

    def points_and_pixels(self, marker_map: MarkerMap, ideal_corners: dict):
        """The inlier corners: (4k, 3) in the target frame and (4k, 2) ideal pixels."""
        return (np.concatenate([marker_map.markers[i] for i in self.inlier_ids]),
                np.concatenate([ideal_corners[i] for i in self.inlier_ids]))


def locate_map(marker_map: MarkerMap, ideal_corners: dict, K: np.ndarray, branches: IppeBranches,
               sigma_px: float = 0.2, inlier_threshold_px: float = 3.0) -> MapPose | None:
    """Pose of a map from the ideal corners of its visible markers (id -> (4, 2)).

    Hypothesise-and-verify (RANSAC with the minimal sample of one marker, every sample
    tried: a map has few markers): each visible marker's two IPPE solutions are scored by
    how many markers reproject within ``inlier_threshold_px``; the best is refined on the
    inlier corners and the inliers re-chosen until they settle. A lone marker's two
    solutions are told apart by ``branches``, the target's history (see ``IppeBranches``).
    The caller refines the result on the inlier corners.
    """
    visible = [i for i in marker_map.markers if i in ideal_corners]
    if not visible:
        return None
    if len(visible) == 1:
        marker_id = visible[0]
        rvecs, tvecs, ambiguous, _ = lone_marker_poses([marker_map.markers[marker_id]], [ideal_corners[marker_id]], K,
                                                    [branches], [sigma_px], [bool(marker_map.plain_square_size_m)])
        return MapPose(make_transform(cv2.Rodrigues(rvecs[0])[0], tvecs[0]), [marker_id], [], ambiguous[0])

    hypotheses: list[PoseSolution] = []
    for marker_id in visible:
        hypotheses.extend(ippe_planar(marker_map.markers[marker_id], ideal_corners[marker_id], K)[:2])

    def marker_errors(T):
        return {i: float(np.max(np.linalg.norm(project(T, marker_map.markers[i], K) - ideal_corners[i], axis=1)))
                for i in visible}

    def score(T):
        errors = marker_errors(T)
        inliers = [i for i, e in errors.items() if e < inlier_threshold_px]
        return len(inliers), -sum(errors[i] for i in inliers)

    T = max(hypotheses, key=lambda h: score(h.T_camera_target)).T_camera_target
    inliers = visible
    for _ in range(3):
        errors = marker_errors(T)
        new_inliers = [i for i in visible if errors[i] < inlier_threshold_px] or [min(errors, key=errors.get)]
        if len(new_inliers) == 1:
            # One trusted marker left: it has the lone marker's two-fold ambiguity.
            lone = locate_map(MarkerMap(marker_map.name, {new_inliers[0]: marker_map.markers[new_inliers[0]]}),
                              {new_inliers[0]: ideal_corners[new_inliers[0]]}, K, branches, sigma_px,
                              inlier_threshold_px)
            return MapPose(lone.T_camera_target, new_inliers, [i for i in visible if i not in new_inliers],
                           lone.ambiguous)
        T, _, _ = refine_pose(T, *MapPose(T, new_inliers, [], False).points_and_pixels(marker_map, ideal_corners), K)
        if new_inliers == inliers:
            break
        inliers = new_inliers
    branches.reset()  # several markers agree: no two-fold ambiguity to follow
    return MapPose(T, inliers, [i for i in visible if i not in inliers], False)
