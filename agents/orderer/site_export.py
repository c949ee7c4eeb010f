"""Where a site map's sources come from: the map NFTs an orderer holds (metadata and files fetched
by CID and verified), or map folders on disk (`python -m agents.orderer.site_export`).

`agents.orderer.site_map` does the stitching on bytes and arrays; this module is its I/O edge,
shared by `orderer export-site` and the dashboard's "Export site map".

    python -m agents.orderer.site_export --site out/demo/site.toml --out docs/site-map \\
        out/demo/maps/*/job-*
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.errors import ConfigError, UserError, run_cli
from agents.market_view import fetch_map, owned_maps
from agents.orderer.site_map import CellMap, SiteMap, SiteMapError, read_cell_map, stitch
from market.content import ContentStoreError
from market.metadata import HexMapMetadata
from sim.grid import GoldbergGrid, LocalFrame, frame_for_cells

FILE_KINDS = ("pgm", "yaml", "png")


@dataclass(frozen=True)
class MapFile:
    name: str
    data: bytes
    content_type: str


def map_file(store: Any, metadata: HexMapMetadata, kind: str) -> MapFile:
    """One of a map NFT's files, fetched by the CID its metadata names (the store verifies the
    bytes against the CID; the PGM and PNG are checked against the metadata's hashes too)."""
    if kind not in FILE_KINDS:
        raise UserError(f"map files are {', '.join(FILE_KINDS)}, not {kind!r}")
    cid = getattr(metadata.files, kind)
    try:
        data = store.get(cid)
    except ContentStoreError as exc:
        raise UserError(
            f"cell {metadata.cell_id}: map {kind.upper()} not available: {exc}"
        ) from None
    want = {"pgm": metadata.files.pgm_sha256, "png": metadata.files.png_sha256}.get(kind)
    if want is not None and hashlib.sha256(data).hexdigest() != want:
        raise UserError(f"cell {metadata.cell_id}: the {kind.upper()} is not the metadata's")
    content_type = {"pgm": "image/x-portable-graymap", "yaml": "application/yaml"}
    return MapFile(f"cell-{metadata.cell_id}.{kind}", data, content_type.get(kind, "image/png"))


def cell_map_of(store: Any, metadata: HexMapMetadata, *, mine: bool, asset_id: int) -> CellMap:
    """The map an NFT's metadata names, read from its verified PGM and YAML."""
    pgm = map_file(store, metadata, "pgm").data
    yaml_text = map_file(store, metadata, "yaml").data
    try:
        return read_cell_map(
            metadata.cell_id, pgm=pgm, yaml_text=yaml_text, mine=mine, asset_id=asset_id
        )
    except SiteMapError as exc:
        raise UserError(str(exc)) from None


def held_cell_maps(agent: Any, cells: Sequence[int] | None = None) -> list[CellMap]:
    """The maps of `cells` (default: every cell) whose NFT the orderer holds, verified; a cell it
    holds no map of is a UserError naming it."""
    held = owned_maps(agent.algorand, agent.market, agent.store, agent.address)
    by_cell: dict[int, list[int]] = {}
    for m in held:
        by_cell.setdefault(m.cell_id, []).append(m.asset_id)
    wanted = list(dict.fromkeys(cells)) if cells else sorted(by_cell)
    if not wanted:
        raise UserError(f"{agent.config.name} holds no map NFT of market {agent.market.app_id}")
    missing = [c for c in wanted if c not in by_cell]
    if missing:
        raise UserError(
            f"{agent.config.name} holds no map of cell {missing[0]}"
            + (f" (nor of {len(missing) - 1} more)" if len(missing) > 1 else "")
            + f"; it holds maps of {len(by_cell)} cell(s)"
        )
    out = []
    for cell in wanted:
        for asset_id in sorted(by_cell[cell]):
            info = fetch_map(agent.algorand, agent.market, agent.store, asset_id)
            if info is None or not info.ok:
                why = "; ".join(info.problems) if info else "not a map NFT of this market"
                raise UserError(f"cell {cell}: map NFT {asset_id} does not check out: {why}")
            out.append(cell_map_of(agent.store, info.metadata, mine=True, asset_id=asset_id))
    return out


def site_frame_of(agent: Any, grid: GoldbergGrid) -> list[LocalFrame]:
    """The orderer's site frame (the robots' flat frame), when its config names a site."""
    path = getattr(agent.config, "site_path", None)
    if path is None:
        return []
    from agents.site import load_site

    try:
        site = load_site(path)
    except ConfigError:
        return []
    return [frame_for_cells(grid, np.asarray(site.cell_ids, dtype=np.uint64))]


def export_held(agent: Any, cells: Sequence[int] | None = None) -> SiteMap:
    """The site map of the orderer's held maps of `cells` (default: all it holds)."""
    grid = agent.market.goldberg_grid()
    maps = held_cell_maps(agent, cells)
    try:
        return stitch(grid, maps, candidates=site_frame_of(agent, grid))
    except SiteMapError as exc:
        raise UserError(str(exc)) from None


# ---------------------------------------------------------------------- map folders


def folder_map(folder: Path) -> CellMap:
    """A robot's map folder (map.yaml, its image, metrics.json naming the hexagon = cell id)."""
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
        cell = int(metrics.get("hexagon", metrics.get("cell")))
        meta_text = (folder / "map.yaml").read_text()
        pgm = (folder / "map.pgm").read_bytes()
    except (OSError, ValueError, TypeError) as exc:
        raise UserError(
            f"{folder}: not a map folder (map.yaml, map.pgm, metrics.json): {exc}"
        ) from None
    try:
        return read_cell_map(cell, pgm=pgm, yaml_text=meta_text)
    except SiteMapError as exc:
        raise UserError(f"{folder}: {exc}") from None


def export_folders(site_path: Path, folders: Iterable[Path]) -> SiteMap:
    """The site map of map folders made on the site `site_path` (its grid and frame)."""
    from agents.site import load_site
    from sim.grid import body_radius_m

    site = load_site(site_path)
    hexagons = site.data.get("hexagons", {})
    radius = float(hexagons.get("radius_m") or body_radius_m(str(hexagons.get("body", "moon"))))
    grid = GoldbergGrid.for_cell_size(radius, float(hexagons.get("edge_m", 4.0)))
    frame = frame_for_cells(grid, np.asarray(site.cell_ids, dtype=np.uint64))
    maps = [folder_map(Path(f)) for f in folders]
    try:
        return stitch(grid, maps, candidates=[frame])
    except SiteMapError as exc:
        raise UserError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    from agents.orderer.site_map import write_site

    parser = argparse.ArgumentParser(
        prog="python -m agents.orderer.site_export",
        description="Stitch robots' map folders into one map_server site map (offline).",
        epilog="example: python -m agents.orderer.site_export --site out/demo/site.toml "
        "--out docs/site-map out/demo/maps/*/job-*",
    )
    parser.add_argument(
        "--site", type=Path, required=True, help="the site TOML the maps were made on"
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for site.pgm/.yaml/.png")
    parser.add_argument("folders", type=Path, nargs="+", help="map folders (map.yaml, map.pgm)")
    args = parser.parse_args(argv)
    site = export_folders(args.site, args.folders)
    paths = write_site(site, args.out)
    ny, nx = site.occupancy.shape
    print(
        f"site map of {len(site.cells)} cells, {nx} x {ny} at {site.resolution:g} m: "
        + ", ".join(str(p) for p in paths.values())
    )
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
