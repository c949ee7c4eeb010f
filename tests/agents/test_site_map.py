"""The site map export (agents.orderer.site_map): maps made offline in the simulation, stitched,
written, and loaded back the way ROS map_server loads a map (trinary mode, its thresholds), then
compared with every source map inside every hexagon. No chain needed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from site_map_reader import agreement, export_frame, load_files, pixel_centres

from agents.errors import run_cli
from agents.orderer.site_export import main
from agents.orderer.site_map import SiteMapError, read_cell_map, stitch, write_site
from sim.external_map import points_in_polygon
from sim.grid import GoldbergGrid, body_radius_m, frame_for_cells, seven_hexagons
from sim.jobs import map_hexagon
from sim.outputs import write_outputs
from sim.scenario import scenario_from_dict
from sim.world import build_world

RES = 0.1  # coarse, so three cells map in a few seconds


@pytest.fixture(scope="module")
def grid() -> GoldbergGrid:
    return GoldbergGrid.for_cell_size(body_radius_m("moon"), 4.0)


@pytest.fixture(scope="module")
def made(grid: GoldbergGrid, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Three neighbouring cells mapped by one robot on a rocky site of five cells, each map
    written as a robot writes it (map.pgm, map.yaml in the site's frame, metrics.json)."""
    patch = seven_hexagons(grid, 10.0, 20.0)
    site_cells = [int(c) for c in patch.cells[:5]]
    mapped = site_cells[:3]
    data = {
        "name": "site-map test",
        "seed": 3,
        "mode": "centroids",
        "resolution_m": RES,
        "terrain": {"rock_density_per_m2": 0.08},
        "hexagons": {"layout": "grid", "body": "moon", "edge_m": 4.0, "cells": site_cells},
        "robots": [{"name": "r1", "start": [0.0, 0.0, 0.0]}],
    }
    site_path = tmp_path_factory.mktemp("site") / "site.toml"
    site_path.write_text(
        f'name = "t"\nseed = 3\nmode = "centroids"\nresolution_m = {RES}\n'
        f"[terrain]\nrock_density_per_m2 = 0.08\n"
        f'[hexagons]\nlayout = "grid"\nbody = "moon"\nedge_m = 4.0\ncells = {site_cells}\n'
        '[[robots]]\nname = "r1"\nstart = [0.0, 0.0, 0.0]\n'
    )
    world = build_world(scenario_from_dict(data))
    folders = {}
    for cell in mapped:
        result = map_hexagon(world, "r1", str(cell))
        folder = site_path.parent / f"cell-{cell}"
        write_outputs(result, folder, bag=False)
        folders[cell] = folder
    return {
        "site": site_path,
        "site_frame": frame_for_cells(grid, np.asarray(site_cells, dtype=np.uint64)),
        "folders": folders,
        "polygons": {c: world.hexagon(str(c)).polygon for c in mapped},
    }


def test_export_loads_as_one_map_and_agrees_with_every_source_map_inside_its_hexagon(
    grid: GoldbergGrid, made: dict, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    argv = ["--site", str(made["site"]), "--out", str(tmp_path)]
    assert run_cli(main, [*argv, *map(str, made["folders"].values())]) == 0
    assert "site map of 3 cells" in capsys.readouterr().out
    assert {p.name for p in tmp_path.iterdir()} >= {"site.pgm", "site.yaml", "site.png"}
    meta, site = load_files(tmp_path / "site.yaml")
    assert meta["resolution"] == pytest.approx(RES)
    frame = export_frame(grid, (tmp_path / "site.yaml").read_text())
    centres = pixel_centres(meta, site)
    occupied = 0
    for cell, folder in made["folders"].items():
        src_meta, src = load_files(folder / "map.yaml")
        poly = frame.polygons([cell])[0]
        # the source map is in the site's frame: a shift of the frames' origins, in the plane
        shift = made["polygons"][cell].mean(axis=0) - poly.mean(axis=0)
        a = agreement(meta, site, poly, src_meta, src, shift)
        assert a.pixels > 3000 and a.covered, "the source map covers its whole hexagon"
        assert a.unexplained == 0, f"cell {cell}: {a.unexplained} pixels unlike the source map"
        assert a.differ < 0.01, f"cell {cell}: {a.differ:.2%} of pixels differ"
        assert a.known > 0.9, f"cell {cell} is mapped, so the export knows it"
        occupied += a.occupied
    assert occupied > 20, "rocks are in the maps, so some pixels are occupied"
    near_any = np.zeros(len(centres), dtype=bool)
    for cell in made["folders"]:
        poly = frame.polygons([cell])[0]
        for dx, dy in ((0, 0), (RES, 0), (-RES, 0), (0, RES), (0, -RES)):
            near_any |= points_in_polygon(centres + [dx, dy], poly)
    assert (site.reshape(-1)[~near_any] == -1).all(), "ground of no exported cell is unknown"


def test_a_map_in_its_cells_own_frame_lands_in_the_same_place(grid: GoldbergGrid, made: dict):
    """An external map written without an offset is in frame cell_<id>; the export finds it."""
    cell, folder = next(iter(made["folders"].items()))
    pgm = (folder / "map.pgm").read_bytes()
    text = (folder / "map.yaml").read_text()
    meta = yaml.safe_load(text)
    in_site = read_cell_map(cell, pgm=pgm, yaml_text=text)
    own = grid.cell_to_xyz(np.asarray([cell], dtype=np.uint64))[0]
    sx, sy = made["site_frame"].xyz_to_local(own[None])
    x0, y0, _ = meta["origin"]
    moved = text.replace(
        f"origin: [{x0:.6f}, {y0:.6f}, 0.0]",
        f"origin: [{x0 - float(sx[0]):.6f}, {y0 - float(sy[0]):.6f}, 0.0]",
    )
    assert moved != text
    in_cell = read_cell_map(cell, pgm=pgm, yaml_text=moved)
    a = stitch(grid, [in_site], candidates=[made["site_frame"]])
    b = stitch(grid, [in_cell], candidates=[made["site_frame"]])
    assert (a.occupancy == b.occupancy).mean() > 0.995
    assert (a.occupancy >= 0).sum() > 1000


def test_a_map_of_another_cell_is_refused(grid: GoldbergGrid, made: dict) -> None:
    (cell_a, folder), (cell_b, _) = list(made["folders"].items())[:2]
    wrong = read_cell_map(
        cell_b,
        pgm=(folder / "map.pgm").read_bytes(),
        yaml_text=(folder / "map.yaml").read_text(),
    )
    with pytest.raises(SiteMapError, match=f"cell {cell_b}: the map's extent is .* off the cell"):
        stitch(grid, [wrong], candidates=[made["site_frame"]])


def test_two_maps_of_one_cell_mine_wins(grid: GoldbergGrid, made: dict) -> None:
    cell, folder = next(iter(made["folders"].items()))
    pgm, text = (folder / "map.pgm").read_bytes(), (folder / "map.yaml").read_text()
    theirs = read_cell_map(cell, pgm=pgm, yaml_text=text, mine=False, asset_id=1)
    blank = read_cell_map(cell, pgm=pgm, yaml_text=text, asset_id=2)
    blank = type(blank)(cell, np.zeros_like(blank.occupancy), blank.resolution, blank.origin)
    site = stitch(grid, [blank, theirs], candidates=[made["site_frame"]])
    assert site.cells == [cell] and site.mine == [True]
    assert set(np.unique(site.occupancy[site.owner == 0])) == {0}  # the all-free map, mine


def test_the_png_outlines_every_cell_and_the_yaml_names_them(
    grid: GoldbergGrid, made: dict, tmp_path: Path
) -> None:
    maps = [
        read_cell_map(
            c, pgm=(f / "map.pgm").read_bytes(), yaml_text=(f / "map.yaml").read_text(),
            mine=i != 1,
        )
        for i, (c, f) in enumerate(made["folders"].items())
    ]  # fmt: skip
    paths = write_site(stitch(grid, maps, candidates=[made["site_frame"]]), tmp_path)
    from PIL import Image

    with Image.open(paths["site.png"]) as im:
        rgb = np.asarray(im.convert("RGB")).reshape(-1, 3)
    brown, blue = (176, 96, 32), (40, 90, 200)
    assert (rgb == brown).all(axis=1).sum() > 200, "my cells' outlines are brown"
    assert (rgb == blue).all(axis=1).sum() > 100, "the other's outline is blue"
    text = paths["site.yaml"].read_text()
    assert f"# cells: {','.join(str(c) for c in made['folders'])}" in text


def test_folder_export_of_a_missing_folder_is_one_error_line(
    made: dict, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    argv = ["--site", str(made["site"]), "--out", str(tmp_path), str(tmp_path / "nope")]
    assert run_cli(main, argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "not a map folder" in lines[0]
