"""Flat-earth conversions between the local NED frame (origin at home) and WGS-84 positions.

A vehicle here flies within a few kilometres of home, where the equirectangular approximation
about the home latitude is exact to centimetres; MAVLink carries latitude and longitude in
degrees (``1e-7`` degree integers in the ``*_INT`` messages) and altitude in metres AMSL or
relative to home.
"""

from __future__ import annotations

import math

EARTH_RADIUS = 6_378_137.0  # WGS-84 equatorial radius [m]

Vec3 = tuple[float, float, float]
Home = tuple[float, float, float]  # latitude [deg], longitude [deg], altitude AMSL [m]


def to_global(home: Home, position: Vec3) -> Vec3:
    """``(lat [deg], lon [deg], alt AMSL [m])`` of a local NED position."""
    lat0, lon0, alt0 = home
    lat = lat0 + math.degrees(position[0] / EARTH_RADIUS)
    lon = lon0 + math.degrees(position[1] / (EARTH_RADIUS * math.cos(math.radians(lat0))))
    return lat, lon, alt0 - position[2]


def to_local(home: Home, lat: float, lon: float, alt_amsl: float) -> Vec3:
    """The local NED position of ``(lat, lon, alt AMSL)``."""
    lat0, lon0, alt0 = home
    north = math.radians(lat - lat0) * EARTH_RADIUS
    east = math.radians(lon - lon0) * EARTH_RADIUS * math.cos(math.radians(lat0))
    return north, east, alt0 - alt_amsl


def deg_e7(value: float) -> int:
    """Degrees as the ``1e-7`` degree integer of MAVLink's ``*_INT`` messages."""
    return int(round(value * 1e7))
