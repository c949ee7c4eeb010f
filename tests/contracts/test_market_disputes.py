"""The dispute path on the compiled TEAL (issue 14): a delivery can be rejected with a bond, the
winner concedes or defends, a third company's robot audits sample spots, the market decides from
its scores, an arbiter hears appeals, and every silence has a default.

Every test keeps books on every account (balances plus fees constant, the app's spendable
balance grown by exactly what was burned) and says, account by account, what each party gained
or lost: the attacker gains nothing, the victim loses nothing but its fees and what the market
keeps for good (a first rejection's record box, like a first map's registry entry).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import pytest
from algosdk.error import AlgodHTTPError
from chain_market import DETAIL, Books, fresh_cells, land_at, new_market, rejected

from deploy.market import DEFAULT_RULES, dispute_rules
from market import client as mk

pytestmark = pytest.mark.devnet

ALGO = 1_000_000
MAX_PRICE = 5 * ALGO
PRICE = 4 * ALGO
CELLS = fresh_cells(70_000)
SHORT = mk.Windows(commit=6, reveal=6, delivery=DEFAULT_RULES.delivery.min_rounds, accept=10)
JUNK = (bytes(range(1, 33)), bytes(range(33, 65)), 1000, 1)  # 32 random-looking bytes, "perfect"
GOOD_MAP = (b"\x11" * 32, b"\x22" * 32, 950, 40)
EVIDENCE = b"\x0e" * 32
REPORT = b"\x0f" * 32
SPOTS = 8


@pytest.fixture(scope="module")
def arbiter(chain):
    return chain.new_account(5)


@pytest.fixture(scope="module")
def terms() -> mk.DisputeRules:
    """The default amounts and thresholds, with windows short enough for a test chain."""
    return dispute_rules(
        answer_rounds=6,
        seed_rounds=6,
        audit_rounds=6,
        appeal_rounds=6,
        arbiter_rounds=6,
    )


@pytest.fixture(scope="module")
def market(chain, tmp_path_factory, terms, arbiter) -> mk.Market:
    folder = tmp_path_factory.mktemp("disputes")
    return new_market(
        chain,
        folder,
        rules=DEFAULT_RULES,
        name="Disputes",
        disputes=terms,
        arbiter=arbiter.address,
    )


def provider(chain, market, name: str, algos: float = 20):
    account = chain.new_account(algos)
    market.register_provider(account.address, name)
    return account


def auditor(chain, market, name: str):
    account = provider(chain, market, name)
    market.join_audit_pool(account.address)
    return account


@pytest.fixture(scope="module")
def pool(chain, market):
    """Two auditors of two companies that are neither the winner's nor the orderer's."""
    return [auditor(chain, market, "Mare Works"), auditor(chain, market, "Crater Survey")]


def delivered_job(chain, market, books, orderer, robot, delivery) -> tuple[int, mk.JobRequest]:
    """A job won by `robot` at PRICE and delivered with `delivery`."""
    created = market.create_job(
        orderer.address, next(CELLS), max_price=MAX_PRICE, detail=DETAIL, windows=SHORT
    )
    job_id = books(created, orderer.address).value
    salt = mk.new_salt()
    books(market.commit_bid(robot.address, job_id, price=PRICE, salt=salt), robot.address)
    land_at(chain, market.job(job_id).commit_end + 1)
    books(market.reveal_bid(robot.address, job_id, price=PRICE, salt=salt), robot.address)
    land_at(chain, market.job(job_id).reveal_end + 1)
    books(market.close_auction(orderer.address, job_id), orderer.address)
    digest, content, coverage, resolution_mm = delivery
    delivered = market.deliver(
        robot.address,
        job_id,
        cid_digest=digest,
        content_hash=content,
        coverage=coverage,
        resolution_mm=resolution_mm,
    )
    books(delivered, robot.address)
    return job_id, market.job(job_id)


def reject(market, books, orderer, job_id: int, seed: bytes) -> None:
    result = market.reject(orderer.address, job_id, evidence=EVIDENCE, seed=seed)
    books(result, orderer.address)
    assert result.event("Rejected").args["evidence"] == EVIDENCE


def draw(market, books, job_id: int, anyone) -> str:
    """Draw until an eligible auditor is chosen; returns it."""
    for _ in range(int(market.dispute_rules.max_draws)):
        result = books(market.draw_auditor(anyone.address, job_id), anyone.address)
        chosen = result.event("AuditorDrawn").args["auditor"]
        if chosen != mk.encoding.encode_address(bytes(32)):
            return chosen
    raise AssertionError("no auditor drawn")


def to_audit(market, books, orderer, robot, job_id: int) -> str:
    """Reject, defend, reveal, draw: returns the drawn auditor's address."""
    seed = mk.new_salt()
    reject(market, books, orderer, job_id, seed)
    books(market.defend(robot.address, job_id), robot.address)
    books(market.reveal_seed(orderer.address, job_id, seed), orderer.address)
    return draw(market, books, job_id, orderer)


class Audited(NamedTuple):
    """A job delivered, rejected, defended and drawn for audit, with books on every party."""

    orderer: Any
    robot: Any
    arbiter: str
    books: Books
    job_id: int
    job: mk.JobRequest
    auditor: str


def audited_job(chain, market, pool, company: str, delivery) -> Audited:
    """A new orderer and a new provider of `company`; the provider's delivery is rejected,
    defended, and an auditor of the pool is drawn."""
    orderer = chain.new_account(40)
    robot = provider(chain, market, company)
    people = [orderer.address, robot.address, market.arbiter, *(a.address for a in pool)]
    books = Books(chain, market, people)
    job_id, job = delivered_job(chain, market, books, orderer, robot, delivery)
    drawn = to_audit(market, books, orderer, robot, job_id)
    return Audited(orderer, robot, market.arbiter, books, job_id, job, drawn)


def by_address(accounts, address: str):
    return next(a for a in accounts if a.address == address)


def asset_exists(chain, asset_id: int) -> bool:
    try:
        chain.algorand.client.algod.asset_info(asset_id)
    except AlgodHTTPError as exc:
        if exc.code == 404:
            return False
        raise
    return True


def test_a_random_bytes_delivery_is_refunded_to_the_orderer(chain, market, terms, pool) -> None:
    """The audit's finding: 32 random bytes declared as a perfect map. The orderer rejects, the
    junk robot defends anyway, a third company's robot finds no spot agreeing: the orderer gets
    its whole payment back, the junk robot loses its bid bond (burned) and pays the audit."""
    orderer, junk, _, books, job_id, job, drawn = audited_job(
        chain, market, pool, "Junk Maps", JUNK
    )
    assert drawn in {a.address for a in pool}
    audits_before = market.reputation(drawn).audits_done  # the pool is the module's
    books(market.report(drawn, job_id, [0] * SPOTS, REPORT), drawn)
    dispute = market.dispute(job_id)
    assert (dispute.stage, dispute.passed, dispute.passes) == (mk.DisputeStage.REPORTED, False, 0)
    land_at(chain, dispute.deadline + 1)
    resolved = books(market.advance(orderer.address, job_id), orderer.address)
    assert resolved.event("Resolved").args["outcome"] == mk.Outcome.MAP_BAD

    fee, bond = int(terms.audit_fee), int(job.bond)
    assert books.delta(orderer.address) == -mk.ORDERER_BOX_MBR  # its money back, all of it
    assert books.delta(junk.address) == -bond - fee  # nothing paid for junk
    assert books.delta(drawn) == fee
    for other in pool:
        if other.address != drawn:
            assert books.delta(other.address) == 0
    assert books.burned() == bond
    books.check_conserved()
    assert market.job(job_id) is None and market.dispute(job_id) is None
    assert market.map_of_cell(job.cell_id) is None  # the registry never names the junk
    assert not asset_exists(chain, job.asset)  # the NFT is destroyed
    assert market.reputation(junk.address).disputes_lost == 1
    assert market.reputation(drawn).audits_done == audits_before + 1
    assert market.orderer_record(orderer.address).rejections_upheld == 1


def test_an_honest_map_survives_a_dishonest_rejection(chain, market, terms, pool) -> None:
    """An orderer rejects a good map to get it free, and appeals the audit that found it good;
    the arbiter upholds the report. The honest robot is paid its price and its bond, gets its
    prepaid audit fee back and half of what the orderer's bond has left after the audit; the
    orderer pays the price as on acceptance, the audit, the appeal and the burned half."""
    orderer, honest, arbiter_account, books, job_id, job, drawn = audited_job(
        chain, market, pool, "Honest Rovers", GOOD_MAP
    )
    books(market.report(drawn, job_id, [950, 900, 1000, 880, 920, 990, 940, 600], REPORT), drawn)
    assert market.dispute(job_id).passed  # 7 of 8 spots at 700 per mille or more
    books(market.appeal(orderer.address, job_id), orderer.address)
    books(market.rule(arbiter_account, job_id, True), arbiter_account)
    books(market.accept(orderer.address, job_id), orderer.address)  # collects the NFT

    fee, bond = int(terms.audit_fee), int(job.bond)
    challenge = mk.challenge_bond(terms, PRICE)
    rest = challenge - fee
    burned = rest * int(terms.burn_bps) // mk.BPS
    assert books.delta(honest.address) == PRICE + rest - burned
    assert (
        books.delta(orderer.address)
        == -(PRICE + mk.ASSET_MBR + mk.REGISTRY_BOX_MBR + challenge + terms.appeal_fee)
        - mk.ORDERER_BOX_MBR
    )
    assert books.delta(drawn) == fee
    assert books.delta(arbiter_account) == terms.appeal_fee
    assert books.burned() == burned
    books.check_conserved()
    assert market.map_of_cell(job.cell_id).asset == job.asset
    assert market.reputation(honest.address).disputes_won == 1
    assert market.orderer_record(orderer.address).rejections_overturned == 1
    assert bond > 0


def test_a_lazy_auditors_pass_of_junk_is_overturned_and_earns_it_nothing(
    chain, market, terms, pool
) -> None:
    """The lazy auditor: it passes a junk map without driving to a spot. The orderer appeals,
    the arbiter finds the map bad: the auditor is not paid (its fee, paid from the junk robot's
    defence, goes to the orderer who appealed), and the overturn is on its record."""
    orderer, junk, arbiter_account, books, job_id, job, drawn = audited_job(
        chain, market, pool, "Junk Maps Two", JUNK
    )
    overturned_before = market.reputation(drawn).audits_overturned  # the pool is the module's
    books(market.report(drawn, job_id, [1000] * SPOTS, REPORT), drawn)  # never looked
    assert market.dispute(job_id).passed
    books(market.appeal(orderer.address, job_id), orderer.address)
    ruled = books(market.rule(arbiter_account, job_id, False), arbiter_account)
    resolved = ruled.event("Resolved").args
    assert (resolved["outcome"], resolved["to_auditor"]) == (mk.Outcome.MAP_BAD, 0)

    fee, bond = int(terms.audit_fee), int(job.bond)
    assert books.delta(drawn) == 0  # nothing for a report the arbiter overturned
    assert books.delta(orderer.address) == -mk.ORDERER_BOX_MBR - terms.appeal_fee + fee
    assert books.delta(junk.address) == -bond - fee
    assert books.delta(arbiter_account) == terms.appeal_fee
    for other in pool:
        if other.address != drawn:
            assert books.delta(other.address) == 0
    assert books.burned() == bond
    books.check_conserved()
    assert market.map_of_cell(job.cell_id) is None
    assert market.reputation(drawn).audits_overturned == overturned_before + 1


def test_an_auditor_overturned_on_the_winners_appeal_pays_the_winner_its_fee(
    chain, market, terms, pool
) -> None:
    """The mirror case: an auditor fails an honest map (lazy, or paid off by the orderer). The
    robot appeals and the arbiter finds the map good: the robot is paid as if the report had
    passed, and the audit fee the orderer's bond paid goes to the robot, not to the auditor."""
    orderer, honest, arbiter_account, books, job_id, job, drawn = audited_job(
        chain, market, pool, "Honest Rovers Two", GOOD_MAP
    )
    overturned_before = market.reputation(drawn).audits_overturned  # the pool is the module's
    books(market.report(drawn, job_id, [0] * SPOTS, REPORT), drawn)
    assert not market.dispute(job_id).passed
    books(market.appeal(honest.address, job_id), honest.address)
    ruled = books(market.rule(arbiter_account, job_id, True), arbiter_account)
    assert ruled.event("Resolved").args["to_auditor"] == 0
    books(market.accept(orderer.address, job_id), orderer.address)  # collects the NFT

    fee = int(terms.audit_fee)
    challenge = mk.challenge_bond(terms, PRICE)
    rest = challenge - fee
    burned = rest * int(terms.burn_bps) // mk.BPS
    assert books.delta(drawn) == 0
    assert books.delta(honest.address) == PRICE + rest - burned + fee - terms.appeal_fee
    assert (
        books.delta(orderer.address)
        == -(PRICE + mk.ASSET_MBR + mk.REGISTRY_BOX_MBR + challenge) - mk.ORDERER_BOX_MBR
    )
    assert books.delta(arbiter_account) == terms.appeal_fee
    assert books.burned() == burned
    books.check_conserved()
    assert market.reputation(drawn).audits_overturned == overturned_before + 1


def test_the_winner_conceding_refunds_the_orderer(chain, market, terms) -> None:
    """Concession needs no audit: the orderer's money comes back, the winner's bond burns."""
    orderer = chain.new_account(40)
    junk = provider(chain, market, "Junk Maps")
    books = Books(chain, market, [orderer.address, junk.address])
    job_id, job = delivered_job(chain, market, books, orderer, junk, JUNK)
    reject(market, books, orderer, job_id, mk.new_salt())
    books(market.concede(junk.address, job_id), junk.address)
    assert books.delta(orderer.address) == -mk.ORDERER_BOX_MBR
    assert books.delta(junk.address) == -int(job.bond)
    assert books.burned() == int(job.bond)
    books.check_conserved()
    assert market.reputation(junk.address).conceded == 1
    assert not asset_exists(chain, job.asset)


def test_a_silent_winner_concedes_and_a_silent_orderer_loses(chain, market, terms) -> None:
    """Every deadline has a default, applied by anyone: the winner's silence concedes; an
    orderer that never reveals its seed after a defence loses the dispute."""
    orderer, stranger = chain.new_account(40), chain.new_account(2)
    robot = provider(chain, market, "Quiet Rovers")
    books = Books(chain, market, [orderer.address, robot.address, stranger.address])
    first, job = delivered_job(chain, market, books, orderer, robot, JUNK)
    reject(market, books, orderer, first, mk.new_salt())
    with rejected("deadline not passed"):
        market.advance(stranger.address, first)
    land_at(chain, market.dispute(first).deadline + 1)
    with rejected("answer window closed"):
        market.defend(robot.address, first)
    books(market.advance(stranger.address, first), stranger.address)
    assert books.delta(orderer.address) == -mk.ORDERER_BOX_MBR
    assert books.delta(robot.address) == -int(job.bond)

    second, job2 = delivered_job(chain, market, books, orderer, robot, GOOD_MAP)
    reject(market, books, orderer, second, mk.new_salt())
    books(market.defend(robot.address, second), robot.address)
    land_at(chain, market.dispute(second).deadline + 1)
    books(market.advance(stranger.address, second), stranger.address)
    challenge = mk.challenge_bond(terms, PRICE)
    burned = challenge * int(terms.burn_bps) // mk.BPS  # no audit: all of the bond is at stake
    assert books.delta(robot.address) == -int(job.bond) + PRICE + challenge - burned
    assert books.delta(stranger.address) == 0
    assert books.burned() == int(job.bond) + burned
    books.check_conserved()


def test_a_silent_auditor_forfeits_its_stake_and_another_is_drawn(
    chain, terms, arbiter, tmp_path
) -> None:
    """The drawn auditor never reports: its stake is burned, its deposits come back, it leaves
    the pool, and the next draw picks the other member; the audit then runs as usual."""
    market = new_market(  # its own, for a pool of exactly two; the module's pool stays whole
        chain, tmp_path, rules=DEFAULT_RULES, name="Two", disputes=terms, arbiter=arbiter.address
    )
    orderer = chain.new_account(40)
    robot = provider(chain, market, "Honest Rovers")
    lazy, diligent = provider(chain, market, "Lazy Audits"), provider(chain, market, "Diligent")
    people = [orderer.address, robot.address, lazy.address, diligent.address]
    books = Books(chain, market, people)
    for member in (lazy, diligent):
        books(market.join_audit_pool(member.address), member.address)
    job_id, job = delivered_job(chain, market, books, orderer, robot, GOOD_MAP)
    first = to_audit(market, books, orderer, robot, job_id)
    silent = by_address([lazy, diligent], first)
    other = diligent if silent is lazy else lazy
    with rejected("only the drawn auditor reports"):
        market.report(other.address, job_id, [1000] * SPOTS, REPORT)
    land_at(chain, market.dispute(job_id).deadline + 1)
    books(market.advance(orderer.address, job_id), orderer.address)
    assert market.auditor(silent.address) is None and market.pool_size() == 1
    assert draw(market, books, job_id, orderer) == other.address
    books(market.report(other.address, job_id, [1000] * SPOTS, REPORT), other.address)
    land_at(chain, market.dispute(job_id).deadline + 1)
    books(market.advance(orderer.address, job_id), orderer.address)
    books(market.leave_audit_pool(other.address), other.address)  # its stake back

    stake, fee = int(terms.audit_stake), int(terms.audit_fee)
    rest = mk.challenge_bond(terms, PRICE) - fee
    burned = rest * int(terms.burn_bps) // mk.BPS
    assert books.delta(silent.address) == -stake  # its deposits back, its stake burned
    assert books.delta(other.address) == fee
    assert books.delta(robot.address) == PRICE + rest - burned
    assert books.burned() == stake + burned
    books.check_conserved()
    assert market.reputation(silent.address).audits_missed == 1


def test_no_auditor_and_a_silent_arbiter_give_everyone_their_money_back(
    chain, terms, arbiter, tmp_path
) -> None:
    """With no auditor to draw, the arbiter decides; if it is silent too, the dispute is void:
    each party gets back what it paid in, the NFT is destroyed, nothing is burned."""
    market = new_market(
        chain, tmp_path, rules=DEFAULT_RULES, name="Empty", disputes=terms, arbiter=arbiter.address
    )
    orderer = chain.new_account(40)
    robot = provider(chain, market, "Honest Rovers")
    books = Books(chain, market, [orderer.address, robot.address])
    job_id, job = delivered_job(chain, market, books, orderer, robot, GOOD_MAP)
    to_audit_attempt = mk.new_salt()
    reject(market, books, orderer, job_id, to_audit_attempt)
    books(market.defend(robot.address, job_id), robot.address)
    books(market.reveal_seed(orderer.address, job_id, to_audit_attempt), orderer.address)
    drawn = books(market.draw_auditor(orderer.address, job_id), orderer.address)
    assert drawn.event("Appealed").args["appellant"] == mk.encoding.encode_address(bytes(32))
    land_at(chain, market.dispute(job_id).deadline + 1)
    resolved = books(market.advance(orderer.address, job_id), orderer.address)
    assert resolved.event("Resolved").args["outcome"] == mk.Outcome.VOID
    assert books.delta(orderer.address) == -mk.ORDERER_BOX_MBR
    assert books.delta(robot.address) == 0
    assert books.burned() == 0
    books.check_conserved()


def test_only_the_parties_act_at_each_stage(chain, market, pool) -> None:
    orderer, stranger = chain.new_account(40), chain.new_account(5)
    robot = provider(chain, market, "Honest Rovers")
    books = Books(chain, market, [orderer.address, robot.address])
    job_id, _ = delivered_job(chain, market, books, orderer, robot, GOOD_MAP)
    with rejected("only the orderer rejects"):
        market.reject(stranger.address, job_id, evidence=EVIDENCE, seed=b"s" * 32)
    seed = mk.new_salt()
    reject(market, books, orderer, job_id, seed)
    with rejected("not awaiting acceptance"):
        market.claim_payment(robot.address, job_id)
    with rejected("only the winner defends"):
        market.defend(stranger.address, job_id)
    books(market.defend(robot.address, job_id), robot.address)
    with rejected("seed does not match"):
        market.reveal_seed(orderer.address, job_id, b"x" * 32)
    with rejected("only the orderer reveals"):
        market.reveal_seed(stranger.address, job_id, seed)
    books(market.reveal_seed(orderer.address, job_id, seed), orderer.address)
    drawn = draw(market, books, job_id, stranger)
    with rejected("one score per sample spot"):
        market.report(drawn, job_id, [1000] * (SPOTS - 1), REPORT)
    with rejected("scores are per mille"):
        market.report(drawn, job_id, [1001] * SPOTS, REPORT)
    books(market.report(drawn, job_id, [1000] * SPOTS, REPORT), drawn)
    with rejected("only the parties appeal"):
        market.appeal(stranger.address, job_id)
    with rejected("not at this stage"):
        market.rule(market.arbiter, job_id, False)
