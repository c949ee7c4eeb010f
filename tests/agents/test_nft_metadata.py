"""Hex-map NFT metadata (ARC-3) and its ARC-19 reserve-address link."""

from __future__ import annotations

import base64
import hashlib
import json
import re
from types import SimpleNamespace

import pytest
from algosdk import account, encoding
from hypothesis import given
from hypothesis import strategies as st
from multiformats import CID

from market.content import LocalContentStore, content_cid, raw_cid, unixfs_cid
from market.metadata import (
    DeclaredQuality,
    GridParams,
    HexMapMetadata,
    MapFiles,
    arc19_url,
    build_metadata,
    check_arc19_asset,
    cid_from_reserve_address,
    metadata_cid,
    parse_metadata,
    reserve_address_from_cid,
    resolve_arc19,
)

ROBOT = account.generate_account()[1]
PGM, YAML, PNG = (
    b"P5\n2 2\n255\n\x00\x64\xcd\xfe",
    b"image: map.pgm\nresolution: 0.05\n",
    b"\x89PNG..",
)
FIELDS = dict(
    grid=GridParams(m=120, n=7, body_radius_m=1_737_400.0),
    cell_id=123_456_789_012,
    files=MapFiles.from_bytes(PGM, YAML, PNG),
    robot_address=ROBOT,
    company="Selene Surveys",
    job_id=7,
    app_id=1001,
    quality=DeclaredQuality(
        coverage_permille=962, resolution_m=0.05, accuracy_m=0.08, distance_m=41.5, energy_j=1660.0
    ),
)


def _asset(metadata: bytes, **changes) -> dict:
    """Asset params as algod's /v2/assets/{id} gives them for a correctly minted hex-map NFT."""
    params = {
        "url": arc19_url(),
        "name": f"HexMap {FIELDS['cell_id']}@arc3",
        "unit-name": "HEXMAP",
        "reserve": reserve_address_from_cid(metadata_cid(metadata)),
        "metadata-hash": base64.b64encode(metadata_cid(metadata).raw_digest).decode(),
        "total": 1,
        "decimals": 0,
    }
    params.update(changes)
    return {"index": 1234, "params": params}


def test_arc19_vector_from_the_spec():
    # ARC-19's own example: this CIDv0 is the "virtual reserve address" below.
    cid = CID.decode("QmQZyq4b89RfaUw8GESPd2re4hJqB8bnm4kVHNtyQrHnnK")
    address = "EEQYWGGBHRDAMTEVDPVOSDVX3HJQIG6K6IVNR3RXHYOHV64ZWAEISS4CTI"
    assert reserve_address_from_cid(cid) == address
    assert cid_from_reserve_address(address, codec="dag-pb", version=0) == cid
    assert str(cid_from_reserve_address(address, codec="dag-pb", version=0)) == str(cid)


def test_metadata_names_everything_and_is_canonical():
    data = build_metadata(**FIELDS)
    assert data == build_metadata(**FIELDS)  # deterministic
    doc = json.loads(data)
    assert (
        data == json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
    )
    props = doc["properties"]
    assert props["grid"] == {"type": "goldberg", "m": 120, "n": 7, "body_radius_m": 1737400.0}
    assert props["cell_id"] == 123_456_789_012
    assert props["map_sha256"] == hashlib.sha256(PGM).hexdigest()
    assert props["files"]["pgm"] == f"ipfs://{content_cid(PGM)}"
    assert props["files"]["yaml"] == f"ipfs://{content_cid(YAML)}"
    assert doc["image"] == props["files"]["png"] == f"ipfs://{content_cid(PNG)}"
    png_digest = base64.b64encode(hashlib.sha256(PNG).digest()).decode()
    assert doc["image_integrity"] == f"sha256-{png_digest}"
    assert doc["image_mimetype"] == "image/png" and doc["decimals"] == 0
    assert props["robot"] == {"address": ROBOT, "company": "Selene Surveys"}
    assert (props["job_id"], props["app_id"]) == (7, 1001)
    assert props["quality"] == {
        "coverage_permille": 962,
        "resolution_m": 0.05,
        "accuracy_m": 0.08,
        "distance_m": 41.5,
        "energy_j": 1660.0,
    }


def test_reserve_is_the_metadata_hash_and_round_trips():
    data = build_metadata(**FIELDS)
    cid = metadata_cid(data)
    # Plain `ipfs add` of one chunk: a CIDv0 (Qm...) of the UnixFS dag-pb node holding the JSON,
    # the only form every company's node can serve.
    assert cid == unixfs_cid(data, cid_version=0, raw_leaves=False)
    assert cid.codec.name == "dag-pb" and cid.version == 0 and str(cid).startswith("Qm")
    reserve = reserve_address_from_cid(cid)
    assert encoding.decode_address(reserve) == bytes(cid.raw_digest)  # = the market's `am`
    assert encoding.decode_address(reserve) != hashlib.sha256(data).digest()
    assert cid_from_reserve_address(reserve) == cid
    assert resolve_arc19(arc19_url(), reserve) == cid
    assert arc19_url() == "template-ipfs://{ipfscid:0:dag-pb:reserve:sha2-256}"


def test_stored_metadata_gets_the_cid_the_reserve_names(tmp_path):
    store = LocalContentStore(tmp_path)
    for file in (PGM, YAML, PNG):
        store.put(file)
    data = build_metadata(**FIELDS)
    stored = store.put(data)
    assert stored == metadata_cid(data)
    # A buyer holding only the asset params finds and checks the metadata.
    asset = _asset(data)
    found = resolve_arc19(asset["params"]["url"], asset["params"]["reserve"])
    check = check_arc19_asset(asset, store.get(found))
    assert check.ok, check.problems
    assert check.metadata == parse_metadata(data)
    # ...and from the metadata, the map itself, whose hash is the map's content hash.
    pgm = store.get(check.metadata.files.pgm)
    assert hashlib.sha256(pgm).hexdigest() == check.metadata.files.pgm_sha256


def test_parse_round_trip():
    data = build_metadata(**FIELDS)
    parsed = parse_metadata(data)
    assert parsed == HexMapMetadata(**FIELDS)
    assert parsed.to_bytes() == data


@given(
    coverage=st.integers(0, 1000),
    resolution=st.floats(1e-4, 10),
    accuracy=st.floats(0, 10),
    distance=st.floats(0, 1e5),
    cell=st.integers(0, 2**64 - 1),
    company=st.text(min_size=1, max_size=30).filter(str.strip),
)
def test_any_valid_record_round_trips(coverage, resolution, accuracy, distance, cell, company):
    quality = DeclaredQuality(coverage, resolution, accuracy, distance, distance * 40)
    fields = {**FIELDS, "quality": quality, "cell_id": cell, "company": company}
    data = build_metadata(**fields)
    parsed = parse_metadata(data)
    assert (parsed.quality, parsed.cell_id, parsed.company) == (quality, cell, company)
    assert parsed.to_bytes() == data


def test_check_accepts_algokit_style_asset_objects():
    data = build_metadata(**FIELDS)
    asset = SimpleNamespace(
        url=arc19_url() + "#arc3",
        asset_name="HexMap 123456789012",
        reserve=reserve_address_from_cid(metadata_cid(data)),
        metadata_hash=bytes(metadata_cid(data).raw_digest),
        total=1,
        decimals=0,
    )
    check = check_arc19_asset(asset, data)
    assert check.ok, check.problems


OTHER = build_metadata(**{**FIELDS, "job_id": 8})


@pytest.mark.parametrize(
    ("changes", "problem"),
    [
        ({"url": "ipfs://bafkreixyz"}, "URL is 'ipfs://bafkreixyz', expected"),
        ({"url": "template-ipfs://{ipfscid:1:raw:reserve:sha2-256}"}, "expected 'template-ipfs"),
        ({"name": "HexMap 42"}, "not marked ARC-3"),
        ({"reserve": reserve_address_from_cid(metadata_cid(OTHER))}, "but the metadata's CID is"),
        (
            {"metadata-hash": base64.b64encode(hashlib.sha256(OTHER).digest()).decode()},
            "is not the metadata CID's digest",
        ),
        ({"metadata-hash": None}, "no metadata hash"),
        ({"total": 2}, "total is 2, an NFT has total 1"),
        ({"decimals": 1}, "decimals is 1, an NFT has decimals 0"),
    ],
)
def test_check_names_each_problem(changes, problem):
    data = build_metadata(**FIELDS)
    check = check_arc19_asset(_asset(data, **changes), data)
    assert not check.ok
    assert any(re.search(problem, p) for p in check.problems), check.problems


def test_check_catches_tampered_metadata():
    data = build_metadata(**FIELDS)
    forged = data.replace(b'"coverage_permille":962', b'"coverage_permille":999')
    check = check_arc19_asset(_asset(data), forged)
    assert not check.ok
    assert len(check.problems) == 2  # reserve and metadata hash both disagree


def test_check_refuses_foreign_json():
    foreign = b'{"name":"some other NFT"}'
    params = _asset(foreign)
    check = check_arc19_asset(params, foreign)
    assert check.problems == ("metadata: missing properties",)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"robot_address": "NOTANADDRESS"}, "robot.address is not an Algorand address"),
        ({"company": " "}, "robot.company must be a non-empty string"),
        ({"cell_id": -1}, "cell_id must be an integer"),
    ],
)
def test_bad_fields_are_clear_errors(changes, message):
    with pytest.raises(ValueError, match=message):
        build_metadata(**{**FIELDS, **changes})


def test_bad_quality_and_hashes_are_clear_errors():
    with pytest.raises(ValueError, match="grid: m \\+ n must be at least 1"):
        GridParams(0, 0, 1.0)
    with pytest.raises(ValueError, match="grid.body_radius_m must be a finite number > 0"):
        GridParams(1, 1, 0.0)
    with pytest.raises(ValueError, match="quality.coverage_permille must be an integer in 0..1000"):
        DeclaredQuality(1001, 0.05, 0.1, 1.0, 1.0)
    with pytest.raises(ValueError, match="quality.resolution_m must be a finite number > 0"):
        DeclaredQuality(900, 0.0, 0.1, 1.0, 1.0)
    with pytest.raises(ValueError, match="files.pgm_sha256 must be 64 lowercase hex"):
        MapFiles(raw_cid(b"a"), raw_cid(b"b"), raw_cid(b"c"), "abc", "0" * 64)
    with pytest.raises(ValueError, match="not an Algorand address"):
        cid_from_reserve_address("XYZ")
    with pytest.raises(ValueError, match="a CIDv0 is always dag-pb"):
        cid_from_reserve_address(ROBOT, codec="raw", version=0)
    with pytest.raises(ValueError, match="not sha2-256"):
        reserve_address_from_cid(CID("base32", 1, "raw", ("sha2-512", hashlib.sha512().digest())))
    with pytest.raises(ValueError, match="not an ARC-19 template-ipfs URL"):
        resolve_arc19("ipfs://bafkrei", ROBOT)
