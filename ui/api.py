"""The JSON API: request validation and one handler per endpoint.

Each handler takes the dashboard, the path's parameters, the query and the parsed JSON body, and
returns JSON-able data (or `Binary`). Bad input raises `ApiError` with a 4xx status and one line
saying what is wrong, which the server sends as `{"error": "..."}`.

    GET  /api/network                 network, market, orderer, order defaults, state legend
    GET  /api/area[?centre=ID|near=LAT,LON][&rings=K]   cells and polygons of an area (metres)
    GET  /api/state[?centre=..&rings=..]  round, cell states, robots (in that area), our orders
    POST /api/quote   {cells, resolution_m?, min_coverage_permille?, max_price_algo?, anyway?}
                      each cell's decision and money, the order's totals (ALGO in microalgo)
    POST /api/orders  {cells, ..., mode?, auto_accept?, anyway?, commit_rounds?, reveal_rounds?,
                       delivery_rounds?, accept_rounds?}; 409 with `unserved` unless anyway
    GET  /api/orders                  our orders with their cells and jobs
    GET  /api/jobs/ID                 a job of the market: windows, bids (sealed, then revealed)
    POST /api/jobs/ID/accept {force?} validate the delivery and accept it
    POST /api/jobs/ID/reject {reason} reject a held delivery (the agent's rejection, bond paid)
    GET  /api/disputes                every dispute: stage, deadline, evidence, audit, outcome
    GET  /api/disputes/ID/evidence.json|report.json  the orderer's / auditor's evidence, by CID
    GET  /api/market                  providers, orderers (with reputation), jobs, bids, map
                                      NFTs, listings, sales, disputes
    GET  /api/maps/ID                 a map NFT's metadata, checked by CID
    GET  /api/maps/ID/preview.png     its PNG preview, fetched by CID and verified
    GET  /api/maps/ID/map.pgm|map.yaml  its map_server files, fetched by CID and verified
    GET  /api/maps/ID/overlay.png[?centre=..&rings=..]  the map over its cell in that area
    POST /api/site-map {cells?}       stitch our held maps (default: all) into one map
    GET  /api/site-map/TOKEN/NAME     site.pgm, site.yaml, site.png of that export
    GET  /api/my-maps                 the map NFTs we hold or list, with their listing terms
    POST /api/maps/ID/list {price_algo}   list a held map; /price {price_algo} reprices it;
    POST /api/maps/ID/delist              /delist takes it back
    GET  /api/robots[?centre=..]      the robots' published status
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from agents.make_or_buy import Order
from agents.orderer.config import MODES
from market.client import Windows, job_payment
from sim.grid import GridError
from ui import selling
from ui.area import MAX_RINGS
from ui.dashboard import MICRO, ActionError, Dashboard, OrderRequest
from ui.disputes import reason_problem
from ui.site_view import SiteViewError

MAX_CELLS = 50  # per quote or order
MAX_ID = 2**64 - 1


class ApiError(Exception):
    """`field`: the request field at fault, so that the page can show the error on its input."""

    def __init__(
        self, status: int, message: str, details: list[str] | None = None, field: str = ""
    ) -> None:
        super().__init__(message)
        self.status = status
        self.details = details or []
        self.extra = {"field": field} if field else {}


@dataclass(frozen=True)
class Binary:
    data: bytes
    content_type: str


# ---------------------------------------------------------------------- validation


def _only(body: dict[str, Any], allowed: set[str]) -> None:
    unknown = sorted(set(body) - allowed)
    if unknown:
        raise ApiError(400, f"unknown field '{unknown[0]}' (known: {', '.join(sorted(allowed))})")


def _integer(body: dict[str, Any], key: str, default: int, low: int, high: int) -> int:
    value = body.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ApiError(400, f"'{key}' must be an integer, got {value!r}", field=key)
    if not low <= value <= high:
        raise ApiError(400, f"'{key}' must be from {low} to {high}, got {value}", field=key)
    return value


def _number(body: dict[str, Any], key: str, default: float, low: float, high: float) -> float:
    value = body.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ApiError(400, f"'{key}' must be a number, got {value!r}", field=key)
    if not low <= value <= high:
        raise ApiError(400, f"'{key}' must be from {low:g} to {high:g}, got {value:g}", field=key)
    return float(value)


def _choice(body: dict[str, Any], key: str, default: str, options: tuple[str, ...]) -> str:
    value = body.get(key, default)
    if value not in options:
        raise ApiError(
            400, f"'{key}' must be one of {', '.join(options)}, got {value!r}", field=key
        )
    return value


def parse_cells(value: Any, dash: Dashboard) -> tuple[int, ...]:
    if not isinstance(value, list) or not value:
        raise ApiError(400, "'cells' must be a non-empty list of cell ids")
    if len(value) > MAX_CELLS:
        raise ApiError(400, f"at most {MAX_CELLS} cells per request, got {len(value)}")
    cells = []
    for v in value:
        if isinstance(v, str) and v.isdigit():
            v = int(v)  # ids are also accepted as strings (JSON numbers are doubles elsewhere)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_ID:
            raise ApiError(400, f"cell ids are integers from 0 to 2^64-1, got {v!r}")
        cells.append(v)
    if len(set(cells)) != len(cells):
        raise ApiError(400, "each cell may be named once")
    bad = [c for c in cells if not dash.grid.is_valid(c)]
    if bad:
        raise ApiError(400, f"{bad[0]} is not a cell of the market's grid GP({dash.grid.m}, "
                       f"{dash.grid.n})")  # fmt: skip
    return tuple(cells)


QUOTE_FIELDS = {"cells", "resolution_m", "min_coverage_permille", "max_price_algo", "anyway"}
ORDER_FIELDS = QUOTE_FIELDS | {
    "mode",
    "auto_accept",
    "commit_rounds",
    "reveal_rounds",
    "delivery_rounds",
    "accept_rounds",
}


def parse_order(body: Any, dash: Dashboard, allowed: set[str] = QUOTE_FIELDS) -> Order:
    if not isinstance(body, dict):
        raise ApiError(400, "the request body must be a JSON object")
    _only(body, allowed)
    d = dash.agent.config.order
    cells = parse_cells(body.get("cells"), dash)
    resolution = _number(body, "resolution_m", d.resolution_m, 0.001, 100.0)
    coverage = _integer(body, "min_coverage_permille", d.min_coverage_permille, 0, 1000)
    max_price = _number(body, "max_price_algo", d.max_price_microalgo / MICRO, 0.000001, 1e6)
    try:
        return Order(cells, resolution, coverage, round(max_price * MICRO))
    except ValueError as exc:
        raise ApiError(400, str(exc)) from None


def _flag(body: dict[str, Any], key: str) -> bool:
    value = body.get(key, False)
    if not isinstance(value, bool):
        raise ApiError(400, f"'{key}' must be true or false, got {value!r}", field=key)
    return value


def parse_order_request(body: Any, dash: Dashboard) -> OrderRequest:
    order = parse_order(body, dash, ORDER_FIELDS)
    d = dash.agent.config.order
    auto = _flag(body, "auto_accept")
    rules = dash.market.rules  # the protocol's bounds, fixed when the market was created
    windows = Windows(
        **{
            w: _integer(
                body,
                f"{w}_rounds",
                getattr(d, f"{w}_rounds"),
                int(getattr(rules, w).min_rounds),
                int(getattr(rules, w).max_rounds),
            )
            for w in ("commit", "reveal", "delivery", "accept")
        }
    )
    return OrderRequest(
        order=order,
        mode=_choice(body, "mode", d.mode, MODES),
        windows=windows,
        auto_accept=auto,
        anyway=_flag(body, "anyway"),
    )


def _query_int(query: dict[str, list[str]], key: str) -> int | None:
    values = query.get(key)
    if not values:
        return None
    text = values[-1].strip()
    if not text.isdigit():
        raise ApiError(400, f"'{key}' must be a non-negative integer, got {text!r}")
    return int(text)


def parse_area_query(query: dict[str, list[str]], dash: Dashboard) -> tuple[int | None, int | None]:
    """(centre cell or None for the site, rings or None for the default)."""
    unknown = sorted(set(query) - {"centre", "near", "rings"})
    if unknown:
        raise ApiError(400, f"unknown query parameter '{unknown[0]}' (known: centre, near, rings)")
    rings = _query_int(query, "rings")
    if rings is not None and rings > MAX_RINGS:
        raise ApiError(400, f"'rings' must be from 0 to {MAX_RINGS}, got {rings}")
    centre = _query_int(query, "centre")
    if query.get("near"):
        if centre is not None:
            raise ApiError(400, "give 'centre' or 'near', not both")
        text = query["near"][-1]
        try:
            lat, lon = (float(v) for v in text.split(","))
        except ValueError:
            raise ApiError(400, f"'near' must be LAT,LON in degrees, got {text!r}") from None
        if not (-90 <= lat <= 90 and -180 <= lon <= 360):
            raise ApiError(400, f"latitude/longitude out of range: {text!r}")
        centre = int(dash.grid.latlon_to_cell(lat, lon))
    if centre is not None and (centre > MAX_ID or not dash.grid.is_valid(centre)):
        raise ApiError(400, f"{centre} is not a cell of the market's grid GP({dash.grid.m}, "
                       f"{dash.grid.n})")  # fmt: skip
    return centre, rings


def _area(dash: Dashboard, query: dict[str, list[str]]):
    centre, rings = parse_area_query(query, dash)
    try:
        return dash.area(centre, rings)
    except GridError as exc:
        raise ApiError(400, str(exc)) from None


# ---------------------------------------------------------------------- handlers


def get_network(dash: Dashboard, **_: Any) -> Any:
    return dash.network_info()


def get_area(dash: Dashboard, query: dict[str, list[str]], **_: Any) -> Any:
    return _area(dash, query).to_json()


def get_state(dash: Dashboard, query: dict[str, list[str]], **_: Any) -> Any:
    return dash.state(_area(dash, query))


def get_robots(dash: Dashboard, query: dict[str, list[str]], **_: Any) -> Any:
    return dash.robots(_area(dash, query))


def post_quote(dash: Dashboard, body: Any, **_: Any) -> Any:
    order = parse_order(body, dash)
    return dash.quote(order, anyway=_flag(body, "anyway"))


def _check_funds(dash: Dashboard, req: OrderRequest) -> None:
    """Refuse an order the orderer cannot pay for, before any escrow moves."""
    info = dash.algorand.client.algod.account_info(dash.agent.address)
    spendable = int(info["amount"]) - int(info.get("min-balance", 0))
    per_cell = job_payment(req.order.max_price_microalgo or 0) + 10_000  # escrow, deposits, fees
    need = per_cell * len(req.order.cells)
    if need > spendable:
        raise ApiError(
            409,
            f"not enough funds: {len(req.order.cells)} cell(s) at up to "
            f"{per_cell / MICRO:.6f} ALGO each need {need / MICRO:.6f} ALGO, "
            f"{dash.agent.config.name} can spend {spendable / MICRO:.6f} ALGO",
        )


def post_order(dash: Dashboard, body: Any, **_: Any) -> Any:
    req = parse_order_request(body, dash)
    _check_funds(dash, req)
    return dash.place_order(req)


def get_orders(dash: Dashboard, **_: Any) -> Any:
    return {"orders": dash.orders()}


def _path_id(params: dict[str, str], key: str, what: str) -> int:
    text = params[key]
    if not text.isdigit() or int(text) > MAX_ID:
        raise ApiError(404, f"no {what} {text!r}")
    return int(text)


def get_job(dash: Dashboard, params: dict[str, str], **_: Any) -> Any:
    return dash.job(_path_id(params, "id", "job"))


def post_accept(dash: Dashboard, params: dict[str, str], body: Any, **_: Any) -> Any:
    job_id = _path_id(params, "id", "job")
    body = {} if body is None else body
    if not isinstance(body, dict):
        raise ApiError(400, "the request body must be a JSON object")
    _only(body, {"force"})
    force = body.get("force", False)
    if not isinstance(force, bool):
        raise ApiError(400, f"'force' must be true or false, got {force!r}")
    return dash.accept(job_id, force)


def post_reject(dash: Dashboard, params: dict[str, str], body: Any, **_: Any) -> Any:
    job_id = _path_id(params, "id", "job")
    if not isinstance(body, dict):
        raise ApiError(400, "the request body must be a JSON object with a 'reason'")
    _only(body, {"reason"})
    problem = reason_problem(body.get("reason"))
    if problem:
        raise ApiError(400, problem)
    return dash.reject(job_id, body["reason"].strip())


def get_disputes(dash: Dashboard, **_: Any) -> Any:
    return {"round": dash.last_round, "disputes": dash.disputes()}


def get_dispute_document(dash: Dashboard, params: dict[str, str], **_: Any) -> Any:
    job_id = _path_id(params, "id", "job")
    which = params["which"]
    if which not in ("evidence", "report"):
        raise ApiError(404, f"no dispute document {which!r} (evidence.json, report.json)")
    return Binary(dash.dispute_document(job_id, which), "application/json")


def get_market(dash: Dashboard, **_: Any) -> Any:
    return dash.market_view()


def get_map(dash: Dashboard, params: dict[str, str], **_: Any) -> Any:
    return dash.map_json(_path_id(params, "id", "map NFT"))


def get_map_png(dash: Dashboard, params: dict[str, str], **_: Any) -> Any:
    return Binary(dash.map_png(_path_id(params, "id", "map NFT")), "image/png")


def _site_view(call, *args: Any) -> Any:
    try:
        return call(*args)
    except SiteViewError as exc:
        raise ApiError(exc.status, str(exc)) from None


def get_map_file(dash: Dashboard, params: dict[str, str], **_: Any) -> Any:
    asset_id = _path_id(params, "id", "map NFT")
    f = _site_view(dash.site_view.file, asset_id, params["kind"])
    return Binary(f.data, f.content_type)


def get_map_overlay(dash: Dashboard, params: dict[str, str], query, **_: Any) -> Any:
    asset_id = _path_id(params, "id", "map NFT")
    return Binary(_site_view(dash.site_view.overlay, asset_id, _area(dash, query)), "image/png")


def post_site_map(dash: Dashboard, body: Any, **_: Any) -> Any:
    body = {} if body is None else body
    if not isinstance(body, dict):
        raise ApiError(400, "the request body must be a JSON object")
    _only(body, {"cells"})
    cells = list(parse_cells(body["cells"], dash)) if body.get("cells") else None
    return _site_view(dash.site_view.export, cells)


def get_site_map_file(dash: Dashboard, params: dict[str, str], **_: Any) -> Any:
    return Binary(*_site_view(dash.site_view.export_file, params["token"], params["name"]))


def _sell(call, *args: Any) -> Any:
    try:
        return call(*args)
    except selling.SellError as exc:
        raise ApiError(exc.status, str(exc)) from None


def _price_body(body: Any) -> float:
    if not isinstance(body, dict):
        raise ApiError(400, "the request body must be a JSON object")
    _only(body, {"price_algo"})
    if "price_algo" not in body:
        raise ApiError(400, "give 'price_algo', the price in ALGO")
    return _number(body, "price_algo", 0.0, 0.000001, 1e9)


def get_my_maps(dash: Dashboard, **_: Any) -> Any:
    return {"maps": selling.my_maps(dash)}


def post_list(dash: Dashboard, params: dict[str, str], body: Any, **_: Any) -> Any:
    price = _price_body(body)
    return _sell(selling.list_map, dash, _path_id(params, "id", "map NFT"), price)


def post_price(dash: Dashboard, params: dict[str, str], body: Any, **_: Any) -> Any:
    price = _price_body(body)
    return _sell(selling.change_price, dash, _path_id(params, "id", "map NFT"), price)


def post_delist(dash: Dashboard, params: dict[str, str], body: Any, **_: Any) -> Any:
    if body not in (None, {}):
        raise ApiError(400, "delist takes no fields")
    return _sell(selling.delist_map, dash, _path_id(params, "id", "map NFT"))


# (method, path pattern, handler); {name} matches one path segment.
ROUTES: list[tuple[str, str, Any]] = [
    ("GET", "/api/network", get_network),
    ("GET", "/api/area", get_area),
    ("GET", "/api/state", get_state),
    ("GET", "/api/robots", get_robots),
    ("POST", "/api/quote", post_quote),
    ("POST", "/api/orders", post_order),
    ("GET", "/api/orders", get_orders),
    ("GET", "/api/jobs/{id}", get_job),
    ("POST", "/api/jobs/{id}/accept", post_accept),
    ("POST", "/api/jobs/{id}/reject", post_reject),
    ("GET", "/api/disputes", get_disputes),
    ("GET", "/api/disputes/{id}/{which}.json", get_dispute_document),
    ("GET", "/api/market", get_market),
    ("GET", "/api/maps/{id}", get_map),
    ("GET", "/api/maps/{id}/preview.png", get_map_png),
    ("GET", "/api/maps/{id}/overlay.png", get_map_overlay),
    ("GET", "/api/maps/{id}/map.{kind}", get_map_file),
    ("POST", "/api/site-map", post_site_map),
    ("GET", "/api/my-maps", get_my_maps),
    ("POST", "/api/maps/{id}/list", post_list),
    ("POST", "/api/maps/{id}/price", post_price),
    ("POST", "/api/maps/{id}/delist", post_delist),
    ("GET", "/api/site-map/{token}/{name}", get_site_map_file),
]

__all__ = ["ROUTES", "ActionError", "ApiError", "Binary"]
