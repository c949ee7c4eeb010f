"""The files a mapped hexagon produces load back as what they claim to be."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from site_map_reader import read_pgm

from sim.jobs import MappingResult
from sim.outputs import write_outputs


@pytest.fixture(scope="module")
def written(rocky_h4: MappingResult, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return write_outputs(rocky_h4, tmp_path_factory.mktemp("h4"))


def test_pgm_is_the_trinary_map_top_row_first(
    written: dict[str, Path], rocky_h4: MappingResult
) -> None:
    img = read_pgm(written["pgm"].read_bytes())
    assert set(np.unique(img)) <= {0, 205, 254}
    t = rocky_h4.map_trinary()
    expected = np.select([t == 0, t == 100], [254, 0], 205)[::-1]
    np.testing.assert_array_equal(img, expected)
    assert (img == 0).sum() > 20 and (img == 254).sum() > 10000


def test_yaml_has_the_map_server_fields(written: dict[str, Path], rocky_h4: MappingResult) -> None:
    meta = yaml.safe_load(written["yaml"].read_text())
    assert meta["image"] == "map.pgm"
    assert (written["yaml"].parent / meta["image"]).is_file()
    assert meta["mode"] == "trinary"
    assert meta["resolution"] == pytest.approx(0.05)
    assert len(meta["origin"]) == 3
    np.testing.assert_allclose(meta["origin"][:2], rocky_h4.grid.origin)
    assert meta["negate"] == 0
    assert meta["occupied_thresh"] == pytest.approx(0.65)
    assert meta["free_thresh"] == pytest.approx(0.196)  # 205 (occupancy 0.196) stays unknown
    # The map's extent covers the hexagon.
    img = read_pgm(written["pgm"].read_bytes())
    x0, y0 = meta["origin"][:2]
    xmin, ymin, xmax, ymax = rocky_h4.hexagon.bbox
    assert x0 <= xmin and y0 <= ymin
    assert x0 + img.shape[1] * meta["resolution"] >= xmax
    assert y0 + img.shape[0] * meta["resolution"] >= ymax


def test_png_is_a_valid_image(written: dict[str, Path]) -> None:
    with Image.open(written["png"]) as im:
        im.verify()
    with Image.open(written["png"]) as im:
        assert im.format == "PNG" and im.mode == "RGB"
        assert im.width >= 300 and im.height >= 300
        pixels = np.asarray(im)
    red = (pixels[..., 0] > 180) & (pixels[..., 1] < 80) & (pixels[..., 2] < 80)
    assert red.sum() > 100  # the driven path is drawn


def test_metrics_json(written: dict[str, Path], rocky_h4: MappingResult) -> None:
    m = json.loads(written["json"].read_text())
    for key in (
        "distance_m",
        "time_s",
        "energy_j",
        "coverage_permille",
        "accuracy",
        "planned",
        "robot",
    ):
        assert key in m
    assert m["hexagon"] == "h4" and m["robot"] == "r1"
    assert m["distance_m"] == pytest.approx(rocky_h4.distance_m, abs=1e-3)
    assert 0 < m["coverage_permille"] <= 1000
    assert m["planned"]["distance_m"] > 0
    assert m["files"]["pgm"] == "map.pgm"
