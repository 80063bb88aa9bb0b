"""GPS fixes to local ENU through a datum, and the checks that keep bad fixes out."""
import numpy as np
import pymap3d
import pytest

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.gps import Datum, check_fix

DATUM = Datum(42.375812, -71.147395, 10.0)   # the Husky bag's first fix


def test_enu_round_trip_and_against_pymap3d_ecef():
    enu = np.array([120.5, -75.25, 3.0])
    lat, lon, alt = DATUM.to_geodetic(enu)
    np.testing.assert_allclose(DATUM.to_enu(lat, lon, alt), enu, atol=1e-6)
    # Independently: the ENU vector is the ECEF difference rotated into the datum's tangent plane.
    x0, y0, z0 = pymap3d.geodetic2ecef(DATUM.latitude_deg, DATUM.longitude_deg, DATUM.altitude_m)
    x1, y1, z1 = pymap3d.geodetic2ecef(lat, lon, alt)
    phi, lam = np.radians(DATUM.latitude_deg), np.radians(DATUM.longitude_deg)
    R = np.array([[-np.sin(lam), np.cos(lam), 0],
                  [-np.sin(phi) * np.cos(lam), -np.sin(phi) * np.sin(lam), np.cos(phi)],
                  [np.cos(phi) * np.cos(lam), np.cos(phi) * np.sin(lam), np.sin(phi)]])
    np.testing.assert_allclose(R @ [x1 - x0, y1 - y0, z1 - z0], enu, atol=1e-6)


GOOD = dict(status=0, latitude_deg=42.0, longitude_deg=-71.0, altitude_m=5.0, covariance=np.diag([0.81, 0.81, 3.24]))
BAD = {
    'no fix': dict(status=-1),
    'nan latitude': dict(latitude_deg=np.nan),
    'latitude out of range': dict(latitude_deg=91.0),
    'nan altitude': dict(altitude_m=np.nan),
    'covariance -1': dict(covariance=np.diag([-1.0, 0.0, 0.0])),
    'zero covariance': dict(covariance=np.zeros((3, 3))),
    'absurd covariance': dict(covariance=np.eye(3) * 1e6),
    'nan covariance': dict(covariance=np.full((3, 3), np.nan)),
}


def test_good_fix_passes():
    np.testing.assert_allclose(check_fix(**GOOD), GOOD['covariance'])


@pytest.mark.parametrize('case', BAD)
def test_bad_fix_is_refused_with_a_reason(case):
    with pytest.raises(FusionInputError, match='gps'):
        check_fix(**{**GOOD, **BAD[case]})
