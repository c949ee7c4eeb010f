"""The paper's cost function (eqs. 1-3) with P_u and the margin, against hand-computed numbers."""

from __future__ import annotations

import math
from statistics import NormalDist

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.cost import (
    UINT64_MAX,
    CostBreakdown,
    CostModel,
    CostParams,
    format_algo,
    load_cost_function,
    load_cost_model,
    odometry_sigma_m,
    paper_cost,
    price_to_real_cost_ratio,
    real_cost,
    short_algo,
    to_microalgo,
    uncertainty_factor,
    z_score,
)

# E_d 50 J/m, F_E 2 microalgo/J, L 1000 s, V 0.5 m/s, t_task 10 s: round numbers to check by hand.
HAND = dict(
    energy_j_per_m=50.0,
    fee_microalgo_per_j=2.0,
    lifespan_s=1000.0,
    speed_m_per_s=0.5,
    task_time_s=10.0,
    margin=0.5,
)
Z1 = NormalDist().cdf(1.0)  # the confidence whose z_c is exactly 1


def test_eqs_1_to_3_without_uncertainty():
    # confidence 0.5 -> z_c = 0 -> P_u = 1.
    b = paper_cost(CostParams(**HAND, confidence=0.5), 100.0)
    assert b.energy_j == 5000.0  # E = 100 m * 50 J/m
    assert b.time_s == 210.0  # dt = 100 / 0.5 + 10
    assert b.lifespan_use == pytest.approx(1.21)  # L_U = 210 / 1000 + 1
    assert b.uncertainty == 1.0
    assert b.cost_microalgo == pytest.approx(12_100.0)  # 5000 * 2 * 1.21 * 1
    assert b.price_microalgo == 18_150  # * (1 + 0.5)


def test_uncertainty_factor_by_hand():
    # k = 0.3 m/sqrt(m), alpha = 4 %: sigma(100 m) = sqrt(0.09 * 100 + 4^2) = 5 m; z_c = 1.
    params = CostParams(
        **HAND, odometry_noise_m_per_sqrt_m=0.3, odometry_drift_fraction=0.04, confidence=Z1
    )
    assert odometry_sigma_m(params, 100.0) == pytest.approx(5.0)
    assert uncertainty_factor(params, 100.0) == pytest.approx(1.05)
    b = paper_cost(params, 100.0)
    assert b.cost_microalgo == pytest.approx(12_705.0)  # 12 100 * 1.05
    assert b.price_microalgo == 19_058  # ceil(12 705 * 1.5 = 19 057.5)


def test_z_score_and_limits_of_p_u():
    assert z_score(0.95) == pytest.approx(1.644854, abs=1e-6)
    params = CostParams(odometry_noise_m_per_sqrt_m=0.05, odometry_drift_fraction=0.02)
    assert uncertainty_factor(params, 0.0) == 1.0  # no travel, nothing to budget
    # long tours: the random walk fades, the systematic part stays: P_u -> 1 + z_c * alpha
    assert uncertainty_factor(params, 1e9) == pytest.approx(1 + 1.644854 * 0.02, rel=1e-6)


def test_defaults_are_a_turtlebot3_and_reproduce_the_papers_markup():
    p = CostParams()
    assert p.speed_m_per_s <= 0.22 and p.lifespan_s == pytest.approx(2 * 365.25 * 86400)
    b = paper_cost(p, 40.0)  # about one 4 m hexagon's exploration tour
    assert b.energy_j == 1600.0 and b.time_s == 200.0
    sigma = math.sqrt(0.05**2 * 40 + (0.02 * 40) ** 2)
    assert b.uncertainty == pytest.approx(1 + 1.6448536 * sigma / 40)
    assert b.price_microalgo == 331_321  # 1600 J * 100 uA/J * L_U * 1.0354 * 2
    # Measured = planned: price / real cost = P_u * (1 + margin), near the paper's 2.18.
    ratio = price_to_real_cost_ratio(b.price_microalgo, real_cost(p, b.energy_j, b.time_s))
    assert ratio == pytest.approx(b.uncertainty * 2, rel=1e-5)
    assert 2.0 < ratio < 2.18


def test_real_cost_by_hand():
    r = real_cost(CostParams(**HAND), energy_j=6000.0, time_s=300.0)
    assert r.lifespan_use == pytest.approx(1.3)
    assert r.cost_microalgo == 15_600  # 6000 J * 2 * 1.3, no margin, no P_u
    assert price_to_real_cost_ratio(19_058, r) == pytest.approx(19_058 / 15_600)
    assert price_to_real_cost_ratio(5, real_cost(CostParams(), 0.0, 0.0)) == math.inf
    with pytest.raises(ValueError, match="measured energy_j must be"):
        real_cost(CostParams(), -1.0, 10.0)


params_strategy = st.builds(
    CostParams,
    energy_j_per_m=st.floats(1, 500),
    fee_microalgo_per_j=st.floats(0.01, 1000),
    lifespan_s=st.floats(3600, 1e9),
    speed_m_per_s=st.floats(0.01, 5),
    task_time_s=st.floats(0, 1000),
    odometry_noise_m_per_sqrt_m=st.floats(0, 1),
    odometry_drift_fraction=st.floats(0, 0.5),
    confidence=st.floats(0.5, 0.999),
    margin=st.floats(0, 5),
)


@given(params_strategy, st.floats(0, 10_000), st.floats(0, 10_000))
def test_price_is_monotone_in_distance(params, a, b):
    short, long = sorted((a, b))
    assert paper_cost(params, short).price_microalgo <= paper_cost(params, long).price_microalgo


@given(params_strategy, st.floats(0.001, 10_000))
def test_price_covers_the_planned_job_with_margin_and_buffer(params, distance):
    b = paper_cost(params, distance)
    assert b.uncertainty >= 1.0 and b.lifespan_use >= 1.0
    assert b.price_microalgo >= b.cost_microalgo * (1 + params.margin) - 1e-6  # rounded up
    # If the job goes as planned, its real cost is C without the uncertainty buffer.
    planned = real_cost(params, b.energy_j, b.time_s)
    assert abs(planned.cost_microalgo - b.cost_microalgo / b.uncertainty) <= 0.5 + 1e-6


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"speed_m_per_s": -1}, r"cost parameter 'speed_m_per_s' must be > 0 \(got -1\)"),
        ({"speed_m_per_s": 0}, "'speed_m_per_s' must be > 0"),
        ({"energy_j_per_m": "40"}, "'energy_j_per_m' must be a number"),
        ({"margin": True}, "'margin' must be a number"),
        ({"confidence": 1.0}, r"'confidence' must be in \[0.5, 1\)"),
        ({"confidence": 0.3}, "'confidence' must be in"),
        ({"lifespan_s": float("inf")}, "'lifespan_s' must be > 0"),
        ({"odometry_drift_fraction": -0.1}, "'odometry_drift_fraction' must be >= 0"),
        ({"speed": 0.2}, "unknown cost parameter 'speed' \\(known: .*speed_m_per_s"),
    ],
)
def test_bad_parameters_name_the_field(table, message):
    with pytest.raises(ValueError, match=message):
        CostParams.from_mapping(table)


def test_bad_distance_is_refused():
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="distance must be a finite number"):
            paper_cost(CostParams(), bad)


def test_cost_model_from_toml(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(
        "[cost]\nenergy_j_per_m = 50\nfee_microalgo_per_j = 2\nlifespan_s = 1000\n"
        "speed_m_per_s = 0.5\ntask_time_s = 10\nmargin = 0.5\nconfidence = 0.5\n"
    )
    model = load_cost_model(path)
    assert model.params.energy_j_per_m == 50.0 and isinstance(model.params.margin, float)
    assert model.price(100.0).price_microalgo == 18_150
    assert model.real_cost(6000.0, 300.0).cost_microalgo == 15_600
    path.write_text("[cost\n")
    with pytest.raises(ValueError, match="is not valid TOML"):
        load_cost_model(path)
    with pytest.raises(ValueError, match="cannot read cost config"):
        load_cost_model(tmp_path / "missing.toml")


PLUGIN = """
from agents.cost import CostBreakdown

def flat_fee(params, distance_m):
    fee = int(params.extra["fee_per_m"] * distance_m)
    return CostBreakdown(distance_m, 0.0, 0.0, 1.0, 1.0, float(fee), 0.0, fee)

def broken(params, distance_m):
    return 42
"""


def test_plug_in_cost_function(tmp_path, monkeypatch):
    (tmp_path / "my_robot_pricing.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    model = CostModel.from_config(
        {"function": "my_robot_pricing:flat_fee", "margin": 0.1, "extra": {"fee_per_m": 7}}
    )
    b = model.price(10.0)
    assert isinstance(b, CostBreakdown) and b.price_microalgo == 70
    bad = CostModel.from_config({"function": "my_robot_pricing:broken"})
    with pytest.raises(ValueError, match="returned int, expected agents.cost.CostBreakdown"):
        bad.price(10.0)


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("agents.cost.paper_cost", "must look like 'package.module:callable'"),
        (":paper_cost", "must look like"),
        ("no_such_pkg_xyz.mod:f", "cannot import 'no_such_pkg_xyz.mod'"),
        ("agents.cost:no_such_function", "'agents.cost' has no 'no_such_function'"),
        ("agents.cost:UINT64_MAX", "is not callable"),
        ("agents.cost:format_algo", r"must accept \(params, distance_m\)"),
    ],
)
def test_bad_cost_function_path_is_one_clear_error(path, message):
    with pytest.raises(ValueError, match=message):
        load_cost_function(path)


def test_default_cost_function_is_the_papers():
    assert load_cost_function("agents.cost:paper_cost") is paper_cost
    assert CostModel.from_config({}).function is paper_cost


# --- what a report and a config error show --------------------------------------------------


def test_the_breakdown_reports_the_distance_and_margin_it_priced():
    params = CostParams(**HAND)
    b = paper_cost(params, 12.5)
    assert (b.distance_m, b.margin) == (12.5, 0.5)
    assert isinstance(b.distance_m, float) and paper_cost(params, 3).distance_m == 3.0


def test_real_cost_reports_what_was_measured():
    r = real_cost(CostParams(**HAND), energy_j=6000.0, time_s=300.0)
    assert (r.energy_j, r.time_s) == (6000.0, 300.0)
    for energy, time_s in ((1.0, -1.0), (1.0, float("nan"))):
        with pytest.raises(ValueError, match=r"measured time_s must be a finite number >= 0"):
            real_cost(CostParams(), energy, time_s)


def test_prices_round_up_to_whole_microalgos_but_not_float_noise():
    assert to_microalgo(100.0) == 100
    assert to_microalgo(100.000002) == 101  # a real 2e-6 microalgo more: one more microalgo
    assert to_microalgo(100.0000002) == 100  # below 1e-6: float noise, not a price
    assert to_microalgo(UINT64_MAX) == UINT64_MAX  # the largest price a uint64 holds
    with pytest.raises(ValueError, match="does not fit in a uint64"):
        to_microalgo(UINT64_MAX + 1)


def test_algo_amounts_are_shown_to_the_microalgo():
    assert format_algo(1_234_567) == "1.234567 ALGO"
    assert format_algo(50_000) == "0.050000 ALGO"


def test_algo_amounts_in_a_sentence_drop_trailing_zeros_only():
    assert short_algo(1_000_000) == "1 ALGO"
    assert short_algo(10_000_000) == "10 ALGO"  # the zero before the point stays
    assert short_algo(250_000) == "0.25 ALGO"
    assert short_algo(1) == "0.000001 ALGO"
    assert short_algo(0) == "0 ALGO"


def test_unknown_parameter_lists_the_known_ones():
    with pytest.raises(ValueError) as err:
        CostParams.from_mapping({"speed": 0.2})
    known = ", ".join(sorted(f for f in CostParams.__dataclass_fields__))
    assert str(err.value) == f"unknown cost parameter 'speed' (known: {known})"


def test_tables_that_are_not_tables_are_named():
    with pytest.raises(ValueError, match=r"cost parameter 'extra' must be a table \(got 5\)"):
        CostParams(extra=5)
    with pytest.raises(ValueError, match=r"the cost config must be a table \(got 5\)"):
        CostModel.from_config(5)


def test_a_config_file_without_a_cost_table_gives_the_defaults(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('name = "alpha-1"\n')
    model = load_cost_model(path)
    assert model.params == CostParams() and model.function is paper_cost


NESTED_PLUGIN = """
from agents.cost import CostBreakdown

def _breakdown(price):
    return CostBreakdown(1.0, 0.0, 0.0, 1.0, 1.0, float(price), 0.0, price)

class Rates:
    @staticmethod
    def free(params, distance_m):
        return _breakdown(0)

    @staticmethod
    def most(params, distance_m):
        return _breakdown(2**64 - 1)

    @staticmethod
    def too_much(params, distance_m):
        return _breakdown(2**64)
"""


def test_plug_in_prices_may_use_the_whole_uint64_range(tmp_path, monkeypatch):
    (tmp_path / "fleet_rates.py").write_text(NESTED_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    free = CostModel.from_config({"function": "fleet_rates:Rates.free"})  # a nested attribute
    assert free.function_path == "fleet_rates:Rates.free"
    assert free.price(5.0).price_microalgo == 0
    most = CostModel.from_config({"function": "fleet_rates:Rates.most"})
    assert most.price(5.0).price_microalgo == UINT64_MAX
    too_much = CostModel.from_config({"function": "fleet_rates:Rates.too_much"})
    with pytest.raises(ValueError) as err:
        too_much.price(5.0)
    assert str(err.value) == (
        "cost function 'fleet_rates:Rates.too_much' priced a job at 18446744073709551616 "
        "microalgo, outside 0..2^64-1"
    )


def test_a_cost_function_path_that_is_not_text_or_has_two_colons_is_named():
    with pytest.raises(ValueError, match="must look like 'package.module:callable'"):
        load_cost_function(42)
    with pytest.raises(ValueError, match="'agents.cost' has no 'paper_cost:x'"):
        load_cost_function("agents.cost:paper_cost:x")
