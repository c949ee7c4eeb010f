"""Before an agent trusts an app id: is the app there, and is it a MappingMarket?

An app id that names another app used to end in ``AttributeError: 'NoneType' object has no
attribute 'm'`` (the market's grid read from an app that has none). The check reads the app's
global state once and compares its keys with the market's ARC-56 spec, so it follows the
contract as it changes.
"""

from __future__ import annotations

import base64

from algokit_utils import AlgorandClient
from algosdk.error import AlgodHTTPError

from agents.errors import UserError
from market.client import APP_SPEC, Market


def market_keys() -> set[bytes]:
    return {base64.b64decode(v.key) for v in APP_SPEC.state.keys.global_state.values()}


def open_market(algorand: AlgorandClient, app_id: int, where: str) -> Market:
    """The market at ``app_id``, or UserError naming ``where`` the id came from."""
    try:
        info = algorand.client.algod.application_info(app_id)
    except AlgodHTTPError as exc:
        if exc.code in (400, 404):
            raise UserError(f"{where}: app {app_id} does not exist on this network") from None
        raise
    state = (info.get("params") or {}).get("global-state") or []
    have = {base64.b64decode(entry["key"]) for entry in state}
    missing = sorted(k.decode(errors="replace") for k in market_keys() - have)
    if missing:
        raise UserError(
            f"{where}: app {app_id} is not a mapping market (its global state has no "
            f"{', '.join(missing)}): check the app id"
        )
    return Market(algorand, app_id)
