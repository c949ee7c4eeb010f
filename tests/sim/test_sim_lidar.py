"""The vectorised lidar against geometry worked out by hand and against pymunk's own queries."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from sim.lidar import LidarSpec, Obstacles, add_noise, cast, cast_pymunk
from sim.scenario import default_scenario
from sim.terrain import TerrainParams, generate_terrain
from sim.world import build_world

EXACT = LidarSpec(noise_sigma_m=0.0)


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _edges(polys: list[np.ndarray]) -> np.ndarray:
    return np.vstack([np.hstack([p, np.roll(p, -1, axis=0)]) for p in polys])


def test_ranges_in_a_room_match_the_analytic_distances() -> None:
    # A 4 m x 3 m room (walls as outside boxes); the lidar 1 m from the west wall, 1 m up.
    walls = [_box(-1, -1, 5, 0), _box(-1, 3, 5, 4), _box(-1, 0, 0, 3), _box(4, 0, 5, 3)]
    spec = LidarSpec(n_rays=360, range_max_m=10.0, noise_sigma_m=0.0)
    h = 0.3
    r = cast(np.array([[1.0, 1.0]]), np.array([h]), spec, Obstacles.of(_edges(walls)))[0]
    a = h + spec.angles
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, 3.0 / c, np.where(c < 0, -1.0 / c, np.inf))
        ty = np.where(s > 0, 2.0 / s, np.where(s < 0, -1.0 / s, np.inf))
    np.testing.assert_allclose(r, np.minimum(tx, ty), rtol=0, atol=1e-12)


def test_range_limit_and_other_robots() -> None:
    # One box 2 m east; a robot body (circle r = 0.1) 1.5 m north; nothing else.
    box = Obstacles.of(_edges([_box(2.0, -0.2, 2.5, 0.2)]))
    bodies = np.array([[0.0, 0.0, 0.1], [0.0, 1.5, 0.1]])  # row 0 is the lidar's own body
    spec = LidarSpec(n_rays=8, range_max_m=3.5, noise_sigma_m=0.0)  # rays every 45 degrees
    r = cast(np.array([[0.0, 0.0]]), np.array([0.0]), spec, box, bodies, np.array([0]))[0]
    assert r[0] == pytest.approx(2.0, abs=1e-12)  # east: the box face
    assert r[2] == pytest.approx(1.4, abs=1e-12)  # north: the other robot, 1.5 - 0.1
    assert np.isinf(r[[1, 3, 4, 5, 6, 7]]).all()  # nothing within 3.5 m, own body ignored
    short = LidarSpec(n_rays=8, range_max_m=1.0, noise_sigma_m=0.0)
    assert np.isinf(cast(np.array([[0.0, 0.0]]), np.array([0.0]), short, box)[0]).all()


@pytest.mark.parametrize("density", [0.04, 0.4])
def test_agrees_with_pymunk_segment_queries(density: float) -> None:
    terrain = generate_terrain((-10, -10, 10, 10), TerrainParams(rock_density_per_m2=density), 11)
    space = pymunk.Space()
    space.add(*[pymunk.Poly(space.static_body, [tuple(v) for v in p]) for p in terrain.polygons])
    rng = np.random.default_rng(4)
    pts = rng.uniform(-9.5, 9.5, (400, 2))
    pts = pts[~terrain.occupied(pts)][:60]
    heads = rng.uniform(-7, 7, len(pts))
    ours = cast(pts, heads, EXACT, Obstacles.of(terrain.segments))  # all lidars in one call
    hits = 0
    for p, h, row in zip(pts, heads, ours, strict=True):
        ref = cast_pymunk(space, tuple(p), float(h), EXACT)
        np.testing.assert_array_equal(np.isfinite(row), np.isfinite(ref))
        fin = np.isfinite(ref)
        hits += int(fin.sum())
        np.testing.assert_allclose(row[fin], ref[fin], rtol=0, atol=1e-9)
    assert hits > 1000  # the comparison really saw obstacles


def test_world_scan_sees_other_robot_and_matches_pymunk() -> None:
    world = build_world(default_scenario(seed=7))
    r1, r2 = world.robots["r1"], world.robots["r2"]
    r2.body.position = (r1.body.position.x + 1.0, r1.body.position.y)
    world.space.reindex_shapes_for_body(r2.body)
    exact = LidarSpec(noise_sigma_m=0.0)
    ours = cast(
        np.array([tuple(r1.body.position)]),
        np.array([r1.body.angle]),
        exact,
        world.obstacles,
        np.array([[*r.body.position, r.spec.radius_m] for r in (r1, r2)]),
        np.array([0]),
    )[0]
    ref = cast_pymunk(world.space, tuple(r1.body.position), r1.body.angle, exact, r1.shape.filter)
    fin = np.isfinite(ref)
    np.testing.assert_allclose(ours[fin], ref[fin], atol=1e-9)
    assert ours[0] == pytest.approx(1.0 - r2.spec.radius_m, abs=1e-9)  # straight ahead: r2


def test_noise_is_gaussian_with_the_stated_sigma() -> None:
    spec = LidarSpec(noise_sigma_m=0.01)
    true = np.full((200, spec.n_rays), 2.0)
    true[:, :10] = np.inf
    noisy = add_noise(true, spec, np.random.default_rng(0))
    err = noisy[:, 10:] - true[:, 10:]
    assert abs(err.mean()) < 5e-4
    assert err.std() == pytest.approx(0.01, rel=0.03)
    assert np.isinf(noisy[:, :10]).all()
    close = add_noise(np.full((1, spec.n_rays), 0.05), spec, np.random.default_rng(0))
    assert np.isinf(close).all()  # under range_min: no reading
    assert math.isclose(spec.angles[1], 2 * math.pi / 360)
