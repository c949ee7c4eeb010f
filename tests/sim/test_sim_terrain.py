"""Procedural terrain: reproducible, keeps starts clear, and pymunk sees the same obstacles."""

from __future__ import annotations

import numpy as np
import pymunk

from sim.scenario import default_scenario
from sim.terrain import TerrainParams, generate_terrain
from sim.world import build_world

BOUNDS = (-12.0, -10.0, 12.0, 10.0)


def test_same_seed_same_terrain_other_seed_other_terrain() -> None:
    a = generate_terrain(BOUNDS, TerrainParams(), 5)
    b = generate_terrain(BOUNDS, TerrainParams(), 5)
    c = generate_terrain(BOUNDS, TerrainParams(), 6)
    assert a.kinds == b.kinds
    np.testing.assert_array_equal(a.segments, b.segments)
    assert not (len(a.segments) == len(c.segments) and np.array_equal(a.segments, c.segments))


def test_terrain_has_rocks_boulders_and_rims_all_convex_ccw() -> None:
    t = generate_terrain(BOUNDS, TerrainParams(crater_density_per_m2=0.01), 3)
    assert {"rock", "boulder", "rim", "wall"} <= set(t.kinds)
    for poly in t.polygons:
        e = np.roll(poly, -1, axis=0) - poly
        turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        assert (turn > -1e-12).all()  # every corner turns left: convex, counter-clockwise


def test_starts_are_kept_clear() -> None:
    starts = [(0.0, 0.0), (5.0, 5.0)]
    dense = TerrainParams(rock_density_per_m2=0.5, clearance_m=0.7)
    t = generate_terrain(BOUNDS, dense, 1, keep_clear=starts)
    ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    for x, y in starts:
        ring = np.array([[x, y]]) + 0.7 * np.column_stack([np.cos(ang), np.sin(ang)])
        assert not t.occupied(ring).any()
        assert not t.occupied(np.array([[x, y]])).any()


def test_ground_truth_agrees_with_pymunk() -> None:
    world = build_world(default_scenario(seed=7))
    pts = np.random.default_rng(2).uniform(-14, 14, (3000, 2))
    ours = world.terrain.occupied(pts)
    static = world.space.static_body
    theirs = np.array(
        [
            any(
                q.shape.body is static
                for q in world.space.point_query(tuple(p), 0.0, pymunk.ShapeFilter())
            )
            for p in pts
        ]
    )
    assert ours.sum() > 5
    np.testing.assert_array_equal(ours, theirs)
