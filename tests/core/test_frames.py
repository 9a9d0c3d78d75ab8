"""frames.py: ENU/NED and geodetic/show conversions."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from showctl.frames import (
    GeoOrigin,
    enu_to_ned,
    heading_rotation,
    ned_to_enu,
    ned_to_show,
    show_to_ned,
    show_to_world,
    world_to_show,
)


def test_enu_ned_axes() -> None:
    east, north, up = np.eye(3)
    assert np.allclose(enu_to_ned(east), [0, 1, 0])
    assert np.allclose(enu_to_ned(north), [1, 0, 0])
    assert np.allclose(enu_to_ned(up), [0, 0, -1])
    v = np.random.default_rng(0).normal(size=(10, 3))
    assert np.allclose(ned_to_enu(enu_to_ned(v)), v)


@pytest.mark.parametrize("heading", [0.0, 30.0, 90.0, -45.0, 180.0])
def test_heading_rotation_is_clockwise_from_north(heading: float) -> None:
    # the show's +y axis points at compass bearing `heading` (clockwise from north)
    y_world = show_to_world(np.array([0.0, 1.0, 0.0]), heading)
    bearing = np.rad2deg(np.arctan2(y_world[0], y_world[1]))
    assert np.isclose((bearing - heading + 540) % 360 - 180, 0.0, atol=1e-9)
    r = heading_rotation(heading)
    assert np.allclose(r @ r.T, np.eye(3))
    v = np.random.default_rng(1).normal(size=(5, 3))
    assert np.allclose(world_to_show(show_to_world(v, heading), heading), v)
    assert np.allclose(ned_to_show(show_to_ned(v, heading), heading), v)


def test_heading_90_show_y_is_east_and_ned() -> None:
    assert np.allclose(show_to_world(np.array([0.0, 1.0, 0.0]), 90.0), [1, 0, 0], atol=1e-12)
    # show +y at heading 90 is east: NED (0, 1, 0)
    assert np.allclose(show_to_ned(np.array([0.0, 1.0, 0.0]), 90.0), [0, 1, 0], atol=1e-12)


def test_geodetic_round_trip_and_against_pymap3d() -> None:
    o = GeoOrigin(47.397742, 8.545594, 488.0, heading_deg=30.0)
    pts = np.array([[0.0, 0.0, 0.0], [10.0, 20.0, 5.0], [-100.0, 50.0, 30.0]])
    lat, lon, alt = o.show_to_geodetic(pts)
    assert np.allclose(o.geodetic_to_show(lat, lon, alt), pts, atol=1e-6)
    # heading 0: the show frame is plain ENU about the origin
    o0 = GeoOrigin(47.397742, 8.545594, 488.0)
    lat, lon, alt = o0.show_to_geodetic(np.array([100.0, 0.0, 0.0]))
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, 47.397742, 8.545594, 488.0)
    assert np.allclose([e, n, u], [100.0, 0.0, 0.0], atol=1e-6)
    assert float(lon) > 8.545594 and np.isclose(float(lat), 47.397742, atol=1e-5)
