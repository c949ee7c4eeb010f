"""deploy.network: one way to build clients, whatever the network; KMD dispenser; rounds."""

from __future__ import annotations

import pytest
from algosdk import account

from deploy import network
from devnet.node import LOCALNET_TOKEN
from fleet.chain import chain_session


def test_localnet_defaults_when_nothing_is_configured(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(network, "DEVNET_ENV_FILE", tmp_path / "missing.env")
    settings = network.network_env({})
    assert settings["ALGOD_SERVER"] == "http://localhost"
    assert (settings["ALGOD_PORT"], settings["KMD_PORT"], settings["INDEXER_PORT"]) == (
        "4001",
        "4002",
        "8980",
    )
    assert settings["ALGOD_TOKEN"] == LOCALNET_TOKEN


def test_devnet_env_file_is_used_when_algod_server_is_unset(monkeypatch, tmp_path) -> None:
    env_file = tmp_path / "devnet.env"
    env_file.write_text(
        'ALGOD_SERVER=http://127.0.0.1\nALGOD_PORT=5555\nDISPENSER_MNEMONIC="a b"\n'
    )
    monkeypatch.setattr(network, "DEVNET_ENV_FILE", env_file)
    settings = network.network_env({})
    assert (settings["ALGOD_PORT"], settings["DISPENSER_MNEMONIC"]) == ("5555", "a b")


def test_explicit_environment_wins(monkeypatch, tmp_path) -> None:
    env_file = tmp_path / "devnet.env"
    env_file.write_text("ALGOD_SERVER=http://127.0.0.1\nALGOD_PORT=5555\n")
    monkeypatch.setattr(network, "DEVNET_ENV_FILE", env_file)
    settings = network.network_env({"ALGOD_SERVER": "https://testnet-api.algonode.cloud"})
    assert settings == {"ALGOD_SERVER": "https://testnet-api.algonode.cloud"}


def test_remote_client_keeps_algokits_validity_window() -> None:
    remote = network.algorand_client(
        {"ALGOD_SERVER": "https://testnet-api.algonode.cloud", "ALGOD_PORT": "443"}
    )
    local = network.algorand_client({"ALGOD_SERVER": "http://localhost", "ALGOD_PORT": "4001"})
    assert local._default_validity_window == network.LOCAL_VALIDITY_WINDOW
    assert remote._default_validity_window != network.LOCAL_VALIDITY_WINDOW


@pytest.mark.devnet
def test_kmd_dispenser_without_a_mnemonic(chain) -> None:
    settings = chain.devnet.env() if chain.devnet else network.network_env()
    env = {k: v for k, v in settings.items() if k != "DISPENSER_MNEMONIC"}
    algorand = network.algorand_client(env)
    assert network.dispenser(algorand, env).address == chain.dispenser.address


@pytest.mark.devnet
def test_fund_and_new_funded_account(chain) -> None:
    account = network.new_funded_account(chain.algorand, 1_500_000)
    info = chain.algorand.account.get_information(account.address)
    assert info.amount.micro_algo == 1_500_000
    network.fund(chain.algorand, account.address, 500_000)
    assert chain.algorand.account.get_information(account.address).amount.micro_algo == 2_000_000


@pytest.mark.devnet
def test_advance_rounds(chain) -> None:
    before = chain.last_round()
    assert chain.advance_rounds(5) == before + 5
    assert chain.last_round() == before + 5
    assert chain.advance_rounds(0) == before + 5


@pytest.mark.devnet
def test_transactions_stay_valid_across_many_blocks(chain) -> None:
    """algokit's default 10-round window and 3000 s params cache would expire here."""
    alice = chain.new_account(2)
    chain.algorand.send.payment(
        network.PaymentParams(
            sender=alice.address,
            receiver=chain.dispenser.address,
            amount=network.AlgoAmount.from_micro_algo(1),
        )
    )
    chain.advance_rounds(12)  # past algokit's default 10-round window
    result = chain.algorand.send.payment(
        network.PaymentParams(
            sender=alice.address,
            receiver=chain.dispenser.address,
            amount=network.AlgoAmount.from_micro_algo(2),
        )
    )
    txn = result.confirmation["txn"]["txn"]
    assert txn["fv"] >= chain.last_round() - 1
    if network.is_local_url(chain.algorand.client.algod.algod_address):
        assert txn["lv"] - txn["fv"] == network.LOCAL_VALIDITY_WINDOW


def test_time_offset_is_refused_clearly() -> None:
    """The embedded devnet's own limit, so it is checked on a private devnet whatever network
    the rest of the suite runs against (LocalNet and TestNet handle offsets their own way)."""
    with chain_session(env={}) as net:
        algod = net.algorand.client.algod
        assert algod.get_timestamp_offset() == {"offset": 0}
        with pytest.raises(Exception, match="cannot shift block timestamps"):
            algod.set_timestamp_offset(3600)


@pytest.mark.devnet
def test_kmd_wallet_holds_the_genesis_accounts(chain) -> None:
    kmd = chain.algorand.client.kmd
    wallets = {w["name"]: w["id"] for w in kmd.list_wallets()}
    assert network.DEFAULT_WALLET in wallets
    handle = kmd.init_wallet_handle(wallets[network.DEFAULT_WALLET], "")
    addresses = kmd.list_keys(handle)
    assert chain.dispenser.address in addresses
    if chain.is_devnet:
        assert len(addresses) == 11  # the dispenser and 10 dev accounts
    new_address = kmd.generate_key(handle)
    assert new_address in kmd.list_keys(handle)
    exported = kmd.export_key(handle, "", new_address)
    assert account.address_from_private_key(exported) == new_address
