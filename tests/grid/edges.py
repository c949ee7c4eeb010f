"""Points where a Goldberg grid's cell ids change hands between the icosahedron's faces."""

from __future__ import annotations

import numpy as np

from sim.grid.icosahedron import ICOSAHEDRON


def near_edges_and_corners(
    rng: np.random.Generator,
    *,
    per_edge: int,
    edge_noise: float,
    per_corner: int,
    corner_noise: float,
) -> np.ndarray:
    """Unit vectors a hair (Gaussian `*_noise`) off every face edge (each drawn once per face
    it bounds) and every corner, where float care in the id arithmetic matters most."""
    pts = []
    for f in ICOSAHEDRON.faces:
        for k in range(3):
            a, b = ICOSAHEDRON.vertices[f[k]], ICOSAHEDRON.vertices[f[(k + 1) % 3]]
            t = rng.random((per_edge, 1))
            p = a * (1 - t) + b * t
            pts.append(p + rng.normal(scale=edge_noise, size=p.shape))
    corners = np.repeat(ICOSAHEDRON.vertices, per_corner, axis=0)
    pts.append(corners + rng.normal(scale=corner_noise, size=corners.shape))
    q = np.concatenate(pts)
    return q / np.linalg.norm(q, axis=1, keepdims=True)
