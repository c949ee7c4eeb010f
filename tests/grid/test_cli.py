"""`python -m sim.grid`: what it prints, and one clear error line for bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest
from PIL import Image

from sim.grid.cli import main


def test_moon_4m(capsys) -> None:
    assert main(["--body", "moon", "--edge", "4"]) == 0
    out = capsys.readouterr().out
    assert "GP(302078, 0), class I, T = 91,251,118,084" in out
    assert "912,511,180,842 = 912,511,180,830 hexagons + 12 pentagons" in out
    assert "nominal edge    3.999997" in out
    line = next(x for x in out.splitlines() if x.startswith("hexagon area"))
    ratio = float(line.rsplit("max/min", 1)[1])
    assert 1.0 < ratio <= 1.2


def test_cell_at_a_point_and_by_id(capsys) -> None:
    assert main(["--at", "-89.5", "0", "--no-spread"]) == 0
    out = capsys.readouterr().out
    assert "centre          lat -89.5000" in out
    cell = out.split()[1]
    assert main(["--cell", cell]) == 0
    again = capsys.readouterr().out
    assert again == out
    assert len(again.split("neighbours")[1].splitlines()[0].split()) == 6


def test_any_sphere(capsys) -> None:
    assert main(["--m", "5", "--n", "3", "--radius-km", "1"]) == 0
    out = capsys.readouterr().out
    assert "GP(5, 3), class III, T = 49" in out
    assert "492 cells (all)" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--body", "pluto"], "unknown body 'pluto'"),
        (["--edge", "-1"], "edge must be a positive number"),
        (["--m", "0"], "needs m >= 1"),
        (["--edge", "4", "--m", "3"], "either --edge or --m"),
        (["--cell", "12345"], "12345 is not a cell id"),
        (["--cell", "-5"], "-5 is not a cell id"),
        (["--at", "95", "0"], "latitude must lie in [-90, 90]"),
        (["--radius-km", "0"], "radius must be a positive number"),
    ],
)
def test_bad_input_is_one_error_line(capsys, args: list[str], message: str) -> None:
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]


def test_module_entry_point() -> None:
    ok = subprocess.run(
        [sys.executable, "-m", "sim.grid", "--no-spread"], capture_output=True, text=True
    )
    assert ok.returncode == 0 and "GP(302078, 0)" in ok.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "sim.grid", "--at", "x", "0"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_picture(tmp_path) -> None:
    path = tmp_path / "sub" / "grid.png"
    assert main(["--plot", str(path)]) == 0
    with Image.open(path) as img:
        assert img.size == (1320, 1320)
        colours = img.convert("RGB").getcolors(maxcolors=1_000_000)
    assert len(colours) > 100  # a drawing, not a blank page
