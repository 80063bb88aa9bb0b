"""GPS fixes to a local ENU frame through a datum (pymap3d), with the checks a fix must pass."""
from dataclasses import dataclass

import numpy as np
import pymap3d

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.checks import finite_vector

# sensor_msgs/NavSatStatus.STATUS_NO_FIX
STATUS_NO_FIX = -1
# A horizontal sigma above this is not a position worth fusing.
MAX_GPS_SIGMA_M = 100.0


@dataclass(frozen=True)
class Datum:
    latitude_deg: float
    longitude_deg: float
    altitude_m: float

    def to_enu(self, latitude_deg, longitude_deg, altitude_m) -> np.ndarray:
        e, n, u = pymap3d.geodetic2enu(latitude_deg, longitude_deg, altitude_m,
                                       self.latitude_deg, self.longitude_deg, self.altitude_m)
        return np.array([e, n, u], dtype=float)

    def to_geodetic(self, enu) -> tuple[float, float, float]:
        lat, lon, alt = pymap3d.enu2geodetic(*np.asarray(enu, float).reshape(3),
                                             self.latitude_deg, self.longitude_deg, self.altitude_m)
        return float(lat), float(lon), float(alt)


def check_fix(status: int, latitude_deg: float, longitude_deg: float, altitude_m: float, covariance,
              max_sigma_m: float = MAX_GPS_SIGMA_M) -> np.ndarray:
    """The fix's 3x3 ENU covariance, or FusionInputError saying why the fix is unusable.

    NavSatFix covariances are in ENU already (REP 145 / sensor_msgs). An unknown covariance
    (all zeros) is refused as well: a position without an uncertainty cannot be weighted.
    """
    if status <= STATUS_NO_FIX:
        raise FusionInputError(f'gps: status {status} (NO_FIX)')
    finite_vector('gps latitude/longitude/altitude', [latitude_deg, longitude_deg, altitude_m], 3)
    if not (-90 <= latitude_deg <= 90 and -180 <= longitude_deg <= 180):
        raise FusionInputError(f'gps: latitude/longitude out of range ({latitude_deg}, {longitude_deg})')
    C = np.asarray(covariance, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(C)) or C[0, 0] == -1:
        raise FusionInputError('gps: position_covariance is non-finite or marked absent')
    variances = np.diag(C)
    if np.any(variances <= 0) or np.sqrt(max(variances[0], variances[1])) > max_sigma_m:
        raise FusionInputError(f'gps: absurd position covariance (diagonal {np.round(variances, 3).tolist()})')
    return 0.5 * (C + C.T)
