"""Scenarios, the simulated insertion, the sweep and the run log, against the CLI."""

from __future__ import annotations

import numpy as np
import pytest

import peghole
from conftest import cli_json

# Machine-dependent fields: how long this run took here.
WALL = {"wall_time_s", "realtime_factor"}


def strip(d, keys):
    return {k: v for k, v in d.items() if k not in keys}


def test_scenario_get_set_save_load(tmp_path):
    s = peghole.Scenario.default()
    assert s["sim.contact.friction"] == pytest.approx(s.get("sim.contact.friction"))
    s["sim.contact.friction"] = 0.25
    assert s["sim.contact.friction"] == 0.25
    s.set("sim.initial.lateral_error_in_base_m", [0.0002, -0.0001])
    path = tmp_path / "cell.toml"
    s.save(path)
    again = peghole.Scenario.load(path)
    assert again.to_toml() == s.to_toml()
    assert again["sim.initial.lateral_error_in_base_m"] == [0.0002, -0.0001]
    with pytest.raises(KeyError, match="sim.contact.frictio"):
        s["sim.contact.frictio"] = 0.3
    with pytest.raises(ValueError, match="sim.contact.friction"):
        s["sim.contact.friction"] = "high"
    with pytest.raises(OSError, match="nope.toml"):
        peghole.Scenario.load(tmp_path / "nope.toml")


def test_scenario_matches_the_cli_print(cli):
    assert peghole.Scenario.default().to_toml() == cli("insert", "--sim", "--print-scenario").stdout


def test_insert_sim_equals_the_cli_json(cli):
    ours = peghole.insert_sim(seed=3)
    theirs = cli_json(cli, "insert", "--sim", "--seed", "3", "--no-log", "--json")
    assert ours["outcome"] in {"inserted", "hole_not_found", "jammed", "wedged", "over_force_abort", "fault"}
    assert strip(ours, WALL) == strip(theirs, WALL)


def test_insert_sim_with_a_changed_scenario(cli, tmp_path):
    s = peghole.Scenario.default()
    s["sim.initial.lateral_error_in_base_m"] = [0.0004, 0.0]
    path = tmp_path / "s.toml"
    s.save(path)
    ours = peghole.insert_sim(s, seed=1)
    theirs = cli_json(cli, "insert", "--sim", "--scenario", str(path), "--seed", "1", "--no-log", "--json")
    assert strip(ours, WALL) == strip(theirs, WALL)


def test_sweep_equals_the_cli_json(cli):
    ours = peghole.sweep(n=4, seed=11)
    theirs = cli_json(cli, "sweep", "--sim", "--n", "4", "--seed", "11", "--json")
    drop = {"wall_time_s", "threads", "runs"}
    assert strip(ours, drop) == strip(theirs, drop)
    assert [strip(r, {"wall_time_s"}) for r in ours["runs"]] == [strip(r, {"wall_time_s"}) for r in theirs["runs"]]
    with pytest.raises(ValueError, match="friction_min"):
        peghole.sweep(n=2, friction_min=0.6, friction_max=0.5)


def test_sweep_with_stiffness_and_clearance_ranges_equals_the_cli_json(cli):
    ours = peghole.sweep(
        n=3,
        seed=5,
        stiffness_min_n_per_m=5e3,
        stiffness_max_n_per_m=2e5,
        clearance_min_um=20.0,
        clearance_max_um=200.0,
    )
    theirs = cli_json(
        cli,
        "sweep", "--sim", "--n", "3", "--seed", "5", "--json",
        "--stiffness-min", "5e3", "--stiffness-max", "2e5",
        "--clearance-min-um", "20", "--clearance-max-um", "200",
    )
    drop = {"wall_time_s", "threads", "runs"}
    assert strip(ours, drop) == strip(theirs, drop)
    assert [strip(r, {"wall_time_s"}) for r in ours["runs"]] == [strip(r, {"wall_time_s"}) for r in theirs["runs"]]
    assert all(5e3 <= r["wrist_stiffness_n_per_m"] <= 2e5 for r in ours["runs"])
    assert all(20e-6 <= r["clearance_m"] <= 200e-6 for r in ours["runs"])


def test_sweep_with_a_tool_mass_range_equals_the_cli_json(cli):
    ours = peghole.sweep(n=2, seed=8, tool_mass_min_kg=0.5, tool_mass_max_kg=3.0)
    theirs = cli_json(
        cli,
        "sweep", "--sim", "--n", "2", "--seed", "8", "--json",
        "--tool-mass-min-kg", "0.5", "--tool-mass-max-kg", "3",
    )
    drop = {"wall_time_s", "threads", "runs"}
    assert strip(ours, drop) == strip(theirs, drop)
    assert [strip(r, {"wall_time_s"}) for r in ours["runs"]] == [strip(r, {"wall_time_s"}) for r in theirs["runs"]]
    assert all(0.5 <= r["tool_mass_kg"] <= 3.0 for r in ours["runs"])


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"stiffness_min_n_per_m": 0.0, "stiffness_max_n_per_m": 1e4}, "stiffness_min_n_per_m"),
        ({"stiffness_min_n_per_m": 1e3, "stiffness_max_n_per_m": float("nan")}, "stiffness_max_n_per_m"),
        ({"stiffness_min_n_per_m": 2e5, "stiffness_max_n_per_m": 5e3}, "stiffness_min_n_per_m"),
        ({"stiffness_min_n_per_m": 5e3}, "stiffness_max_n_per_m"),
        ({"clearance_min_um": 200.0, "clearance_max_um": 20.0}, "clearance_max_um"),
        ({"clearance_min_um": -1.0, "clearance_max_um": 20.0}, "clearance_min_um"),
        ({"clearance_max_um": 2e4, "clearance_min_um": 20.0}, "clearance_max_um"),
        ({"clearance_max_um": 20.0}, "clearance_min_um"),
        ({"tilt_max_deg": float("inf")}, "tilt_max_deg"),
        ({"tool_mass_min_kg": 0.5, "tool_mass_max_kg": 60.0}, "tool_mass_max_kg"),
        ({"tool_mass_min_kg": 3.0, "tool_mass_max_kg": 0.5}, "tool_mass_min_kg"),
        ({"tool_mass_min_kg": 0.5}, "tool_mass_max_kg"),
    ],
)
def test_sweep_refuses_a_bad_range_naming_the_argument(kwargs, named):
    with pytest.raises(ValueError, match=named):
        peghole.sweep(n=1, **kwargs)


def test_read_log_gives_the_cycles_and_a_killed_logs_complete_chunks(cli, tmp_path):
    log = tmp_path / "run.mcap"
    summary = cli_json(cli, "insert", "--sim", "--seed", "0", "--log", str(log), "--json")
    cycles = peghole.read_log(log)
    n = summary["steps"]
    assert not cycles["truncated"]
    assert cycles["cycle"].shape == (n,) and cycles["cycle"].dtype == np.uint64
    assert np.array_equal(cycles["cycle"], np.arange(n))
    assert cycles["wrench_raw_in_sensor"].shape == (n, 6)
    assert cycles["base_from_flange"].shape == (n, 7)
    assert np.allclose(np.linalg.norm(cycles["base_from_flange"][:, 3:], axis=1), 1.0)
    assert cycles["phase_names"][0] == "approach"
    # Cut the file as a kill would: what is read is a prefix of the run, contiguous.
    data = log.read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    partial = peghole.read_log(cut)
    assert partial["truncated"]
    m = partial["cycle"].shape[0]
    assert 0 < m < n
    assert np.array_equal(partial["cycle"], np.arange(m))
    assert np.array_equal(partial["wrench_raw_in_sensor"], cycles["wrench_raw_in_sensor"][:m])
    with pytest.raises(OSError, match="absent.mcap"):
        peghole.read_log(tmp_path / "absent.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(peghole.PegholeError):
        peghole.read_log(junk)
