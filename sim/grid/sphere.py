"""Geometry of the unit sphere the grid lives on: latitude and longitude to unit vectors and
back, the east-north-up axes at a point, a fast cross product. Kept apart from the grid so that
the grid and its local frames (frame.py) both build on it without importing each other."""

from __future__ import annotations

import numpy as np


class GridError(ValueError):
    """Bad input to the grid (unknown cell id, NaN coordinates, impossible parameters)."""


def latlon_to_xyz(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    lat = np.radians(lat_deg)
    lon = np.radians(lon_deg)
    c = np.cos(lat)
    return np.stack([c * np.cos(lon), c * np.sin(lon), np.sin(lat)], axis=-1)


def latlon_to_xyz_parts(lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, ...]:
    """The same as latlon_to_xyz, as three arrays, through half-angle tangents: np.tan is
    vectorised in numpy where np.sin and np.cos are not, which makes this about 4x faster."""
    t = np.tan(lat_deg * (np.pi / 360.0))
    u = np.tan(lon_deg * (np.pi / 360.0))
    tt = 1.0 / (1.0 + t * t)
    uu = 1.0 / (1.0 + u * u)
    cos_lat = (1.0 - t) * (1.0 + t) * tt
    return cos_lat * ((1.0 - u) * (1.0 + u) * uu), cos_lat * (2.0 * u * uu), 2.0 * t * tt


def xyz_to_latlon(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (..., 3) -> (lat, lon) in degrees; lon in (-180, 180]."""
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    return np.degrees(np.arctan2(z, np.hypot(x, y))), np.degrees(np.arctan2(y, x))


def enu_axes(up: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """East, north, up unit vectors at a unit vector. At the poles, where east is undefined, the
    limit along the prime meridian is used (east = +y)."""
    up = np.asarray(up, dtype=np.float64)
    east = np.array([-up[1], up[0], 0.0])
    length = np.linalg.norm(east)
    east = east / length if length > 1e-15 else np.array([0.0, 1.0, 0.0])
    north = np.cross(up, east)
    return east, north / np.linalg.norm(north), up


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis; np.cross costs ~30 us per call in overhead on small arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
