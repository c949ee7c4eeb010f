"""Mean radii of bodies a grid may be laid on (IAU/IERS mean radii, metres)."""

from __future__ import annotations

BODIES: dict[str, float] = {
    "moon": 1_737_400.0,
    "earth": 6_371_008.8,
    "mars": 3_389_500.0,
    "mercury": 2_439_400.0,
    "venus": 6_051_800.0,
    "ceres": 469_700.0,
    "europa": 1_560_800.0,
    "titan": 2_574_730.0,
}


def body_radius_m(name: str) -> float:
    """Radius of a named body; raises KeyError naming the known bodies."""
    try:
        return BODIES[name.lower()]
    except KeyError:
        known = ", ".join(sorted(BODIES))
        raise KeyError(f"unknown body {name!r}; known: {known}") from None
