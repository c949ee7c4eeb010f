"""The robot's price for a job: the paper's cost function (eqs. 1-3) plus a profit margin.

    C   = E * F_E * L_U * P_u                       (1)
    E   = dD * E_d                                  (2)
    L_U = dt / L + 1,   dt = dD / V + t_task         (3)

dD is the distance the robot's planner gives for the job. The paper leaves P_u as "navigational
uncertainty as a Gaussian"; this module makes it concrete (see `uncertainty_factor`):

    sigma(dD) = sqrt(k^2 * dD + (alpha * dD)^2)     odometry error after driving dD metres
    P_u       = 1 + z_c * sigma(dD) / dD            (P_u = 1 when dD = 0)

The distance the robot really needs is modelled as Gaussian around the plan, N(dD, sigma^2): wheel
slip on regolith and drift corrections make the real path longer than the planned one. The robot
budgets the c-quantile of that distribution, dD + z_c * sigma, so that with confidence c the price
covers the whole tour; P_u is that budget over the plan. sigma has the two classic odometry error
parts: a random walk (independent slips per metre, variance grows with distance: k in m/sqrt(m))
and a systematic part (wheel-radius/slip calibration error, grows linearly: alpha, a fraction).
With the random walk alone P_u would grow without bound for tiny jobs; with the linear part alone
it would be a constant. Together, P_u falls towards 1 + z_c * alpha as jobs get longer, while the
buffer in metres, z_c * sigma, always grows with dD, so the price is monotone in dD.

The bid is ceil(C * (1 + margin)) microalgos. `real_cost` is what a finished job actually cost the
robot from MEASURED energy and time (no margin, no uncertainty buffer); the paper reports its
contracted prices at 2.18 times the real cost.
"""

from __future__ import annotations

import importlib
import inspect
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from statistics import NormalDist
from typing import Any, Protocol, runtime_checkable

UINT64_MAX = 2**64 - 1
SECONDS_PER_YEAR = 365.25 * 86_400.0


@dataclass(frozen=True)
class CostParams:
    """One robot's cost parameters (defaults: a TurtleBot3-Burger-like rover).

    energy_j_per_m: E_d, energy per metre driven (J/m). ~8 W average draw at 0.2 m/s.
    fee_microalgo_per_j: F_E, the price of a joule of the robot's energy (microalgo/J).
    lifespan_s: L, the robot's expected lifespan (s). The paper: the third quartile of past lunar
        missions approaches two years.
    speed_m_per_s: V, the robot's planning speed (m/s). TurtleBot3 Burger: 0.22 m/s top speed.
    task_time_s: t_task, extra time standing still per job (s); 0 for mapping (always moving).
    odometry_noise_m_per_sqrt_m: k, random-walk odometry noise (m per sqrt(m) driven).
    odometry_drift_fraction: alpha, systematic odometry error as a fraction of the distance.
    confidence: c, the probability that the budgeted distance covers the real one (0.5 <= c < 1).
    margin: profit mark-up as a fraction of the cost: bid = C * (1 + margin).
    extra: free parameters for a plug-in cost function (the `[cost.extra]` table).
    """

    energy_j_per_m: float = 40.0
    fee_microalgo_per_j: float = 100.0
    lifespan_s: float = 2.0 * SECONDS_PER_YEAR
    speed_m_per_s: float = 0.2
    task_time_s: float = 0.0
    odometry_noise_m_per_sqrt_m: float = 0.05
    odometry_drift_fraction: float = 0.02
    confidence: float = 0.95
    margin: float = 1.0
    extra: Mapping[str, float] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        for name, rule in _RULES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"cost parameter '{name}' must be a number (got {value!r})")
            if not math.isfinite(value) or not rule[0](value):
                raise ValueError(f"cost parameter '{name}' must be {rule[1]} (got {value!r})")
            object.__setattr__(self, name, float(value))
        if not isinstance(self.extra, Mapping):
            raise ValueError(f"cost parameter 'extra' must be a table (got {self.extra!r})")

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any]) -> CostParams:
        """Parameters from a config table; missing keys keep their defaults, unknown keys fail."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ValueError(
                f"unknown cost parameter '{unknown[0]}' (known: {', '.join(sorted(known))})"
            )
        return cls(**dict(table))


_RULES = {
    "energy_j_per_m": (lambda v: v > 0, "> 0"),
    "fee_microalgo_per_j": (lambda v: v > 0, "> 0"),
    "lifespan_s": (lambda v: v > 0, "> 0"),
    "speed_m_per_s": (lambda v: v > 0, "> 0"),
    "task_time_s": (lambda v: v >= 0, ">= 0"),
    "odometry_noise_m_per_sqrt_m": (lambda v: v >= 0, ">= 0"),
    "odometry_drift_fraction": (lambda v: v >= 0, ">= 0"),
    "confidence": (lambda v: 0.5 <= v < 1.0, "in [0.5, 1)"),
    "margin": (lambda v: v >= 0, ">= 0"),
}


@dataclass(frozen=True)
class CostBreakdown:
    """A priced job: the bid and the factors of eq. (1) that a report shows."""

    distance_m: float  # dD, planned
    energy_j: float  # E = dD * E_d
    time_s: float  # dt = dD / V + t_task
    lifespan_use: float  # L_U = dt / L + 1
    uncertainty: float  # P_u
    cost_microalgo: float  # C = E * F_E * L_U * P_u, before margin
    margin: float
    price_microalgo: int  # the bid: ceil(C * (1 + margin))


@dataclass(frozen=True)
class RealCost:
    """What a finished job cost the robot, from measured energy and time."""

    energy_j: float
    time_s: float
    lifespan_use: float
    cost_microalgo: int


@runtime_checkable
class CostFunction(Protocol):
    """A robot's pricing rule: parameters and planned distance in, priced job out."""

    def __call__(self, params: CostParams, distance_m: float) -> CostBreakdown: ...


def z_score(confidence: float) -> float:
    """The one-sided standard normal quantile z_c (0.95 -> 1.645)."""
    return NormalDist().inv_cdf(confidence)


def odometry_sigma_m(params: CostParams, distance_m: float) -> float:
    """Standard deviation of the distance error after driving `distance_m` (m)."""
    k, alpha = params.odometry_noise_m_per_sqrt_m, params.odometry_drift_fraction
    return math.sqrt(k * k * distance_m + (alpha * distance_m) ** 2)


def uncertainty_factor(params: CostParams, distance_m: float) -> float:
    """P_u = 1 + z_c * sigma(dD) / dD: the budgeted distance over the planned one."""
    _check_distance(distance_m)
    if distance_m == 0:
        return 1.0
    return 1.0 + z_score(params.confidence) * odometry_sigma_m(params, distance_m) / distance_m


def lifespan_use(params: CostParams, time_s: float) -> float:
    """L_U = dt / L + 1: straight-line depreciation of the robot over the job."""
    return time_s / params.lifespan_s + 1.0


def paper_cost(params: CostParams, distance_m: float) -> CostBreakdown:
    """The paper's cost function (eqs. 1-3) with this module's P_u, plus the margin."""
    _check_distance(distance_m)
    energy = distance_m * params.energy_j_per_m
    time_s = distance_m / params.speed_m_per_s + params.task_time_s
    l_u = lifespan_use(params, time_s)
    p_u = uncertainty_factor(params, distance_m)
    cost = energy * params.fee_microalgo_per_j * l_u * p_u
    return CostBreakdown(
        distance_m=float(distance_m),
        energy_j=energy,
        time_s=time_s,
        lifespan_use=l_u,
        uncertainty=p_u,
        cost_microalgo=cost,
        margin=params.margin,
        price_microalgo=to_microalgo(cost * (1.0 + params.margin)),
    )


def real_cost(params: CostParams, energy_j: float, time_s: float) -> RealCost:
    """The cost of a done job: measured energy * F_E * (1 + measured time / L), rounded."""
    for name, value in (("energy_j", energy_j), ("time_s", time_s)):
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"measured {name} must be a finite number >= 0 (got {value!r})")
    l_u = lifespan_use(params, time_s)
    cost = energy_j * params.fee_microalgo_per_j * l_u
    return RealCost(energy_j, time_s, l_u, round(cost))


def price_to_real_cost_ratio(price_microalgo: int, real: RealCost) -> float:
    """Contracted price over real cost (the paper measured 2.18); inf if the job cost nothing."""
    return math.inf if real.cost_microalgo == 0 else price_microalgo / real.cost_microalgo


def to_microalgo(amount: float) -> int:
    """Round a price up to whole microalgos (ignoring float noise below 1e-6 microalgo)."""
    value = math.ceil(round(amount, 6))
    if value > UINT64_MAX:
        raise ValueError(f"price {amount:.6g} microalgo does not fit in a uint64")
    return value


def format_algo(microalgo: int | float) -> str:
    """1234567 -> '1.234567 ALGO', for reports and reasons."""
    return f"{microalgo / 1e6:.6f} ALGO"


def short_algo(microalgo: int | float) -> str:
    """1000000 -> '1 ALGO', 250000 -> '0.25 ALGO': an amount in a sentence."""
    return f"{microalgo / 1e6:.6f}".rstrip("0").rstrip(".") + " ALGO"


def _check_distance(distance_m: float) -> None:
    if isinstance(distance_m, bool) or not math.isfinite(distance_m) or distance_m < 0:
        raise ValueError(f"distance must be a finite number of metres >= 0 (got {distance_m!r})")


# --- plug-in cost functions and config --------------------------------------------------------

DEFAULT_COST_FUNCTION = "agents.cost:paper_cost"


def load_cost_function(path: str) -> CostFunction:
    """Import a cost function named "package.module:callable"; one clear ValueError if bad."""
    module_name, sep, attr = path.partition(":") if isinstance(path, str) else ("", "", "")
    if not sep or not module_name or not attr:
        raise ValueError(f"cost function {path!r} must look like 'package.module:callable'")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # any import-time failure is a config error for the user
        raise ValueError(f"cost function {path!r}: cannot import {module_name!r}: {exc}") from exc
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"cost function {path!r}: {module_name!r} has no {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"cost function {path!r} is not callable")
    try:
        inspect.signature(obj).bind(CostParams(), 0.0)
    except TypeError as exc:
        raise ValueError(f"cost function {path!r} must accept (params, distance_m): {exc}") from exc
    except ValueError:  # builtins without a signature: accept, checked at call time
        pass
    return obj


@dataclass(frozen=True)
class CostModel:
    """A robot's parameters with its (possibly plug-in) cost function."""

    params: CostParams = field(default_factory=CostParams)
    function: CostFunction = paper_cost
    function_path: str = DEFAULT_COST_FUNCTION

    @classmethod
    def from_config(cls, table: Mapping[str, Any]) -> CostModel:
        """From a `[cost]` table: parameters, optional `function = "pkg.mod:callable"`."""
        if not isinstance(table, Mapping):
            raise ValueError(f"the cost config must be a table (got {table!r})")
        table = dict(table)
        path = table.pop("function", DEFAULT_COST_FUNCTION)
        return cls(CostParams.from_mapping(table), load_cost_function(path), path)

    def price(self, distance_m: float) -> CostBreakdown:
        """The bid for a job of `distance_m` planned metres."""
        result = self.function(self.params, distance_m)
        if not isinstance(result, CostBreakdown):
            raise ValueError(
                f"cost function {self.function_path!r} returned {type(result).__name__}, "
                "expected agents.cost.CostBreakdown"
            )
        if not 0 <= result.price_microalgo <= UINT64_MAX:
            raise ValueError(
                f"cost function {self.function_path!r} priced a job at "
                f"{result.price_microalgo} microalgo, outside 0..2^64-1"
            )
        return result

    def real_cost(self, energy_j: float, time_s: float) -> RealCost:
        return real_cost(self.params, energy_j, time_s)


def load_cost_model(path: str | Path, table: str = "cost") -> CostModel:
    """Read a robot's cost model from the `[table]` of a TOML file."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise ValueError(f"cannot read cost config {path}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"cost config {path} is not valid TOML: {exc}") from exc
    return CostModel.from_config(data.get(table, {}))
