"""The hex-map NFT's ARC-3 metadata JSON and its ARC-19 link to it.

The metadata is serialised deterministically (sorted keys, no spaces, UTF-8) and added to IPFS as
plain `ipfs add` does, in ONE chunk, so its CID is a CIDv0: the dag-pb node holding the bytes,
whose sha2-256 digest is the 32 bytes the NFT's reserve address holds (ARC-19). That is the form
every company's Kubo node can serve (the in-process node makes no other). The market sets the
ARC-3 metadata hash `am` to that same digest, which commits to the JSON through its CID (ARC-3
proper would have sha256 of the JSON bytes: the market takes one digest per delivery). A wallet resolves the URL
`template-ipfs://{ipfscid:0:dag-pb:reserve:sha2-256}` by rebuilding the CID from the reserve
address; `check_arc19_asset` is that resolution plus the ARC-3 rules, run by a buyer or orderer
before trusting an NFT.
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from algosdk import encoding
from multiformats import CID, multihash

from market.content.cid import CHUNK_SIZE, content_cid, parse_cid

ARC19_TEMPLATE = "template-ipfs://{ipfscid:0:dag-pb:reserve:sha2-256}"
ARC3_SUFFIX = "#arc3"  # ARC-3: a URL ending so marks the asset unless its name ends "@arc3"
SCHEMA = "lunar-hex-map/1"
PGM_MIMETYPE = "image/x-portable-graymap"
_TEMPLATE_RE = re.compile(r"template-ipfs://\{ipfscid:([01]):([a-z0-9-]+):reserve:([a-z0-9-]+)\}")
_HEX64 = re.compile(r"[0-9a-f]{64}")
_QUALITY_KEYS = ("coverage_permille", "resolution_m", "accuracy_m", "distance_m", "energy_j")


def arc19_url() -> str:
    """The hex-map NFT's asset URL, the ARC-19 template (the market marks ARC-3 in the name:
    "HexMap <cell>@arc3"; a URL ending in "#arc3" would do as well)."""
    return ARC19_TEMPLATE


# --- the metadata record ---------------------------------------------------------------------


@dataclass(frozen=True)
class GridParams:
    """The grid a cell id belongs to: GP(m, n) over a sphere of radius body_radius_m."""

    m: int
    n: int
    body_radius_m: float

    def __post_init__(self) -> None:
        for name in ("m", "n"):
            _check_int(f"grid.{name}", getattr(self, name), 0, 2**32)
        if self.m + self.n < 1:
            raise ValueError("grid: m + n must be at least 1")
        _set_float(self, "body_radius_m", "grid.body_radius_m", positive=True)


@dataclass(frozen=True)
class MapFiles:
    """The map files' CIDs, and the sha256 of the PGM (the map's content hash) and of the PNG."""

    pgm: CID
    yaml: CID
    png: CID
    pgm_sha256: str
    png_sha256: str

    def __post_init__(self) -> None:
        for name in ("pgm", "yaml", "png"):
            object.__setattr__(self, name, parse_cid(getattr(self, name)))
        for name in ("pgm_sha256", "png_sha256"):
            if not isinstance(getattr(self, name), str) or not _HEX64.fullmatch(
                getattr(self, name)
            ):
                raise ValueError(f"files.{name} must be 64 lowercase hex digits")

    @classmethod
    def from_bytes(cls, pgm: bytes, yaml: bytes, png: bytes) -> MapFiles:
        """CIDs (as the content stores give them) and hashes of the three files."""
        return cls(
            content_cid(pgm),
            content_cid(yaml),
            content_cid(png),
            hashlib.sha256(pgm).hexdigest(),
            hashlib.sha256(png).hexdigest(),
        )


@dataclass(frozen=True)
class DeclaredQuality:
    """What the delivered map is worth: coverage, resolution, accuracy, and what it took."""

    coverage_permille: int  # share of the cell's area observed, 0..1000
    resolution_m: float  # metres per map cell
    accuracy_m: float  # estimated position error of the map
    distance_m: float  # distance driven to make it
    energy_j: float  # energy used to make it

    def __post_init__(self) -> None:
        _check_int("quality.coverage_permille", self.coverage_permille, 0, 1000)
        _set_float(self, "resolution_m", "quality.resolution_m", positive=True)
        for name in ("accuracy_m", "distance_m", "energy_j"):
            _set_float(self, name, f"quality.{name}")


@dataclass(frozen=True)
class MapFrame:
    """Where the map lies: the cell's own frame (`sim.grid.local_frame`, east-north at the
    cell's centre) has its origin at `cell_centre_m` in the frame of the map's YAML origin
    (`name`), so an auditor can put its own survey over the delivered map."""

    name: str
    cell_centre_m: tuple[float, float]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError("frame.name must be a non-empty string")
        centre = self.cell_centre_m
        if not isinstance(centre, list | tuple) or len(centre) != 2:
            raise ValueError("frame.cell_centre_m must be [x, y] in metres")
        for value in centre:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError("frame.cell_centre_m must be [x, y] in metres")
            if not math.isfinite(value):
                raise ValueError("frame.cell_centre_m must be finite")
        object.__setattr__(self, "cell_centre_m", (float(centre[0]), float(centre[1])))


@dataclass(frozen=True)
class HexMapMetadata:
    """Everything the NFT's metadata JSON says."""

    grid: GridParams
    cell_id: int
    files: MapFiles
    robot_address: str
    company: str
    job_id: int
    app_id: int
    quality: DeclaredQuality
    frame: MapFrame | None = None  # absent in maps made before audits (read as None)

    def __post_init__(self) -> None:
        _check_int("cell_id", self.cell_id, 0, 2**64 - 1)
        _check_int("job_id", self.job_id, 0, 2**64 - 1)
        _check_int("app_id", self.app_id, 0, 2**64 - 1)
        if not isinstance(self.robot_address, str) or not encoding.is_valid_address(
            self.robot_address
        ):
            raise ValueError(f"robot.address is not an Algorand address: {self.robot_address!r}")
        if not isinstance(self.company, str) or not self.company.strip():
            raise ValueError("robot.company must be a non-empty string")

    @property
    def name(self) -> str:
        return f"Lunar hex map {self.cell_id}"

    def to_json(self) -> dict[str, Any]:
        g, f, q = self.grid, self.files, self.quality
        png_digest = base64.b64encode(bytes.fromhex(f.png_sha256)).decode()
        doc = {
            "name": self.name,
            "description": (
                f"Occupancy map of cell {self.cell_id} of the Goldberg grid GP({g.m},{g.n}) "
                f"on a body of radius {g.body_radius_m / 1000:g} km, made by a robot of {self.company} "
                f"for job {self.job_id} of market app {self.app_id}."
            ),
            "decimals": 0,
            "image": f"ipfs://{f.png}",
            "image_integrity": f"sha256-{png_digest}",
            "image_mimetype": "image/png",
            "properties": {
                "schema": SCHEMA,
                "grid": {"type": "goldberg", "m": g.m, "n": g.n, "body_radius_m": g.body_radius_m},
                "cell_id": self.cell_id,
                "map_sha256": f.pgm_sha256,
                "files": {
                    "pgm": f"ipfs://{f.pgm}",
                    "pgm_mimetype": PGM_MIMETYPE,
                    "yaml": f"ipfs://{f.yaml}",
                    "yaml_mimetype": "application/yaml",
                    "png": f"ipfs://{f.png}",
                    "png_mimetype": "image/png",
                },
                "robot": {"address": self.robot_address, "company": self.company},
                "job_id": self.job_id,
                "app_id": self.app_id,
                "quality": {
                    "coverage_permille": q.coverage_permille,
                    "resolution_m": q.resolution_m,
                    "accuracy_m": q.accuracy_m,
                    "distance_m": q.distance_m,
                    "energy_j": q.energy_j,
                },
            },
        }
        if self.frame is not None:
            doc["properties"]["frame"] = {
                "name": self.frame.name,
                "cell_centre_m": list(self.frame.cell_centre_m),
            }
        return doc

    def to_bytes(self) -> bytes:
        """The canonical serialisation: sorted keys, no spaces, UTF-8."""
        data = json.dumps(
            self.to_json(),
            sort_keys=True,
            separators=(",", ":"),
            ensure_ascii=False,
            allow_nan=False,
        ).encode()
        if len(data) > CHUNK_SIZE:  # beyond one chunk IPFS would not store it as one block
            raise ValueError(f"metadata is {len(data)} bytes; at most {CHUNK_SIZE} fit one block")
        return data


def build_metadata(
    *,
    grid: GridParams,
    cell_id: int,
    files: MapFiles,
    robot_address: str,
    company: str,
    job_id: int,
    app_id: int,
    quality: DeclaredQuality,
    frame: MapFrame | None = None,
) -> bytes:
    """The ARC-3 metadata JSON bytes of a hex-map NFT (deterministic)."""
    return HexMapMetadata(
        grid, cell_id, files, robot_address, company, job_id, app_id, quality, frame
    ).to_bytes()


def parse_metadata(data: bytes) -> HexMapMetadata:
    """Read hex-map metadata back; ValueError naming the first missing or bad field."""
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"metadata is not JSON: {exc}") from exc
    props = _get(doc, "properties", dict)
    if props.get("schema") != SCHEMA:
        raise ValueError(f"metadata: properties.schema is not {SCHEMA!r}")
    grid, files = _get(props, "grid", dict, "properties"), _get(props, "files", dict, "properties")
    robot = _get(props, "robot", dict, "properties")
    quality = _get(props, "quality", dict, "properties")
    integrity = _get(doc, "image_integrity", str)
    if not integrity.startswith("sha256-"):
        raise ValueError("metadata: image_integrity is not a sha256 integrity string")
    try:
        png_sha256 = base64.b64decode(integrity[7:], validate=True).hex()
    except ValueError as exc:
        raise ValueError("metadata: image_integrity is not valid base64") from exc
    if _get(doc, "image", str) != _get(files, "png", str, "properties.files"):
        raise ValueError("metadata: image is not the PNG preview of properties.files")
    return HexMapMetadata(
        grid=GridParams(
            _get(grid, "m", int, "properties.grid"),
            _get(grid, "n", int, "properties.grid"),
            _get(grid, "body_radius_m", (int, float), "properties.grid"),
        ),
        cell_id=_get(props, "cell_id", int, "properties"),
        files=MapFiles(
            _ipfs(files, "pgm"),
            _ipfs(files, "yaml"),
            _ipfs(files, "png"),
            _get(props, "map_sha256", str, "properties"),
            png_sha256,
        ),
        robot_address=_get(robot, "address", str, "properties.robot"),
        company=_get(robot, "company", str, "properties.robot"),
        job_id=_get(props, "job_id", int, "properties"),
        app_id=_get(props, "app_id", int, "properties"),
        quality=DeclaredQuality(
            **{key: _get(quality, key, (int, float), "properties.quality") for key in _QUALITY_KEYS}
        ),
        frame=_frame(props),
    )


def _frame(props: dict) -> MapFrame | None:
    if "frame" not in props:
        return None
    frame = _get(props, "frame", dict, "properties")
    return MapFrame(
        _get(frame, "name", str, "properties.frame"),
        tuple(_get(frame, "cell_centre_m", list, "properties.frame")),
    )


# --- ARC-19: reserve address <-> CID ---------------------------------------------------------


def metadata_cid(metadata: bytes) -> CID:
    """The CIDv0 the metadata is stored under: one dag-pb block holding the JSON bytes."""
    if len(metadata) > CHUNK_SIZE:
        raise ValueError(f"metadata is {len(metadata)} bytes; at most {CHUNK_SIZE} fit one block")
    return content_cid(metadata)


def reserve_address_from_cid(cid: CID | str) -> str:
    """The Algorand address whose 32 bytes are the CID's sha2-256 digest (ARC-19 encoding)."""
    cid = parse_cid(cid)
    if cid.hashfun.name != "sha2-256" or len(cid.raw_digest) != 32:
        raise ValueError(f"CID {cid} is not sha2-256: it cannot go in a reserve address")
    return encoding.encode_address(bytes(cid.raw_digest))


def cid_from_reserve_address(address: str, codec: str = "dag-pb", version: int = 0) -> CID:
    """The CID a wallet rebuilds from an ARC-19 reserve address (`ipfscid:version:codec`)."""
    try:
        digest = encoding.decode_address(address)
    except Exception as exc:  # algosdk raises several types for a bad address
        raise ValueError(f"not an Algorand address: {address!r}") from exc
    if version not in (0, 1):
        raise ValueError(f"ARC-19 CID version must be 0 or 1 (got {version!r})")
    if codec not in ("raw", "dag-pb"):
        raise ValueError(f"ARC-19 codec must be 'raw' or 'dag-pb' (got {codec!r})")
    if version == 0 and codec != "dag-pb":
        raise ValueError("a CIDv0 is always dag-pb")
    base = "base58btc" if version == 0 else "base32"
    return CID(base, version, codec, multihash.wrap(digest, "sha2-256"))


def resolve_arc19(url: str, reserve: str) -> CID:
    """The CID an ARC-19 URL names with this reserve address, as a wallet resolves it."""
    match = _TEMPLATE_RE.search(url or "")
    if not match:
        raise ValueError(f"not an ARC-19 template-ipfs URL with a reserve field: {url!r}")
    version, codec, hash_name = match.groups()
    if hash_name != "sha2-256":
        raise ValueError(f"ARC-19 URL hash must be sha2-256 (got {hash_name!r})")
    return cid_from_reserve_address(reserve, codec=codec, version=int(version))


# --- the buyer's check ------------------------------------------------------------------------


@dataclass(frozen=True)
class Arc19Check:
    """The result of checking an NFT against its metadata: empty `problems` means valid."""

    problems: tuple[str, ...]
    metadata: HexMapMetadata | None

    @property
    def ok(self) -> bool:
        return not self.problems


def check_arc19_asset(asset: Any, metadata: bytes) -> Arc19Check:
    """Check a hex-map NFT's parameters against the metadata bytes fetched for it.

    `asset` is algod's asset JSON (`{"index":..., "params": {...}}` or just the params, with
    keys url, reserve, metadata-hash (base64), total, decimals, name) or an object with the
    algokit-utils attribute names (url, reserve, metadata_hash, total, decimals, asset_name).
    Checks: the URL template, ARC-3 marking, reserve = the metadata's CID, metadata hash = that
    CID's digest, total 1, decimals 0, and that the metadata is hex-map metadata.
    """
    p = _asset_fields(asset)
    problems: list[str] = []
    url, name = p["url"] or "", p["name"] or ""
    base_url = url.removesuffix(ARC3_SUFFIX)
    if base_url != ARC19_TEMPLATE:
        problems.append(f"URL is {url!r}, expected {ARC19_TEMPLATE!r} (optionally + '#arc3')")
    if not (url.endswith(ARC3_SUFFIX) or name == "arc3" or name.endswith("@arc3")):
        problems.append("not marked ARC-3: URL must end with '#arc3' or the name with '@arc3'")
    expected_cid = metadata_cid(metadata) if len(metadata) <= CHUNK_SIZE else content_cid(metadata)
    digest = bytes(expected_cid.raw_digest)
    reserve = p["reserve"] or ""
    if base_url == ARC19_TEMPLATE:
        try:
            resolved = resolve_arc19(url, reserve)
            if resolved != expected_cid:
                problems.append(
                    f"reserve {reserve} resolves to {resolved}, but the metadata's CID is "
                    f"{expected_cid}"
                )
        except ValueError as exc:
            problems.append(f"reserve: {exc}")
    am = p["metadata_hash"]
    if am is None:
        problems.append("no metadata hash: the market puts the metadata CID's digest there")
    elif am != digest:
        problems.append(f"metadata hash {am.hex()} is not the metadata CID's digest {digest.hex()}")
    if p["total"] != 1:
        problems.append(f"total is {p['total']}, an NFT has total 1")
    if p["decimals"] != 0:
        problems.append(f"decimals is {p['decimals']}, an NFT has decimals 0")
    parsed = None
    try:
        parsed = parse_metadata(metadata)
    except ValueError as exc:
        problems.append(str(exc))
    return Arc19Check(tuple(problems), parsed)


# --- helpers ----------------------------------------------------------------------------------


def _asset_fields(asset: Any) -> dict[str, Any]:
    if isinstance(asset, Mapping):
        params = asset.get("params", asset)
        am = params.get("metadata-hash", params.get("metadata_hash"))
        fields = {
            "url": params.get("url"),
            "reserve": params.get("reserve"),
            "total": params.get("total"),
            "decimals": params.get("decimals"),
            "name": params.get("name", params.get("asset_name")),
        }
    else:
        am = getattr(asset, "metadata_hash", None)
        fields = {
            "url": getattr(asset, "url", None),
            "reserve": getattr(asset, "reserve", None),
            "total": getattr(asset, "total", None),
            "decimals": getattr(asset, "decimals", None),
            "name": getattr(asset, "asset_name", None),
        }
    if isinstance(am, str):  # algod JSON gives bytes as base64
        try:
            am = base64.b64decode(am, validate=True)
        except ValueError:
            am = am.encode()
    fields["metadata_hash"] = bytes(am) if am else None
    return fields


def _get(obj: Any, key: str, kind: type | tuple[type, ...], where: str = "") -> Any:
    path = f"{where}.{key}" if where else key
    if not isinstance(obj, dict) or key not in obj:
        raise ValueError(f"metadata: missing {path}")
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, kind):
        raise ValueError(f"metadata: {path} has the wrong type ({type(value).__name__})")
    return value


def _ipfs(files: dict, key: str) -> CID:
    uri = _get(files, key, str, "properties.files")
    if not uri.startswith("ipfs://"):
        raise ValueError(f"metadata: properties.files.{key} is not an ipfs:// link")
    return parse_cid(uri)


def _check_int(name: str, value: Any, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in {low}..{high} (got {value!r})")


def _set_float(record: Any, attr: str, name: str, positive: bool = False) -> None:
    """Check a number field and store it as float, so 1 and 1.0 serialise the same."""
    value = getattr(record, attr)
    ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
    if not ok or value < 0 or (positive and value == 0):
        raise ValueError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}")
    object.__setattr__(record, attr, float(value))
