"""A contract that exercises what the devnet must get right: global and local state, boxes,
inner payments and asset creation, an assert with a message, read-only methods."""

from algopy import (
    Account,
    Application,
    ARC4Contract,
    BoxMap,
    GlobalState,
    LocalState,
    String,
    Txn,
    UInt64,
    arc4,
    itxn,
)


class Probe(ARC4Contract):
    def __init__(self) -> None:
        self.count = GlobalState(UInt64(0))
        self.notes = BoxMap(String, String, key_prefix=b"n")
        self.visits = LocalState(UInt64)

    @arc4.abimethod
    def increment(self, by: UInt64) -> UInt64:
        assert by <= 100, "by too large"
        self.count.value += by
        return self.count.value

    @arc4.abimethod(readonly=True)
    def read(self) -> UInt64:
        return self.count.value

    @arc4.abimethod
    def put_note(self, key: String, value: String) -> None:
        self.notes[key] = value

    @arc4.abimethod(readonly=True)
    def get_note(self, key: String) -> String:
        return self.notes[key]

    @arc4.abimethod
    def delete_note(self, key: String) -> None:
        del self.notes[key]

    @arc4.abimethod
    def pay_out(self, receiver: Account, amount: UInt64) -> None:
        itxn.Payment(receiver=receiver, amount=amount, fee=0).submit()

    @arc4.abimethod
    def mint(self, name: String) -> UInt64:
        created = itxn.AssetConfig(
            total=1, decimals=0, asset_name=name, unit_name="MAP", fee=0
        ).submit()
        return created.created_asset.id

    @arc4.abimethod
    def poke(self, other: Application, by: UInt64) -> UInt64:
        """Call ``increment`` on another Probe: an inner app call."""
        result, _call = arc4.abi_call(Probe.increment, by, app_id=other, fee=0)
        return result

    @arc4.abimethod(allow_actions=["OptIn"])
    def opt_in(self) -> None:
        self.visits[Txn.sender] = UInt64(0)

    @arc4.abimethod
    def visit(self) -> UInt64:
        self.visits[Txn.sender] += 1
        return self.visits[Txn.sender]
