"""``peghole.sweep``: the sweep and its summary are computed in Rust by the code ``peghole sweep
--sim --json`` runs (peghole-scenario's ``sweep_run`` and ``SweepSummary``), so the fields and the
numbers are the CLI's to the bit."""

from __future__ import annotations

import json
from typing import Any, Dict, Optional, Tuple


def _range(lo: Optional[float], hi: Optional[float], lo_name: str, hi_name: str) -> Optional[Tuple[float, float]]:
    """Both bounds or neither, as the CLI's flags (each ``requires`` the other)."""
    if lo is None and hi is None:
        return None
    if lo is None or hi is None:
        given, missing = (lo_name, hi_name) if hi is None else (hi_name, lo_name)
        raise ValueError(f"{given} needs {missing} too (a range is both bounds or neither)")
    return float(lo), float(hi)


def sweep(
    scenario: Any,
    n: int,
    seed: int,
    lateral_max_mm: float,
    tilt_max_deg: float,
    friction_min: float,
    friction_max: float,
    stiffness_min_n_per_m: Optional[float] = None,
    stiffness_max_n_per_m: Optional[float] = None,
    clearance_min_um: Optional[float] = None,
    clearance_max_um: Optional[float] = None,
    tool_mass_min_kg: Optional[float] = None,
    tool_mass_max_kg: Optional[float] = None,
) -> Dict[str, Any]:
    """Runs the sweep (Rust, every core, no GIL) and returns ``peghole sweep --sim --json``. The
    ranges are checked in Rust by the CLI's own checks; ``ValueError`` names the argument."""
    from . import _peghole

    stiffness = _range(stiffness_min_n_per_m, stiffness_max_n_per_m, "stiffness_min_n_per_m", "stiffness_max_n_per_m")
    clearance = _range(clearance_min_um, clearance_max_um, "clearance_min_um", "clearance_max_um")
    tool_mass = _range(tool_mass_min_kg, tool_mass_max_kg, "tool_mass_min_kg", "tool_mass_max_kg")
    text = _peghole.sweep_json(
        scenario._core,
        n,
        seed,
        float(lateral_max_mm),
        float(tilt_max_deg),
        float(friction_min),
        float(friction_max),
        stiffness,
        clearance,
        tool_mass,
    )
    result: Dict[str, Any] = json.loads(text)
    return result
