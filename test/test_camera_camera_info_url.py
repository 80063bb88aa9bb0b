"""camera_info_url: file://, package:// (through ament_index_python), ${NAME}, and refusals."""
from pathlib import Path

import pytest

from ar_tracking.camera.camera_info_url import resolve_camera_info_url
from ar_tracking.camera.model import CameraModelError, load_camera_yaml

REPO = Path(__file__).resolve().parents[1]


def test_file_url_and_name_substitution():
    assert resolve_camera_info_url('file:///calib/${NAME}.yaml', 'left') == Path('/calib/left.yaml')


def test_empty_url_is_the_ros_home_default(monkeypatch, tmp_path):
    monkeypatch.setenv('ROS_HOME', str(tmp_path))
    assert resolve_camera_info_url('', 'front') == tmp_path / 'camera_info' / 'front.yaml'


def test_package_url_through_the_ament_index(monkeypatch, tmp_path):
    # A real ament prefix: the resource marker and the share folder, as colcon installs them.
    (tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'my_cams').write_text('')
    (tmp_path / 'share' / 'my_cams' / 'calib').mkdir(parents=True)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert resolve_camera_info_url('package://my_cams/calib/cam.yaml') == tmp_path / 'share/my_cams/calib/cam.yaml'


def test_this_packages_own_files_resolve_in_an_editable_install(monkeypatch, tmp_path):
    """pip -e installs no share/ folder: package://ar_tracking/... is the checkout's file."""
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    path = resolve_camera_info_url('package://ar_tracking/bags/cameras/sim_640x480.yaml')
    assert path == REPO / 'bags/cameras/sim_640x480.yaml'
    assert (load_camera_yaml(path).width, load_camera_yaml(path).height) == (640, 480)


@pytest.mark.parametrize('url, match', [
    ('http://example.org/cam.yaml', 'only file://'),
    ('file://relative/cam.yaml', 'absolute path'),
    ('package://', 'package://PACKAGE'),
    ('package://no_such_package_here/cam.yaml', 'not found'),
    ('package://ar_tracking/bags/cameras/nope.yaml', 'nope.yaml'),
])
def test_refused_urls(monkeypatch, tmp_path, url, match):
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    with pytest.raises(CameraModelError, match=match):
        resolve_camera_info_url(url)
