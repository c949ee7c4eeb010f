"""Maps from a real robot: a synthetic SLAM map of a Goldberg cell, written as a ROS 2 bag with
rosbags the way a robot running SLAM Toolbox records it (map in `map`, a static transform from
the cell's frame), is placed, checked against the order, cut to the cell and written as the
files a simulated job leaves."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from fixtures import slam_bag
from fixtures.slam_bag import ROCKS, slam_grid
from rosbags.rosbag2 import Reader

from sim import rosmsgs as rm
from sim.external_map import (
    ExternalMapError,
    MapRequirement,
    cell_polygon,
    fit_to_cell,
    import_map,
    occupancy_from_pixels,
    read_map,
    read_map_server,
)
from sim.geometry import Pose, points_in_polygon
from sim.grid import GoldbergGrid, seven_hexagons
from sim.outputs import pgm_bytes, write_outputs

MOON = GoldbergGrid.for_cell_size(1_737_400.0, 4.0)
CELL = int(seven_hexagons(MOON, 10.0, 20.0).cells[0])
ORDER = MapRequirement(resolution_mm=50, min_coverage_permille=950)


def write_slam_bag(path: Path, map_in_cell: Pose, **kw) -> np.ndarray:
    return slam_bag.write_slam_bag(path, CELL, map_in_cell, **kw)


def test_a_slam_bag_is_placed_by_its_static_transform_and_copied_cell_for_cell(
    tmp_path: Path,
) -> None:
    map_in_cell = Pose(0.35, -0.6, 0.0)  # a whole number of cells: the crop must be an exact copy
    src_cells = write_slam_bag(tmp_path / "slam", map_in_cell)
    cm, paths = import_map(
        tmp_path / "slam", MOON, CELL, ORDER, tmp_path / "out", offset=(10.0, 20.0)
    )
    polygon = cell_polygon(MOON, CELL)
    assert cm.frame == f"cell_{CELL}" and cm.source_frame == "map"
    assert cm.coverage_permille == 1000.0  # free everywhere within 5 m of the centre
    # Each output cell is the source cell under it (source grid: origin (-6, -5) in `map`).
    ny, nx = cm.cells.shape
    c0 = round((cm.origin[0] - (map_in_cell.x - 6.0)) / 0.05)
    r0 = round((cm.origin[1] - (map_in_cell.y - 5.0)) / 0.05)
    window = src_cells[r0 : r0 + ny, c0 : c0 + nx]
    np.testing.assert_array_equal(cm.cells[cm.inside], window[cm.inside])
    assert (cm.cells[~cm.inside] == -1).all()
    # The cell fills the crop: the inside mask is the polygon, the box its bounding box.
    centres = np.stack(
        np.meshgrid(
            cm.origin[0] + (np.arange(nx) + 0.5) * 0.05, cm.origin[1] + (np.arange(ny) + 0.5) * 0.05
        ),
        axis=-1,
    )
    np.testing.assert_array_equal(cm.inside, points_in_polygon(centres, polygon))
    assert cm.origin[0] <= polygon[:, 0].min() and cm.origin[0] + nx * 0.05 >= polygon[:, 0].max()
    # The files: a map_server pair that reads back as the same cells, the origin moved by offset.
    meta = yaml.safe_load(paths["yaml"].read_text())
    np.testing.assert_allclose(
        meta["origin"][:2], [cm.origin[0] + 10.0, cm.origin[1] + 20.0], atol=1e-6
    )
    back = read_map_server(paths["yaml"])
    np.testing.assert_array_equal(back.cells, cm.cells)
    assert paths["png"].stat().st_size > 1000 and paths["json"].is_file()
    with Reader(paths["bag"].parent) as reader:
        ((conn, _, data),) = [m for m in reader.messages() if m[0].topic == "/map"]
        grid = rm.deserialize(data, conn.msgtype)
    assert grid.header.frame_id == f"cell_{CELL}"
    np.testing.assert_array_equal(grid.data.reshape(ny, nx), cm.cells)
    # Odometry gives what the drive took: 6 m in 60 s, the path drawn in the cell frame.
    assert cm.distance_m == pytest.approx(6.0) and cm.time_s == pytest.approx(60.0)
    np.testing.assert_allclose(cm.trajectory[0], [-3.0 + 0.35, 0.5 - 0.6], atol=1e-9)


def test_a_rotated_slam_map_puts_the_rocks_where_they_are(tmp_path: Path) -> None:
    map_in_cell = Pose(-0.42, 0.17, math.radians(30.0))
    write_slam_bag(tmp_path / "slam.bag", map_in_cell)
    cm, _ = import_map(tmp_path / "slam.bag" / "slam.bag.mcap", MOON, CELL, ORDER, tmp_path / "out")
    assert cm.coverage_permille == 1000.0
    res = cm.resolution
    ny, nx = cm.cells.shape
    gx, gy = np.meshgrid(
        cm.origin[0] + (np.arange(nx) + 0.5) * res, cm.origin[1] + (np.arange(ny) + 0.5) * res
    )
    for rx, ry, r in ROCKS:
        d = np.hypot(gx - rx, gy - ry)
        assert (cm.cells[(d < r - res) & cm.inside] == 100).all()  # well inside: occupied
        assert (cm.cells[(d > r + res) & (d < r + 0.5) & cm.inside] == 0).all()  # around: free


def test_refusals_say_what_is_wrong(tmp_path: Path) -> None:
    write_slam_bag(tmp_path / "coarse", Pose(0.0, 0.0, 0.0), res=0.1)
    with pytest.raises(ExternalMapError, match="coarser than the ordered 0.05 m"):
        import_map(tmp_path / "coarse", MOON, CELL, ORDER, tmp_path / "o1")
    # A coarser order accepts it.
    import_map(tmp_path / "coarse", MOON, CELL, MapRequirement(100, 950), tmp_path / "o2")
    write_slam_bag(tmp_path / "partial", Pose(0.0, 0.0, 0.0), seen_radius=2.5)
    with pytest.raises(
        ExternalMapError, match=r"covers \d+ per mille of cell \d+, below the ordered 950"
    ):
        import_map(tmp_path / "partial", MOON, CELL, ORDER, tmp_path / "o3")
    write_slam_bag(tmp_path / "unlinked", Pose(0.0, 0.0, 0.0), link=False)
    with pytest.raises(ExternalMapError, match=f"record a static transform cell_{CELL} -> map"):
        import_map(tmp_path / "unlinked", MOON, CELL, ORDER, tmp_path / "o4")
    # ... unless the operator declares where the map frame lies.
    src = read_map(tmp_path / "unlinked")
    assert (
        fit_to_cell(src, CELL, cell_polygon(MOON, CELL), ORDER, Pose(0, 0, 0)).coverage_permille
        == 1000
    )
    with pytest.raises(ExternalMapError, match="not a rosbag2 bag"):
        read_map(tmp_path)
    with pytest.raises(ExternalMapError, match="no map at"):
        read_map(tmp_path / "missing.mcap")
    # A bag that ties its map to one cell is no map of another cell.
    write_slam_bag(tmp_path / "good", Pose(0.0, 0.0, 0.0))
    other = int(seven_hexagons(MOON, 10.0, 20.0).cells[1])
    with pytest.raises(ExternalMapError, match=f"not the cell's 'cell_{other}'"):
        import_map(tmp_path / "good", MOON, other, ORDER, tmp_path / "o5")


def test_map_server_files_follow_nav2s_rules() -> None:
    # occupancy = 1 - shade: 0 -> 1.0, 205 -> 0.196, 254 -> 0.004, 128 -> 0.498
    px = np.array([[0, 205, 254, 128]], np.uint8)[..., None].repeat(3, axis=-1)
    assert occupancy_from_pixels(px, "trinary", False, 0.65, 0.196).tolist() == [[100, -1, 0, -1]]
    # nav2's default free_thresh 0.25 reads map_saver's unknown 205 as free: why our YAML says 0.196
    assert occupancy_from_pixels(px, "trinary", False, 0.65, 0.25).tolist() == [[100, 0, 0, -1]]
    # negate: occupancy = shade, so 205 (0.804) is occupied
    assert occupancy_from_pixels(px, "trinary", True, 0.65, 0.196).tolist() == [[0, 100, 100, -1]]
    assert occupancy_from_pixels(px, "scale", False, 0.65, 0.196).tolist() == [[100, 0, 0, 67]]
    raw = np.array([[0, 50, 100, 101]], np.uint8)[..., None].repeat(3, axis=-1)
    assert occupancy_from_pixels(raw, "raw", False, 0.65, 0.25).tolist() == [[0, 50, 100, -1]]


def test_the_simulations_own_map_files_read_back_exactly(rocky_h4, tmp_path: Path) -> None:
    """map_server semantics on the sim's map.yaml: every cell as the simulation classified it
    (with free_thresh 0.25 every unknown cell would have come back free)."""
    paths = write_outputs(rocky_h4, tmp_path / "h4", bag=False)
    src = read_map_server(paths["yaml"])
    np.testing.assert_array_equal(src.cells, rocky_h4.map_trinary())
    assert src.origin.as_list()[:2] == pytest.approx(list(rocky_h4.grid.origin))
    assert src.frame is None and src.resolution == pytest.approx(0.05)


def test_map_server_files_in_the_cell_frame_import_like_a_bag(tmp_path: Path) -> None:
    cells, origin = slam_grid(Pose(0.0, 0.0, 0.0))
    (tmp_path / "m.pgm").write_bytes(pgm_bytes(np.where(cells == 100, 100, cells)))
    (tmp_path / "m.yaml").write_text(
        f"image: m.pgm\nmode: trinary\nresolution: 0.05\norigin: [{origin.x}, {origin.y}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    cm, _ = import_map(tmp_path / "m.yaml", MOON, CELL, ORDER, tmp_path / "out")
    assert cm.source_frame is None and cm.coverage_permille == 1000.0
    assert cm.distance_m is None  # map_server files carry no odometry
    # A declared frame pose moves the map: 1 m east shifts the first rock 1 m west in the map.
    moved = fit_to_cell(
        read_map(tmp_path / "m.yaml"), CELL, cell_polygon(MOON, CELL), ORDER, Pose(1.0, 0.0, 0.0)
    )
    res = cm.resolution
    ny, nx = cm.cells.shape
    rx, ry, _ = ROCKS[0]
    col, row = math.floor((rx - cm.origin[0]) / res), math.floor((ry - cm.origin[1]) / res)
    assert cm.cells[row, col] == 100
    mcol = math.floor((rx - moved.origin[0]) / res)
    mrow = math.floor((ry - moved.origin[1]) / res)
    assert moved.cells[mrow, mcol] == 0  # the rock is now 1 m further east
    assert moved.cells[mrow, math.floor((rx + 1.0 - moved.origin[0]) / res)] == 100
