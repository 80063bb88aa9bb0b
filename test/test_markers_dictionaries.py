"""Dictionaries by OpenCV name and custom YAML dictionaries that detect."""
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.detect import make_backend
from ar_tracking.markers.dictionaries import get_dictionary, load_custom_dictionary, predefined_names
from ar_tracking.render.markers import MarkerRenderer, PlacedMarker

CUSTOM = Path(__file__).resolve().parents[1] / 'params' / 'markers' / 'custom_dictionary.yaml'


@pytest.mark.parametrize('name, bits, count', [
    ('DICT_4X4_50', 4, 50), ('DICT_7X7_1000', 7, 1000), ('DICT_ARUCO_ORIGINAL', 5, 1024),
    ('DICT_APRILTAG_16h5', 4, 30), ('DICT_APRILTAG_36h11', 6, 587)])
def test_predefined(name, bits, count):
    d = get_dictionary(name)
    assert (d.name, d.marker_size_bits, d.size) == (name, bits, count)
    assert name in predefined_names()


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(MarkerConfigError, match='DICT_4X4_50'):
        get_dictionary('DICT_4X4_51')


def test_custom_dictionary_detects_its_ids():
    d = load_custom_dictionary(CUSTOM)
    assert d.ids == (608, 609, 610) and d.marker_size_bits == 5
    camera = CameraModel.from_intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5)
    rot = matrix_from_rpy(np.pi + 0.2, 0.1, 0.3)
    markers = [PlacedMarker(608, 0.1, make_transform(rot, [-0.12, 0, 0.6])),
               PlacedMarker(610, 0.1, make_transform(rot, [0.12, 0, 0.6]))]
    image = MarkerRenderer(camera, supersample=2).render(d, markers, noise_sigma=2.0, rng=np.random.default_rng(0))
    assert sorted(det.marker_id for det in make_backend(d, 'aruco').detect(image)) == [608, 610]


@pytest.mark.parametrize('text, message', [
    ('marker_size_bits: 3\nmarkers: {1: ["101", "010"]}', 'expected 3 rows'),
    ('marker_size_bits: 3\nmarkers: {1: ["100", "000", "000"], 2: ["001", "000", "000"]}', 'same code'),
    ('marker_size_bits: 3\nmarkers: {}', 'non-empty'),
    ('marker_size_bits: 3\nmarkers: {-1: ["100", "000", "000"]}', 'non-negative'),
    ('markers: [', 'not valid YAML'),
    ('marker_size_bits: 3\nborder_bits: 1000000\nmarkers: {1: ["100", "000", "000"]}',
     r'border_bits must be an integer from 1 to marker_size_bits \(3\)'),
    # 100/000/000 turned by 90 deg differs from itself in 2 bits: no error can be corrected.
    ('marker_size_bits: 3\nmax_correction_bits: 1\nmarkers: {1: ["100", "000", "000"]}',
     'max_correction_bits 1 is more than these codes can correct: the nearest two .* differ in 2 bits, so at most 0'),
    (b'\x89PNG\r\n\x1a\n\xff\xfe', 'd.yaml: cannot read dictionary \\(not a text file'),
])
def test_bad_custom_dictionaries(tmp_path, text, message):
    path = tmp_path / 'd.yaml'
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(MarkerConfigError, match=message):
        load_custom_dictionary(path)
