"""Pictures of the grid: small Goldberg polyhedra with their pentagons, the spread of cell areas,
and the paper's seven adjacent lunar 4 m hexagons in one flat local frame."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from sim.grid.bodies import BODIES  # noqa: E402
from sim.grid.frame import seven_hexagons
from sim.grid.grid import GoldbergGrid  # noqa: E402
from sim.grid.icosahedron import ICOSAHEDRON  # noqa: E402


def _view(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rows: screen x, screen y, towards the viewer, for an orthographic view from (lat, lon)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    toward = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    east = np.array([-np.sin(lon), np.cos(lon), 0.0])
    north = np.cross(toward, east)
    return np.stack([east, north, toward])


def _globe(ax, grid: GoldbergGrid, view: np.ndarray, values=None, cmap="viridis", title=""):
    ids = grid.all_cells()
    corners = grid.boundary_xyz(ids)  # (N, 6, 3)
    pent = grid.is_pentagon(ids)
    corners[pent, 5] = corners[pent, 4]
    centres = grid.cell_to_xyz(ids)
    depth = centres @ view[2]
    front = depth > 0.05
    screen = corners[front] @ view[:2].T
    order = np.argsort(depth[front])
    polys = [screen[k] for k in order]
    if values is None:
        colours = np.where(
            pent[front][order, None], [[0.85, 0.2, 0.15, 1.0]], [[0.8, 0.85, 0.9, 1]]
        )
        coll = PolyCollection(polys, facecolors=colours, edgecolors="0.25", linewidths=0.5)
    else:
        coll = PolyCollection(polys, array=values[front][order], cmap=cmap, edgecolors="none")
    ax.add_collection(coll)
    # icosahedron edges, as great-circle arcs, on the visible side
    verts = ICOSAHEDRON.vertices
    for f in ICOSAHEDRON.faces:
        for k in range(3):
            a, b = verts[f[k]], verts[f[(k + 1) % 3]]
            t = np.linspace(0, 1, 40)[:, None]
            arc = a * (1 - t) + b * t
            arc /= np.linalg.norm(arc, axis=1, keepdims=True)
            vis = arc @ view[2] > 0
            xy = arc @ view[:2].T
            ax.plot(np.where(vis, xy[:, 0], np.nan), np.where(vis, xy[:, 1], np.nan), "k:", lw=0.6)
    ax.add_patch(plt.Circle((0, 0), 1.0, fill=False, lw=1.0, color="0.3"))
    ax.set_xlim(-1.05, 1.05)
    ax.set_ylim(-1.05, 1.05)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=10)
    return coll


def write_picture(path: str | Path) -> Path:
    """A 2 x 2 figure: GP(8, 0) and GP(5, 3) globes with pentagons in red, relative hexagon
    areas on GP(32, 0), and the seven adjacent 4 m hexagons at the lunar south pole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 2, figsize=(12, 12))
    view = _view(25.0, 20.0)
    g8 = GoldbergGrid(8, 0, 1.0)
    _globe(axes[0, 0], g8, view, title=f"GP(8, 0), class I: {g8.cell_count} cells, 12 pentagons")
    g53 = GoldbergGrid(5, 3, 1.0)
    _globe(
        axes[0, 1], g53, view, title=f"GP(5, 3), class III: {g53.cell_count} cells, 12 pentagons"
    )

    g32 = GoldbergGrid(32, 0, 1.0)
    ids = g32.all_cells()
    area = g32.area_m2(ids)
    rel = area / area[~g32.is_pentagon(ids)].mean()
    rel[g32.is_pentagon(ids)] = np.nan
    hexa = rel[~np.isnan(rel)]
    coll = _globe(
        axes[1, 0],
        g32,
        _view(60.0, 50.0),
        values=rel,
        cmap="coolwarm",
        title=(
            f"GP(32, 0): hexagon area / mean, max/min {hexa.max() / hexa.min():.3f}\n"
            "(equal-area Snyder placement; pentagons blank)"
        ),
    )
    coll.set_clim(0.98, 1.02)
    fig.colorbar(coll, ax=axes[1, 0], fraction=0.04, pad=0.02)

    moon = GoldbergGrid.for_cell_size(BODIES["moon"], 4.0)
    patch = seven_hexagons(moon, -89.9, 0.0)
    ax = axes[1, 1]
    for k, (cell, poly) in enumerate(zip(patch.cells, patch.polygons, strict=True)):
        closed = np.vstack([poly, poly[:1]])
        ax.fill(closed[:, 0], closed[:, 1], color="#e8d3a8" if k == 0 else "#f4ecd8", ec="0.2")
        cx, cy = poly.mean(axis=0)
        ax.text(cx, cy, str(int(cell)), ha="center", va="center", fontsize=7)
    lat, lon = patch.frame.origin_latlon
    ax.set_title(
        f"Moon GP({moon.m}, 0), 4 m edges: the 7 adjacent hexagons\n"
        f"at lat {lat:.4f}, lon {lon:.4f} (local east-north frame, metres)",
        fontsize=10,
    )
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
