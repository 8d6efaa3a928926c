"""Reading numbers out of a parsed TOML table, with errors that name the key."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from planner.errors import ScenarioError


def toml_number(
    data: Mapping[str, Any], key: str, name: str, positive: bool = False, unit: str = ""
) -> float:
    """`data[key]` as a finite float; `name` is the full key path used in the error."""
    if key not in data:
        raise ScenarioError(name, "is missing")
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(name, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(name, f"must be > 0{unit}, got {value}")
    return float(value)
