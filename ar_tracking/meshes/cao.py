"""ViSP .cao model files: 3D points, lines, faces from lines or points, and load() of other files.

The format (ViSP's vpMbTracker::loadCAOModel): a 'V1' header, optional
``load("other.cao" [, t=[x, y, z], tu=[rx, ry, rz]])`` lines, then counted sections:
points (x y z), lines (i j), faces from lines (n l0 .. ln-1), faces from points
(n p0 .. pn-1), cylinders and circles. ``#`` starts a comment; a face line may end
with ``name=...`` / ``useLod=...`` attributes, which are ignored here.
"""
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ar_tracking.errors import ArTrackingError
from ar_tracking.geometry.transforms import make_transform, rotvec_to_matrix, transform_points

_LOAD = re.compile(r'load\s*\(\s*"([^"]+)"\s*(.*)\)')
_VECTOR = re.compile(r'(t|tu)\s*=\s*\[([^\]]*)\]')


class MeshFileError(ArTrackingError):
    """A mesh file that cannot be used as a model, naming the file and the reason."""


@dataclass
class CaoModel:
    """Everything a .cao file describes, in the file's own frame (its own units)."""
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    lines: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))
    # Polygons as lists of point indices (faces from lines are converted to points).
    polygons: list = field(default_factory=list)

    def triangles(self) -> np.ndarray:
        """Fan triangulation of every polygon of 3+ points, (M, 3) indices."""
        tris = [(poly[0], poly[k], poly[k + 1]) for poly in self.polygons for k in range(1, len(poly) - 1)]
        return np.asarray(tris, dtype=np.int64).reshape(-1, 3)

    def edges(self) -> np.ndarray:
        """The model's edges: its explicit lines plus every polygon's sides, (E, 2), unique."""
        sides = [(poly[k], poly[(k + 1) % len(poly)]) for poly in self.polygons for k in range(len(poly))]
        all_edges = np.vstack([self.lines.reshape(-1, 2), np.asarray(sides, dtype=np.int64).reshape(-1, 2)])
        return np.unique(np.sort(all_edges, axis=1), axis=0) if len(all_edges) else all_edges


def _tokens_by_line(text: str) -> list:
    lines = []
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if line:
            lines.append(line)
    return lines


def _numbers(line: str) -> list:
    """The leading numeric tokens of a line (attributes like name=... end it)."""
    out = []
    for token in line.replace(',', ' ').split():
        try:
            out.append(float(token))
        except ValueError:
            break
    return out


def _parse_load_transform(args: str, path: Path) -> np.ndarray:
    values = {key: [float(v) for v in body.replace(',', ' ').split()] for key, body in _VECTOR.findall(args)}
    for key, vec in values.items():
        if len(vec) != 3:
            raise MeshFileError(f'{path}: load(...) {key}= needs 3 numbers, got {len(vec)}')
    R = rotvec_to_matrix(np.asarray(values.get('tu', [0.0, 0.0, 0.0])))
    return make_transform(R, np.asarray(values.get('t', [0.0, 0.0, 0.0])))


def load_cao_model(path, _depth: int = 0) -> CaoModel:
    """Parse a .cao file and the files it load()s, merged into one CaoModel."""
    path = Path(path)
    if _depth > 16:
        raise MeshFileError(f'{path}: load() nesting deeper than 16 (a file loading itself?)')
    try:
        lines = _tokens_by_line(path.read_text(errors='replace'))
    except OSError as exc:
        raise MeshFileError(f'{path}: cannot read .cao model ({exc.strerror})') from exc
    if not lines or not lines[0].upper().startswith('V1'):
        raise MeshFileError(f'{path}: not a ViSP .cao file (first line must be "V1")')
    model = CaoModel()
    children = []
    pos = 1
    while pos < len(lines) and lines[pos].startswith('load'):
        match = _LOAD.match(lines[pos])
        if not match:
            raise MeshFileError(f'{path}: cannot parse {lines[pos]!r}')
        child = load_cao_model(path.parent / match.group(1), _depth + 1)
        children.append((child, _parse_load_transform(match.group(2), path)))
        pos += 1

    def section(width_fn, what):
        nonlocal pos
        if pos >= len(lines):
            return []
        head = _numbers(lines[pos])
        if len(head) != 1:
            raise MeshFileError(f'{path}: expected the number of {what}, got {lines[pos]!r}')
        count = int(head[0])
        pos += 1
        rows = []
        for _ in range(count):
            if pos >= len(lines):
                raise MeshFileError(f'{path}: file ends inside the {what} section ({count} announced)')
            row = _numbers(lines[pos])
            if not width_fn(row):
                raise MeshFileError(f'{path}: bad {what} entry {lines[pos]!r}')
            rows.append(row)
            pos += 1
        return rows

    points = section(lambda r: len(r) >= 3, '3D points')
    lines_ = section(lambda r: len(r) >= 2, '3D lines')
    faces_from_lines = section(lambda r: len(r) >= 1 and len(r) >= 1 + int(r[0]), 'faces from lines')
    faces_from_points = section(lambda r: len(r) >= 1 and len(r) >= 1 + int(r[0]), 'faces from points')
    # Cylinders and circles have no triangles; they are read to check the file is complete.
    section(lambda r: len(r) >= 3, 'cylinders')
    section(lambda r: len(r) >= 4, 'circles')

    model.points = np.asarray([r[:3] for r in points], float).reshape(-1, 3)
    n_points = len(model.points)
    model.lines = np.asarray([r[:2] for r in lines_], np.int64).reshape(-1, 2)
    if model.lines.size and (model.lines.min() < 0 or model.lines.max() >= n_points):
        raise MeshFileError(f'{path}: a 3D line refers to a point outside 0..{n_points - 1}')
    for row in faces_from_points:
        poly = [int(v) for v in row[1:1 + int(row[0])]]
        if min(poly, default=0) < 0 or max(poly, default=0) >= n_points:
            raise MeshFileError(f'{path}: a face refers to a point outside 0..{n_points - 1}')
        model.polygons.append(poly)
    for row in faces_from_lines:
        line_ids = [int(v) for v in row[1:1 + int(row[0])]]
        if min(line_ids, default=0) < 0 or max(line_ids, default=0) >= len(model.lines):
            raise MeshFileError(f'{path}: a face refers to a line outside 0..{len(model.lines) - 1}')
        model.polygons.append(_chain_lines(model.lines[line_ids], path))
    for child, T_parent_child in children:
        offset = len(model.points)
        model.points = np.vstack([model.points, transform_points(T_parent_child, child.points)])
        model.lines = np.vstack([model.lines, child.lines + offset])
        model.polygons.extend([[i + offset for i in poly] for poly in child.polygons])
    return model


def _chain_lines(segments: np.ndarray, path: Path) -> list:
    """Order a face's lines into a closed loop of point indices."""
    remaining = [tuple(s) for s in segments.tolist()]
    a, b = remaining.pop(0)
    loop = [a, b]
    while remaining:
        for k, (p, q) in enumerate(remaining):
            if p == loop[-1] or q == loop[-1]:
                loop.append(q if p == loop[-1] else p)
                remaining.pop(k)
                break
        else:
            raise MeshFileError(f'{path}: the lines of a face do not form a closed loop')
    if loop[-1] == loop[0]:
        loop.pop()
    return loop


def load_cao(path):
    """(vertices (N, 3), faces (M, 3)) of a .cao file's polygons, in the file's units."""
    model = load_cao_model(path)
    return model.points, model.triangles()
