"""Responses carry the fields of algod's spec (algod.oas2.json) and no others: algokit-utils
builds some models with ``**fields`` and fails on an unknown key. The sets below are the spec's."""

from __future__ import annotations

import base64

import pytest
from algokit_utils import AlgoAmount, CommonAppCallParams, PaymentParams
from algosdk import transaction
from algosdk.v2client.models import SimulateRequest, SimulateRequestTransactionGroup

pytestmark = pytest.mark.devnet

ACCOUNT = {
    "allowed": {
        "address", "amount", "amount-without-pending-rewards", "apps-local-state",
        "apps-total-extra-pages", "apps-total-schema", "assets", "auth-addr", "created-apps",
        "created-assets", "incentive-eligible", "last-heartbeat", "last-proposed", "min-balance",
        "participation", "pending-rewards", "reward-base", "rewards", "round", "sig-type",
        "status", "total-apps-opted-in", "total-assets-opted-in", "total-box-bytes",
        "total-boxes", "total-created-apps", "total-created-assets",
    },
    "required": {
        "address", "amount", "amount-without-pending-rewards", "min-balance", "pending-rewards",
        "rewards", "round", "status", "total-apps-opted-in", "total-assets-opted-in",
        "total-created-apps", "total-created-assets",
    },
}  # fmt: skip
PENDING = {
    "allowed": {
        "application-index", "asset-closing-amount", "asset-index", "close-rewards",
        "closing-amount", "confirmed-round", "global-state-delta", "inner-txns",
        "local-state-delta", "logs", "pool-error", "receiver-rewards", "sender-rewards", "txn",
    },
    "required": {"pool-error", "txn"},
}  # fmt: skip
APP_PARAMS = {
    "allowed": {
        "approval-program", "clear-state-program", "creator", "extra-program-pages",
        "family-box-access", "foreign-box-reads", "global-state", "global-state-schema",
        "local-state-schema", "size-sponsor", "version",
    },
    "required": {"approval-program", "clear-state-program", "creator"},
}  # fmt: skip
ASSET_PARAMS = {
    "allowed": {
        "clawback", "creator", "decimals", "default-frozen", "freeze", "manager",
        "metadata-hash", "name", "name-b64", "reserve", "total", "unit-name", "unit-name-b64",
        "url", "url-b64",
    },
    "required": {"creator", "decimals", "total"},
}  # fmt: skip
STATUS = {
    "allowed": {
        "catchpoint", "catchpoint-acquired-blocks", "catchpoint-processed-accounts",
        "catchpoint-processed-kvs", "catchpoint-total-accounts", "catchpoint-total-blocks",
        "catchpoint-total-kvs", "catchpoint-verified-accounts", "catchpoint-verified-kvs",
        "catchup-time", "last-catchpoint", "last-round", "last-version", "next-version",
        "next-version-round", "next-version-supported", "stopped-at-unsupported-round",
        "time-since-last-round", "upgrade-delay", "upgrade-next-protocol-vote-before",
        "upgrade-no-votes", "upgrade-node-vote", "upgrade-vote-rounds", "upgrade-votes",
        "upgrade-votes-required", "upgrade-yes-votes",
    },
    "required": {
        "catchup-time", "last-round", "last-version", "next-version", "next-version-round",
        "next-version-supported", "stopped-at-unsupported-round", "time-since-last-round",
    },
}  # fmt: skip
PARAMS = {
    "allowed": {"consensus-version", "fee", "genesis-hash", "genesis-id", "last-round", "min-fee"},
    "required": {"consensus-version", "fee", "genesis-hash", "genesis-id", "last-round", "min-fee"},
}
SIM_RESPONSE = {
    "allowed": {"eval-overrides", "exec-trace-config", "initial-states", "last-round",
                "txn-groups", "version"},
    "required": {"last-round", "txn-groups", "version"},
}  # fmt: skip
SIM_GROUP = {
    "allowed": {"app-budget-added", "app-budget-consumed", "failed-at", "failure-message",
                "group-fees-paid", "group-usage", "txn-results", "unnamed-resources-accessed"},
    "required": {"txn-results"},
}  # fmt: skip
SIM_TXN = {
    "allowed": {"app-budget-consumed", "exec-trace", "fees-paid", "fixed-signer",
                "logic-sig-budget-consumed", "txn-result", "unnamed-resources-accessed"},
    "required": {"txn-result"},
}  # fmt: skip
TEAL_VALUE = {"allowed": {"bytes", "type", "uint"}, "required": {"bytes", "type", "uint"}}
SCHEMA = {"allowed": {"num-uint", "num-byte-slice"}, "required": {"num-uint", "num-byte-slice"}}


def check(obj: dict, shape: dict) -> None:
    keys = set(obj)
    assert keys <= shape["allowed"], f"fields outside the spec: {keys - shape['allowed']}"
    assert shape["required"] <= keys, f"missing required fields: {shape['required'] - keys}"


@pytest.fixture(scope="module")
def busy_app(chain, probe_client):
    """An app with global state, a box, a local state, an inner asset and a holder."""
    owner = chain.new_account(20)
    client, _ = probe_client.ProbeFactory(
        chain.algorand, default_sender=owner.address, default_signer=owner.signer
    ).send.create.bare()
    chain.algorand.send.payment(
        PaymentParams(
            sender=owner.address, receiver=client.app_address, amount=AlgoAmount.from_algo(2)
        )
    )
    client.send.increment(args=(3,))
    client.send.put_note(args=("k", "v"), params=CommonAppCallParams(box_references=[b"nk"]))
    client.send.opt_in.opt_in()
    minted = client.send.mint(
        args=("map",), params=CommonAppCallParams(extra_fee=AlgoAmount.from_micro_algo(1000))
    )
    return owner, client, minted


def test_account_shapes(chain, busy_app) -> None:
    owner, client, _ = busy_app
    algod = chain.algorand.client.algod
    for address in (owner.address, client.app_address, chain.algorand.account.random().address):
        info = algod.account_info(address)
        check(info, ACCOUNT)
        check(info["apps-total-schema"], SCHEMA)
        for created in info.get("created-apps", []):
            check(created["params"], APP_PARAMS)
        for created in info.get("created-assets", []):
            check(created["params"], ASSET_PARAMS)
        for local in info.get("apps-local-state", []):
            assert set(local) <= {"id", "key-value", "schema"}
            for kv in local.get("key-value", []):
                check(kv["value"], TEAL_VALUE)
    assert algod.account_info(client.app_address)["total-boxes"] == 1


def test_app_asset_and_box_shapes(chain, busy_app) -> None:
    _, client, minted = busy_app
    algod = chain.algorand.client.algod
    app = algod.application_info(client.app_id)
    assert set(app) == {"id", "params"}
    check(app["params"], APP_PARAMS)
    check(app["params"]["global-state-schema"], SCHEMA)
    for kv in app["params"]["global-state"]:
        assert set(kv) == {"key", "value"}
        check(kv["value"], TEAL_VALUE)
    asset = algod.asset_info(minted.abi_return)
    assert set(asset) == {"index", "params"}
    check(asset["params"], ASSET_PARAMS)
    holding = algod.account_asset_info(client.app_address, minted.abi_return)
    assert set(holding) <= {"asset-holding", "created-asset", "round"}
    assert set(holding["asset-holding"]) == {"amount", "asset-id", "is-frozen"}
    boxes = algod.application_boxes(client.app_id)
    assert set(boxes) <= {"boxes", "next-token", "round"}
    assert [set(b) for b in boxes["boxes"]] == [{"name"}]
    box = algod.application_box_by_name(client.app_id, b"nk")
    assert set(box) == {"name", "round", "value"}
    assert base64.b64decode(box["value"]) == b"v"


def test_pending_and_node_shapes(chain, busy_app) -> None:
    _, _, minted = busy_app
    algod = chain.algorand.client.algod
    pending = algod.pending_transaction_info(minted.tx_id)
    check(pending, PENDING)
    for inner in pending["inner-txns"]:
        check(inner, PENDING)
    check(algod.status(), STATUS)
    check(
        algod.suggested_params().__dict__ and algod.algod_request("GET", "/transactions/params"),
        PARAMS,
    )
    versions = algod.versions()
    assert set(versions) == {"build", "genesis_hash_b64", "genesis_id", "versions"}
    assert set(versions["build"]) == {
        "branch", "build_number", "channel", "commit_hash", "major", "minor"
    }  # fmt: skip


def test_simulate_shapes(chain, busy_app) -> None:
    owner, client, _ = busy_app
    algod = chain.algorand.client.algod
    sp = algod.suggested_params()
    call = transaction.ApplicationCallTxn(
        owner.address, sp, client.app_id, transaction.OnComplete.NoOpOC, app_args=[b"\x00"]
    )
    request = SimulateRequest(
        txn_groups=[
            SimulateRequestTransactionGroup(txns=[transaction.SignedTransaction(call, None)])
        ],
        allow_empty_signatures=True,
    )
    response = algod.simulate_transactions(request)
    check(response, SIM_RESPONSE)
    group = response["txn-groups"][0]
    check(group, SIM_GROUP)
    assert "failure-message" in group  # no method has selector 0x00: the app rejects
    for result in group["txn-results"]:
        check(result, SIM_TXN)
        check(result["txn-result"], PENDING)
