"""Apps through an ARC-56 typed client (algokit-client-generator), as a user's code would."""

from __future__ import annotations

import algokit_utils
import pytest
from algokit_utils import AlgoAmount, CommonAppCallParams
from algokit_utils.errors import LogicError

pytestmark = pytest.mark.devnet

ONE_INNER_FEE = CommonAppCallParams(extra_fee=AlgoAmount.from_micro_algo(1000))


@pytest.fixture
def owner(chain) -> algokit_utils.SigningAccount:
    return chain.new_account(20)


@pytest.fixture
def probe(chain, new_probe, owner):
    return new_probe(chain, owner)


def test_create_call_and_read_global_state(probe) -> None:
    assert probe.app_id > 255  # the AVM refuses resources with lower ids
    assert probe.send.increment(args=(5,)).abi_return == 5
    assert probe.send.increment(args=(7,)).abi_return == 12
    assert probe.state.global_state.count == 12
    assert probe.send.read().abi_return == 12  # read-only: a signature-free simulate


def test_read_only_call_makes_no_block(chain, probe) -> None:
    before = chain.last_round()
    assert probe.send.read().abi_return == 0
    assert chain.last_round() == before


def test_failed_assert_maps_to_the_teal_line(chain, probe) -> None:
    before = chain.last_round()
    with pytest.raises(LogicError) as caught:
        probe.send.increment(args=(500,))
    assert "by too large" in str(caught.value)
    error = caught.value
    assert error.line_no is not None, "the compile source map should give the TEAL line"
    assert error.lines[error.line_no].strip().startswith("assert")
    assert probe.state.global_state.count == 0
    assert chain.last_round() == before


def test_boxes_write_read_list_delete(chain, probe) -> None:
    box = CommonAppCallParams(box_references=[b"nmoon"])
    probe.send.put_note(args=("moon", "regolith"), params=box)
    assert chain.algorand.app.get_box_value(probe.app_id, b"nmoon") == b"regolith"
    assert chain.algorand.app.get_box_names(probe.app_id)[0].name_raw == b"nmoon"
    assert probe.send.get_note(args=("moon",), params=box).abi_return == "regolith"
    app_account = chain.algorand.account.get_information(probe.app_address)
    assert app_account.total_boxes == 1
    assert app_account.min_balance.micro_algo == 100_000 + 2500 + 400 * (5 + 8)
    probe.send.delete_note(args=("moon",), params=box)
    assert chain.algorand.app.get_box_names(probe.app_id) == []
    app_account = chain.algorand.account.get_information(probe.app_address)
    assert app_account.min_balance.micro_algo == 100_000


def test_unnamed_box_is_refused_naming_the_box(chain, probe) -> None:
    if not chain.is_devnet:  # algod's simulate finds the box and algokit adds the reference
        probe.send.put_note(args=("z", "no reference"))
        return
    with pytest.raises(Exception, match=r"invalid Box reference 0x6e7a.*pass this reference"):
        probe.send.put_note(args=("z", "no reference"))


def test_inner_payment_reaches_the_receiver(chain, probe) -> None:
    receiver = chain.algorand.account.random()
    app_before = chain.algorand.account.get_information(probe.app_address).amount.micro_algo
    result = probe.send.pay_out(
        args=(receiver.address, 300_000),
        params=CommonAppCallParams(
            account_references=[receiver.address], extra_fee=AlgoAmount.from_micro_algo(1000)
        ),
    )
    inner = result.confirmation["inner-txns"]
    assert inner[0]["txn"]["txn"]["rcv"] == receiver.address
    assert chain.algorand.account.get_information(receiver.address).amount.micro_algo == 300_000
    app_after = chain.algorand.account.get_information(probe.app_address).amount.micro_algo
    assert app_before - app_after == 300_000


def test_inner_asset_creation_is_readable(chain, probe) -> None:
    result = probe.send.mint(args=("hex-42",), params=ONE_INNER_FEE)
    asset_id = result.abi_return
    assert result.confirmation["inner-txns"][0]["asset-index"] == asset_id
    asset = chain.algorand.asset.get_by_id(asset_id)
    assert (asset.creator, asset.total, asset.asset_name) == (probe.app_address, 1, "hex-42")
    held = chain.algorand.asset.get_account_information(probe.app_address, asset_id)
    assert held.balance == 1


def test_local_state_after_opt_in(chain, probe, owner) -> None:
    probe.send.opt_in.opt_in()
    assert probe.send.visit().abi_return == 1
    assert probe.send.visit().abi_return == 2
    assert probe.state.local_state(owner.address).visits == 2
    info = chain.algorand.account.get_information(owner.address)
    assert info.total_apps_opted_in == 1


def test_deploy_by_name_is_idempotent(chain, probe_client) -> None:
    deployer = chain.new_account(10)

    def deploy():
        factory = probe_client.ProbeFactory(
            chain.algorand, default_sender=deployer.address, default_signer=deployer.signer
        )
        return factory.deploy()

    first, first_result = deploy()
    second, second_result = deploy()
    assert first_result.operation_performed == algokit_utils.OperationPerformed.Create
    assert second_result.operation_performed == algokit_utils.OperationPerformed.Nothing
    assert second.app_id == first.app_id


def test_inner_app_call_updates_the_other_apps_state(chain, probe, probe_client) -> None:
    other_owner = chain.new_account(5)
    other, _ = probe_client.ProbeFactory(
        chain.algorand, default_sender=other_owner.address, default_signer=other_owner.signer
    ).send.create.bare()
    result = probe.send.poke(
        args=(other.app_id, 4),
        params=CommonAppCallParams(
            app_references=[other.app_id], extra_fee=AlgoAmount.from_micro_algo(1000)
        ),
    )
    assert result.abi_return == 4
    assert other.state.global_state.count == 4  # read back through algod, not the return value


def test_logic_error_from_send_without_simulate(chain, probe) -> None:
    """With resource population off, the failure comes from POST /v2/transactions."""
    with pytest.raises(LogicError) as caught:
        probe.send.increment(
            args=(101,), send_params=algokit_utils.SendParams(populate_app_call_resources=False)
        )
    error = caught.value
    assert "logic eval error" in error.logic_error_str
    assert error.line_no is not None
    assert error.lines[error.line_no].strip().startswith("assert")


def test_compile_refuses_avm_above_10(chain) -> None:
    if chain.is_devnet:
        with pytest.raises(Exception, match="AVM version 11 is not supported"):
            chain.algorand.app.compile_teal("#pragma version 11\nint 1\n")
    compiled = chain.algorand.app.compile_teal("#pragma version 10\nint 1\n")
    assert compiled.compiled_base64_to_bytes == b"\x0a\x81\x01"
    assert compiled.source_map is not None


def test_repeated_read_only_calls_follow_the_state(chain, probe) -> None:
    """Identical simulate requests are answered once per ledger state."""
    assert [probe.send.read().abi_return for _ in range(3)] == [0, 0, 0]
    probe.send.increment(args=(2,))
    assert [probe.send.read().abi_return for _ in range(2)] == [2, 2]
    if chain.devnet is not None:
        assert chain.devnet.chain.stats["simulate_cache_hits"] >= 3
