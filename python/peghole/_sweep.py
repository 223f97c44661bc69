"""The sweep's summary from its runs, with the formulas of ``peghole sweep`` (success rate,
peak-force quantiles, search times, success by band of each drawn variable), computed in index
order with plain sequential sums so the numbers equal the CLI's to the bit."""

from __future__ import annotations

import json
import math
import time
from typing import Any, Callable, Dict, List


def _mean(values: List[float]) -> float:
    total = 0.0
    for v in values:  # sequential, as Rust's Iterator::sum (not math.fsum, not 3.12's sum)
        total += v
    return total / len(values)


def _round_half_away(x: float) -> int:
    return int(math.floor(x + 0.5))


def summarize(runs: List[Dict[str, Any]], seed: int, geometry: Dict[str, float]) -> Dict[str, Any]:
    """The summary fields of ``peghole sweep --sim --json`` (all but wall time and threads)."""
    successes = sum(1 for r in runs if r["success"])
    peaks = sorted(r["max_force_n"] for r in runs)

    def quantile(q: float) -> float:
        return peaks[_round_half_away((len(peaks) - 1) * q)]

    searched = [r for r in runs if r["search_time_s"] > 0.0]
    search_total = 0.0
    for r in searched:
        search_total += r["search_time_s"]
    hole_d, peg_d = geometry["hole_diameter_m"], geometry["peg_diameter_m"]
    half_clearance = 0.5 * (hole_d - peg_d)
    chamfer_limit = half_clearance + geometry["chamfer_m"]
    c = (hole_d - peg_d) / hole_d
    bands: List[Dict[str, Any]] = []

    def band(variable: str, text: str, pick: Callable[[Dict[str, Any]], bool]) -> None:
        members = [r for r in runs if pick(r)]
        ok = sum(1 for r in members if r["success"])
        bands.append(
            {
                "variable": variable,
                "range": text,
                "runs": len(members),
                "successes": ok,
                # The CLI's NaN for an empty band is JSON null.
                "success_rate": ok / len(members) if members else None,
            }
        )

    mm = 1e3
    band("lateral", f"< {half_clearance * mm:.3f} mm (inside the clearance)", lambda r: r["lateral_error_m"] < half_clearance)
    band(
        "lateral",
        f"{half_clearance * mm:.3f}–{chamfer_limit * mm:.3f} mm (on the chamfer)",
        lambda r: half_clearance <= r["lateral_error_m"] < chamfer_limit,
    )
    band("lateral", f"≥ {chamfer_limit * mm:.3f} mm (beyond the chamfer)", lambda r: r["lateral_error_m"] >= chamfer_limit)
    band("tilt", "< c/μ (wedging-free)", lambda r: math.radians(r["tilt_deg"]) < c / max(r["friction"], 1e-9))
    band("tilt", "≥ c/μ", lambda r: math.radians(r["tilt_deg"]) >= c / max(r["friction"], 1e-9))
    band("friction", "< 0.3", lambda r: r["friction"] < 0.3)
    band("friction", "0.3–0.4", lambda r: 0.3 <= r["friction"] < 0.4)
    band("friction", "≥ 0.4", lambda r: r["friction"] >= 0.4)
    return {
        "n": len(runs),
        "seed": seed,
        "successes": successes,
        "success_rate": successes / len(runs),
        "peak_force": {"mean_n": _mean(peaks), "p50_n": quantile(0.5), "p95_n": quantile(0.95), "max_n": peaks[-1]},
        "search": {
            "runs": len(searched),
            "inserted": sum(1 for r in searched if r["success"]),
            "mean_s": search_total / len(searched) if searched else 0.0,
            "max_s": max([r["search_time_s"] for r in searched], default=0.0),
        },
        "bands": bands,
    }


def sweep(scenario: Any, n: int, seed: int, lateral_max_mm: float, tilt_max_deg: float, friction_min: float, friction_max: float) -> Dict[str, Any]:
    """Runs the sweep (Rust, every core, no GIL) and summarizes it as the CLI does."""
    from . import _peghole

    started = time.perf_counter()
    text, threads = _peghole.sweep_runs_json(
        scenario._core, n, seed, float(lateral_max_mm), float(tilt_max_deg), float(friction_min), float(friction_max)
    )
    wall_time_s = time.perf_counter() - started
    runs = json.loads(text)
    geometry = {k: scenario.get(f"sim.geometry.{k}") for k in ("hole_diameter_m", "peg_diameter_m", "chamfer_m")}
    out = summarize(runs, seed, geometry)
    out.update({"wall_time_s": wall_time_s, "threads": threads, "merged_files": None, "runs": runs})
    return out
