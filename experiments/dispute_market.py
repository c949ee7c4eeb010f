"""Who gains and who loses when parties cheat the dispute path, and whether reputation shows it.

Off chain and fast: a population of companies and orderers runs many jobs through the
market's dispute rules, money booked to the microalgo exactly as `MappingMarket._resolve`,
`appeal` and `rule` move it (deploy.market's default rules), and each job's ARC-28 events are
written as the contract would emit them, so that every party's record is computed by
agents.reputation from events alone, the way anybody reading the chain would.

The parties:
- Alpha and Beta map honestly and defend every rejection (their own check passes);
- Junk delivers a 60 % survey claimed as full (cheaper to make) and defends anyway, betting on
  the audit; its robot sits in the audit pool and would pass its own company's maps (collusion);
- Lazy is in the audit pool only, and passes every map without driving to the spots;
- the honest orderer rejects only maps its own checks fail (Junk's: the coverage it measures
  from the map file, agents.audit.measured_coverage, is 60 %); the greedy orderer also
  rejects honest maps at rate p, to get them free;
- the arbiter rules by the truth when a wronged honest party appeals (dishonest parties do not
  appeal: they know the truth is against them).

An honest auditor's verdict is drawn from the measured detection table (experiments.disputes,
k = 8, the market's 7-of-8 rule): it fails an honest map with probability 0.002 and a 60 %
survey claimed full with probability 0.908. Drive costs come from the cost function's real
cost (agents.cost.real_cost) of the distances driven: a full tour, 60 % of it, an audit's spots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from agents.cost import CostParams, paper_cost, real_cost
from agents.reputation import OrdererStanding, Standings, from_orderer_box, orderer_problem
from agents.reputation import standings as standings_of
from deploy.market import DEFAULT_DISPUTE_RULES, DEFAULT_RULES
from experiments.analysis import markdown_table
from market.client import BPS, Event, OrdererRecord, Outcome, challenge_bond, job_bond

HONEST_SO, GREEDY_SO, ARBITER, BURNED = "SO honest", "SO greedy", "arbiter", "burned"
COMPANY = {"alpha-1": "Alpha", "beta-1": "Beta", "junk-1": "Junk", "lazy-1": "Lazy"}
BIDDERS = ("alpha-1", "beta-1", "junk-1")  # Lazy only audits
POOL = tuple(COMPANY)
HONEST_MAPPERS = ("alpha-1", "beta-1")


class Auditing(StrEnum):
    """How a pool member audits."""

    HONEST = "honest"  # drives to the spots and scores them
    LAZY = "lazy"  # passes without looking
    COLLUDING = "colluding"  # passes its own company's maps, audits the others honestly


AUDITING = {
    "alpha-1": Auditing.HONEST,
    "beta-1": Auditing.HONEST,
    "junk-1": Auditing.COLLUDING,
    "lazy-1": Auditing.LAZY,
}


@dataclass(frozen=True)
class Population:
    """One run's terms (the defaults are the README's table)."""

    jobs: int = 400
    seed: int = 14
    reject_rate: float = 0.5  # the greedy orderer rejects honest maps this often
    appeals: bool = True  # a wronged honest party appeals a wrong report
    min_orderer_score: float = 0.0  # Alpha's and Beta's robots skip orderers below it
    max_price: int = 1_000_000  # each job's budget (sets the bid bond)
    tour_m: float = 40.0  # an honest map's drive
    junk_share: float = 0.6  # the share of it Junk drives
    audit_m: float = 25.0  # an auditor's drive to the 8 spots and back
    honest_fail: float = 0.002  # an honest audit wrongs an honest map (measured)
    junk_fail: float = 0.908  # an honest audit catches a 60 % survey (measured)

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise ValueError("--jobs must be at least 1")
        if not 0.0 <= self.reject_rate <= 1.0:
            raise ValueError(f"--reject-rate is a probability, 0..1 (got {self.reject_rate:g})")
        if not 0.0 <= self.min_orderer_score <= 1.0:
            raise ValueError(f"--min-orderer-score is 0..1 (got {self.min_orderer_score:g})")


@dataclass
class Tally:
    """What the run did, beyond the books."""

    junk_paid: int = 0  # Junk maps paid for (goal 0)
    honest_maps_lost: int = 0  # honest maps destroyed by a wrong outcome (goal 0)
    collusion_draws: int = 0  # a colluder drawn to audit its own company's map
    lazy_passes: int = 0
    appeals: int = 0
    maps: dict[str, int] = field(default_factory=dict)  # orderer -> real maps it paid for
    skipped: dict[str, int] = field(default_factory=dict)  # orderer -> jobs honest robots skipped
    jobs_of: dict[str, int] = field(default_factory=dict)


@dataclass
class Run:
    population: Population
    chain: dict[str, int]  # microalgo each party gained (negative: lost) on chain
    drive: dict[str, int]  # microalgo each party spent driving (real cost)
    events: list[Event]
    tally: Tally
    counters: dict[str, OrdererRecord]  # the contract's orderer boxes, as the robots read them
    price: int  # every job's price (one tour, one cost function)

    def standings(self) -> Standings:
        return standings_of(self.events)


def _drive_cost(params: CostParams, metres: float) -> int:
    cost = real_cost(params, metres * params.energy_j_per_m, metres / params.speed_m_per_s)
    return round(cost.cost_microalgo)


def run(population: Population) -> Run:
    """Every job of the population, in order, from one seed."""
    p = population
    rng = np.random.default_rng(p.seed)
    rules, disputes = DEFAULT_RULES, DEFAULT_DISPUTE_RULES
    params = CostParams()
    price = paper_cost(params, p.tour_m).price_microalgo
    bond = job_bond(rules, p.max_price)
    challenge = challenge_bond(disputes, price)
    fee, appeal_fee = int(disputes.audit_fee), int(disputes.appeal_fee)
    burn = (challenge - fee) * int(disputes.burn_bps) // BPS
    full, junk_drive = _drive_cost(params, p.tour_m), _drive_cost(params, p.tour_m * p.junk_share)
    audit_drive = _drive_cost(params, p.audit_m)

    parties = [HONEST_SO, GREEDY_SO, *COMPANY, ARBITER, BURNED]
    chain, drive = dict.fromkeys(parties, 0), dict.fromkeys(parties, 0)
    counters = {so: OrdererRecord(0, 0, 0) for so in (HONEST_SO, GREEDY_SO)}
    tally = Tally(
        skipped=dict.fromkeys(counters, 0),
        jobs_of=dict.fromkeys(counters, 0),
        maps=dict.fromkeys(counters, 0),
    )
    events = [
        Event("ProviderRegistered", {"provider": r, "name": c, "stake": 0})
        for r, c in COMPANY.items()
    ]

    def pay(party: str, amount: int) -> None:
        chain[party] += amount

    def count(so: str, *, upheld: int = 0, overturned: int = 0, rejections: int = 0) -> None:
        r = counters[so]
        counters[so] = OrdererRecord(
            r.rejections + rejections,
            r.rejections_upheld + upheld,
            r.rejections_overturned + overturned,
        )

    for job in range(1, p.jobs + 1):
        so = GREEDY_SO if rng.random() < 0.5 else HONEST_SO
        tally.jobs_of[so] += 1
        standing = from_orderer_box(counters[so])
        willing = [
            r
            for r in BIDDERS
            if r not in HONEST_MAPPERS
            or not orderer_problem(standing, min_score=p.min_orderer_score)
        ]
        if len(willing) < len(BIDDERS):
            tally.skipped[so] += 1
        winner = willing[int(rng.integers(len(willing)))]
        good = winner in HONEST_MAPPERS
        drive[winner] += full if good else junk_drive
        events += [
            Event("JobCreated", {"job_id": job, "orderer": so}),
            Event("Awarded", {"job_id": job, "winner": winner, "price": price}),
            Event("Delivered", {"job_id": job, "winner": winner}),
        ]
        rejects = not good or (so == GREEDY_SO and rng.random() < p.reject_rate)
        if not rejects:
            pay(so, -price)
            pay(winner, price)
            events.append(Event("Paid", {"job_id": job, "winner": winner, "burned": 0}))
            tally.junk_paid += not good
            tally.maps[so] += good
            continue
        count(so, rejections=1)
        events += [
            Event("Rejected", {"job_id": job, "orderer": so, "bond": challenge}),
            Event("Defended", {"job_id": job, "winner": winner}),  # everyone defends
        ]
        eligible = [a for a in POOL if COMPANY[a] != COMPANY[winner]]  # draw_auditor's rule
        auditor = eligible[int(rng.integers(len(eligible)))]
        style = AUDITING[auditor]
        if style is Auditing.COLLUDING and COMPANY[auditor] == COMPANY[winner]:
            tally.collusion_draws += 1
            passed = True
        elif style is Auditing.LAZY:
            passed = True
            tally.lazy_passes += 1
        else:
            drive[auditor] += audit_drive
            passed = rng.random() >= (p.honest_fail if good else p.junk_fail)
        events += [
            Event("AuditorDrawn", {"job_id": job, "auditor": auditor, "attempt": 0}),
            Event("Reported", {"job_id": job, "auditor": auditor, "passed": passed}),
        ]
        outcome_good, appellant = passed, None
        if p.appeals and passed != good:  # the wronged party is the honest one: it appeals
            appellant = so if passed else winner
            pay(appellant, -appeal_fee)
            pay(ARBITER, appeal_fee)
            tally.appeals += 1
            events.append(Event("Appealed", {"job_id": job, "appellant": appellant}))
            outcome_good = good  # the arbiter rules by the truth: it overturns the report
        # The loser's prepaid fee, whichever side lost: to the auditor, unless the arbiter
        # overturned its report; then to the appellant, who was right.
        pay(auditor if appellant is None else appellant, fee)
        if outcome_good:
            pay(so, -price - challenge)
            pay(winner, price + challenge - fee - burn)
            pay(BURNED, burn)
            count(so, overturned=1)
            tally.junk_paid += not good
            tally.maps[so] += good
            outcome, to_orderer = Outcome.MAP_GOOD, 0
        else:
            pay(winner, -bond - fee)
            pay(BURNED, bond)
            count(so, upheld=1)
            tally.honest_maps_lost += good
            outcome, to_orderer = Outcome.MAP_BAD, p.max_price + challenge
            to_orderer += fee if appellant == so else 0
        events.append(
            Event("Resolved", {"job_id": job, "outcome": int(outcome), "to_orderer": to_orderer})
        )
    return Run(p, chain, drive, events, tally, counters, price)


# ------------------------------------------------------------------ the report


SCENARIOS = (
    ("appeals; robots bid for every orderer", {}),
    ("appeals; Alpha and Beta skip orderers scoring below 0.6", {"min_orderer_score": 0.6}),
    ("no appeals", {"appeals": False}),
)


def party_rows(result: Run) -> list[dict]:
    """One row per party: money on chain, drive cost, net, and its record's scores. For an
    orderer, `net` adds back what the real maps it received cost at the market's price: what is
    left is what disputes and junk cost it."""
    record = result.standings()
    companies = record.companies()
    rows = []
    for party in [*COMPANY, HONEST_SO, GREEDY_SO, ARBITER, BURNED]:
        row = {
            "party": COMPANY.get(party, party),
            "chain": result.chain[party],
            "drive": result.drive[party],
            "net": result.chain[party] - result.drive[party],
            "score": None,
            "audit_score": None,
            "record": "",
        }
        if party in COMPANY:
            s = companies[COMPANY[party]]
            row["score"], row["audit_score"] = s.score, s.audit_score
            row["record"] = (
                f"paid {s.accepted + s.disputes_won} maps; disputes won {s.disputes_won}, "
                f"lost {s.disputes_lost}; audits {s.audits_done}, overturned "
                f"{s.audits_overturned}"
            )
        elif party in (HONEST_SO, GREEDY_SO):
            o = record.orderers.get(party, OrdererStanding())
            maps = result.tally.maps[party]
            row["net"] += maps * result.price
            row["score"] = o.score
            row["record"] = (
                f"{o.jobs} jobs, {maps} maps; rejections upheld {o.rejections_upheld}, "
                f"overturned {o.rejections_overturned}; skipped by robots "
                f"{result.tally.skipped[party]}"
            )
        rows.append(row)
    return rows


def _algo(microalgo: int) -> str:
    return f"{microalgo / 1e6:+.2f}"


def _score(value: float | None) -> str:
    return "" if value is None else f"{value:.2f}"


def markdown(results: list[tuple[str, Run]]) -> str:
    first = results[0][1]
    p = first.population
    lines = [
        f"{p.jobs} jobs, seed {p.seed}, price {first.price / 1e6:.2f} ALGO a map; the greedy "
        f"orderer rejects honest maps at p = {p.reject_rate:g}. ALGO per party: *chain* paid "
        "and received on chain; *drive* the real cost of the distance driven; *net* chain - "
        "drive, and for an orderer plus what its real maps cost at the market's price (what "
        "disputes and junk cost it); scores by agents.reputation from the events.",
        "",
    ]
    for title, result in results:
        t = result.tally
        lines += [
            f"**{title}**: junk maps paid {t.junk_paid}, honest maps lost "
            f"{t.honest_maps_lost}, colluder drawn on its own company's map "
            f"{t.collusion_draws}, lazy passes {t.lazy_passes}, appeals {t.appeals}",
            "",
            "| party | chain | drive | net | score | as auditor | record |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in party_rows(result):
            drive = _algo(-r["drive"]) if r["drive"] else ""
            lines.append(
                f"| {r['party']} | {_algo(r['chain'])} | {drive} | {_algo(r['net'])} | "
                f"{_score(r['score'])} | {_score(r['audit_score'])} | {r['record']} |"
            )
        lines.append("")
    return "\n".join(lines)


def scenario_runs(base: Population) -> list[tuple[str, Run]]:
    """The README's three scenarios on one population."""
    from dataclasses import replace

    return [(title, run(replace(base, **change))) for title, change in SCENARIOS]


REJECT_RATES = (0.1, 0.25, 0.5, 1.0)


def reject_rate_rows(base: Population) -> list[dict]:
    """The greedy orderer at several rates p (appeals on): what it loses, how its record reads."""
    from dataclasses import replace

    rows = []
    for rate in REJECT_RATES:
        result = run(replace(base, reject_rate=rate))
        parties = {r["party"]: r for r in party_rows(result)}
        greedy = result.standings().orderers[GREEDY_SO]
        rows.append(
            {
                "p": rate,
                "net": parties[GREEDY_SO]["net"],
                "score": greedy.score,
                "overturned_rate": greedy.overturned_rate,
                "honest_score": parties[HONEST_SO]["score"],
                "junk_paid": result.tally.junk_paid,
                "honest_maps_lost": result.tally.honest_maps_lost,
            }
        )
    return rows


def reject_rate_markdown(rows: list[dict]) -> str:
    header = ("p", "its net ALGO", "its score", "rejections overturned", "honest orderer's score",
              "junk paid", "honest maps lost")  # fmt: skip
    lines = [
        (f"{r['p']:g}", _algo(r["net"]), f"{r['score']:.2f}", f"{r['overturned_rate']:.0%}",
         f"{r['honest_score']:.2f}", r["junk_paid"], r["honest_maps_lost"])
        for r in rows
    ]  # fmt: skip
    title = "**The greedy orderer against its rate p** (appeals; robots bid for everyone):\n\n"
    return title + markdown_table(header, lines)
