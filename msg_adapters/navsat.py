"""sensor_msgs/NavSatFix <-> GnssFix.

NavSatFix gives the covariance in ENU (m^2) with a type saying how much of it is known;
type UNKNOWN reads as covariance None. Altitude may be NaN (no altitude); latitude and
longitude must be finite when the status says there is a fix.
"""
from dataclasses import dataclass

import numpy as np

from msg_adapters.errors import MessageError, reads
from msg_adapters.factory import RCLPY
from msg_adapters.time import header_fields, make_header

# sensor_msgs/NavSatStatus
STATUS = {-2: 'UNKNOWN', -1: 'NO_FIX', 0: 'FIX', 1: 'SBAS_FIX', 2: 'GBAS_FIX'}
SERVICE_BITS = {1: 'GPS', 2: 'GLONASS', 4: 'COMPASS', 8: 'GALILEO'}
# sensor_msgs/NavSatFix position_covariance_type
COVARIANCE_TYPES = {0: 'UNKNOWN', 1: 'APPROXIMATED', 2: 'DIAGONAL_KNOWN', 3: 'KNOWN'}


@dataclass
class GnssFix:
    stamp_ns: int
    frame_id: str
    latitude_deg: float
    longitude_deg: float
    altitude_m: float                      # above the WGS 84 ellipsoid; NaN when unknown
    status: int = 0                        # a key of STATUS
    service: int = 1                       # bit mask of SERVICE_BITS
    covariance: np.ndarray | None = None   # 3x3 ENU, m^2; None when its type is UNKNOWN
    covariance_type: int = 0               # a key of COVARIANCE_TYPES

    @property
    def has_fix(self) -> bool:
        return self.status >= 0

    @property
    def status_name(self) -> str:
        return STATUS[self.status]

    @property
    def services(self) -> list[str]:
        return [name for bit, name in SERVICE_BITS.items() if self.service & bit]


def _check(fix: GnssFix, what: str) -> None:
    if fix.status not in STATUS:
        raise MessageError(f'{what}: status.status {fix.status} is not one of {sorted(STATUS)}')
    if fix.covariance_type not in COVARIANCE_TYPES:
        raise MessageError(f'{what}: position_covariance_type {fix.covariance_type} is not one of '
                           f'{sorted(COVARIANCE_TYPES)}')
    if fix.service < 0 or fix.service > 0xFFFF:
        raise MessageError(f'{what}: status.service {fix.service} is not a 16-bit mask')
    if fix.has_fix:
        if not (np.isfinite(fix.latitude_deg) and -90.0 <= fix.latitude_deg <= 90.0):
            raise MessageError(f'{what}: latitude {fix.latitude_deg} is not in [-90, 90] degrees')
        if not (np.isfinite(fix.longitude_deg) and -180.0 <= fix.longitude_deg <= 180.0):
            raise MessageError(f'{what}: longitude {fix.longitude_deg} is not in [-180, 180] degrees')
    if np.isinf(fix.altitude_m):
        raise MessageError(f'{what}: altitude is infinite (use NaN for no altitude)')


@reads('sensor_msgs/msg/NavSatFix')
def navsat_to_fix(msg) -> GnssFix:
    stamp_ns, frame_id = header_fields(msg)
    what = f'NavSatFix from {frame_id!r}'
    cov = np.asarray(msg.position_covariance, dtype=float).reshape(-1)
    if cov.size != 9:
        raise MessageError(f'{what}: position_covariance needs 9 values (3x3), got {cov.size}')
    cov_type = int(msg.position_covariance_type)
    if cov_type != 0 and not np.all(np.isfinite(cov)):
        raise MessageError(f'{what}: position_covariance holds NaN or Inf')
    fix = GnssFix(stamp_ns=stamp_ns, frame_id=frame_id, latitude_deg=float(msg.latitude),
                  longitude_deg=float(msg.longitude), altitude_m=float(msg.altitude),
                  status=int(msg.status.status), service=int(msg.status.service),
                  covariance=cov.reshape(3, 3) if cov_type != 0 else None, covariance_type=cov_type)
    _check(fix, what)
    return fix


def fix_to_navsat(fix: GnssFix, factory=RCLPY):
    what = 'cannot write NavSatFix'
    _check(fix, what)
    if fix.covariance is None:
        cov, cov_type = np.zeros(9), 0
    else:
        cov = np.asarray(fix.covariance, dtype=float).reshape(-1)
        if cov.size != 9 or not np.all(np.isfinite(cov)):
            raise MessageError(f'{what}: covariance needs 3x3 finite values, got {cov.size}')
        cov_type = fix.covariance_type or 1  # a covariance given without a type is at least approximated
    return factory.new(
        'sensor_msgs/msg/NavSatFix', header=make_header(fix.stamp_ns, fix.frame_id, factory),
        status=factory.new('sensor_msgs/msg/NavSatStatus', status=int(fix.status), service=int(fix.service)),
        latitude=float(fix.latitude_deg), longitude=float(fix.longitude_deg), altitude=float(fix.altitude_m),
        position_covariance=cov, position_covariance_type=cov_type)
