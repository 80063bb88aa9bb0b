"""Files the package ships (params/, bags/): in the source tree, or installed under share/ar_tracking."""
from pathlib import Path

from ar_tracking.errors import ArTrackingError

PACKAGE = 'ar_tracking'
_SOURCE_ROOT = Path(__file__).resolve().parents[1]


def data_path(relative: str) -> Path:
    """``data_path('bags/demo')``: the source checkout's copy (pip -e, tests), else the installed one."""
    candidate = _SOURCE_ROOT / relative
    if candidate.exists():
        return candidate
    from ar_tracking.camera.camera_info_url import package_share
    try:
        installed = package_share(PACKAGE) / relative
    except ArTrackingError as exc:
        raise ArTrackingError(f'{relative}: not in {_SOURCE_ROOT} and {exc}') from None
    if not installed.exists():
        raise ArTrackingError(f'{relative}: neither {candidate} nor {installed} exists')
    return installed
