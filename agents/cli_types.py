"""Argument types shared by the command-line tools (argparse `type=` callables)."""

from __future__ import annotations

import argparse


def latlon(text: str) -> tuple[float, float]:
    """LAT,LON in degrees."""
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 360):
        raise argparse.ArgumentTypeError(f"latitude/longitude out of range: {text!r}")
    return lat, lon
