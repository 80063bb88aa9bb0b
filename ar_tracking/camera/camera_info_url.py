"""camera_info_url resolution, as camera_info_manager does it: file://, package://, ${NAME}, ${ROS_HOME}."""
import os
import sys
from pathlib import Path

from ar_tracking.camera.model import CameraModelError
from ar_tracking.errors import ArTrackingError
from ar_tracking.resources import PACKAGE, data_path


def ros_home() -> Path:
    return Path(os.environ.get('ROS_HOME') or Path.home() / '.ros')


def default_calibration_path(camera_name: str) -> Path:
    """Where camera_info_manager keeps a calibration when no URL is set."""
    return ros_home() / 'camera_info' / f'{camera_name}.yaml'


def package_share(package: str) -> Path:
    """The package's share/ folder: ament_index_python where installed, else this environment's share/."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        candidate = Path(sys.prefix) / 'share' / package
        if candidate.is_dir():
            return candidate
        raise CameraModelError(f'package://{package}: no {candidate} and ament_index_python is not installed') from None
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, LookupError, ValueError, OSError):
        candidate = Path(sys.prefix) / 'share' / package
        if candidate.is_dir():
            return candidate
        raise CameraModelError(f'package://{package}: package not found in AMENT_PREFIX_PATH '
                               f'({os.environ.get("AMENT_PREFIX_PATH", "unset")}) nor at {candidate}') from None


def resolve_camera_info_url(url: str, camera_name: str = 'camera') -> Path:
    """The calibration file a URL names; an empty URL names the default per-camera file."""
    url = url.replace('${NAME}', camera_name).replace('${ROS_HOME}', str(ros_home()))
    if not url:
        return default_calibration_path(camera_name)
    if url.startswith('file://'):
        path = url[len('file://'):]
        if not path.startswith('/'):
            raise CameraModelError(f'camera_info_url {url!r}: file:// needs an absolute path (file:///path/cam.yaml)')
        return Path(path)
    if url.startswith('package://'):
        package, _, relative = url[len('package://'):].partition('/')
        if not package or not relative:
            raise CameraModelError(f'camera_info_url {url!r}: expected package://PACKAGE/relative/path.yaml')
        if package == PACKAGE:
            # This package's own files where it is: an editable install (pip -e) installs no share/ folder.
            try:
                return data_path(relative)
            except ArTrackingError as exc:
                raise CameraModelError(f'camera_info_url {url!r}: {exc}') from None
        return package_share(package) / relative
    raise CameraModelError(f'camera_info_url {url!r}: only file:// and package:// URLs are supported')
