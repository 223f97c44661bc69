"""``peghole.sweep``: the sweep and its summary are computed in Rust by the code ``peghole sweep
--sim --json`` runs (peghole-scenario's ``sweep_run`` and ``SweepSummary``), so the fields and the
numbers are the CLI's to the bit."""

from __future__ import annotations

import json
from typing import Any, Dict


def sweep(scenario: Any, n: int, seed: int, lateral_max_mm: float, tilt_max_deg: float, friction_min: float, friction_max: float) -> Dict[str, Any]:
    """Runs the sweep (Rust, every core, no GIL) and returns ``peghole sweep --sim --json``."""
    from . import _peghole

    text = _peghole.sweep_json(
        scenario._core, n, seed, float(lateral_max_mm), float(tilt_max_deg), float(friction_min), float(friction_max)
    )
    result: Dict[str, Any] = json.loads(text)
    return result
