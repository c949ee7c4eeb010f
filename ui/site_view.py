"""The site map in the dashboard: each map NFT's files for download, each map laid over its
hexagon on the main map, and "Export site map" of the maps the orderer holds.

Every file is fetched from the content store by the CID its NFT's metadata names and verified
(`agents.orderer.site_export.map_file`); pictures are made by `agents.orderer.site_map`, the
same code as `orderer export-site`. Overlays and exports are kept in small in-memory caches: a
map NFT's content never changes, so one drawing per (NFT, area frame) is enough.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from typing import TYPE_CHECKING, Any, Protocol

from agents.errors import UserError
from agents.orderer.site_export import FILE_KINDS, MapFile, cell_map_of, export_held, map_file
from agents.orderer.site_map import SiteMapError, overlay_png, site_files, stitch

if TYPE_CHECKING:
    from ui.area import Area


class Dashboard(Protocol):
    """What the site view needs of the dashboard (ui.dashboard.Dashboard), named here so that
    the dashboard imports this module and not the other way round."""

    agent: Any
    grid: Any
    history: Any
    site_frame: Any
    store: Any

    _view: Any  # the lock of the dashboard's view of the chain

    def map_info(self, asset_id: int) -> Any: ...


CACHE_SIZE = 64
EXPORT_FILES = ("site.pgm", "site.yaml", "site.png")


class SiteViewError(Exception):
    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


class SiteView:
    def __init__(self, dash: Dashboard) -> None:
        self.dash = dash
        self._lock = threading.Lock()
        self._overlays: OrderedDict[tuple, bytes] = OrderedDict()
        self._exports: OrderedDict[str, dict[str, Any]] = OrderedDict()

    def _keep(self, cache: OrderedDict, key: Any, value: Any) -> None:
        with self._lock:
            cache[key] = value
            cache.move_to_end(key)
            while len(cache) > CACHE_SIZE:
                cache.popitem(last=False)

    def is_mine(self, asset_id: int) -> bool:
        """Held by the orderer, or listed for sale by it."""
        me = self.dash.agent.address
        with self.dash._view:
            asset = self.dash.history.assets.get(asset_id)
            listing = self.dash.history.listings.get(asset_id)
        return (asset is not None and asset.holder == me) or (
            listing is not None and listing.seller == me
        )

    def _metadata(self, asset_id: int):
        info, problems = self.dash.map_info(asset_id)
        if info.metadata is None or problems or not info.ok:
            why = "; ".join(list(info.problems) + problems) or "no metadata"
            raise SiteViewError(502, f"map NFT {asset_id} does not check out: {why}")
        return info.metadata

    def file(self, asset_id: int, kind: str) -> MapFile:
        """A map NFT's PGM, YAML or PNG, verified against its CID (and hash)."""
        if kind not in FILE_KINDS:
            raise SiteViewError(404, f"map files are {', '.join(FILE_KINDS)}")
        try:
            return map_file(self.dash.store, self._metadata(asset_id), kind)
        except UserError as exc:
            raise SiteViewError(502, str(exc)) from None

    def overlay(self, asset_id: int, area: Area) -> bytes:
        """The map drawn over exactly the square around its cell's polygon in the area's frame
        (side = the polygon's larger extent), transparent outside the cell."""
        key = (asset_id, tuple(area.frame.origin.round(12)))
        with self._lock:
            if key in self._overlays:
                return self._overlays[key]
        meta = self._metadata(asset_id)
        if int(meta.cell_id) not in {int(c) for c in area.cells}:
            raise SiteViewError(404, f"cell {meta.cell_id} is not in this area")
        try:
            cm = cell_map_of(self.dash.store, meta, mine=True, asset_id=asset_id)
        except UserError as exc:
            raise SiteViewError(502, str(exc)) from None
        poly = area.frame.polygons([meta.cell_id])[0]
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        square = (float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2, float((hi - lo).max()))
        candidates = [self.dash.site_frame] if self.dash.site_frame is not None else []
        try:
            site = stitch(
                self.dash.grid, [cm], frame=area.frame, candidates=candidates, square=square
            )
        except SiteMapError as exc:
            raise SiteViewError(502, str(exc)) from None
        png = overlay_png(site)
        self._keep(self._overlays, key, png)
        return png

    def export(self, cells: list[int] | None) -> dict[str, Any]:
        """Stitch the orderer's held maps of `cells` (default: all) and keep the files."""
        try:
            site = export_held(self.dash.agent, cells)
        except UserError as exc:
            raise SiteViewError(409, str(exc)) from None
        files = site_files(site)
        token = hashlib.sha256(b"".join(files.values())).hexdigest()[:16]
        self._keep(self._exports, token, files)
        ny, nx = site.occupancy.shape
        lat, lon = site.frame.origin_latlon
        return {
            "cells": site.cells,
            "width": nx,
            "height": ny,
            "resolution_m": site.resolution,
            "frame": {"origin_lat": lat, "origin_lon": lon},
            "files": {name: f"/api/site-map/{token}/{name}" for name in EXPORT_FILES},
        }

    def export_file(self, token: str, name: str) -> tuple[bytes, str]:
        with self._lock:
            files = self._exports.get(token)
        if files is None or name not in files:
            raise SiteViewError(404, f"no site map export {token}/{name} (export again)")
        types = {"site.pgm": "image/x-portable-graymap", "site.yaml": "application/yaml"}
        return files[name], types.get(name, "image/png")
