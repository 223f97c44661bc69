"""The numpy calibration against the CLI's, on the same rows."""

from __future__ import annotations

import json

import numpy as np
import pytest

import peghole
from conftest import DATA, cli_json

SAMPLES = DATA / "ftcal-axia80" / "samples-100.csv"


def load_rows(path):
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    return table[:, :6], table[:, 6:]


@pytest.mark.parametrize("model,robust", [("auto", True), ("paper", True), ("full", False)])
def test_report_equals_the_cli_json(cli, model, robust):
    poses, wrenches = load_rows(SAMPLES)
    report = peghole.calibrate(poses, wrenches, model=model, robust=robust)
    args = ["calibrate", "--samples", str(SAMPLES), "--model", model, "--json"]
    if not robust:
        args.append("--no-robust")
    assert report.as_dict() == cli_json(cli, *args)


def test_load_reads_the_cli_output_and_compensates_n_rows(cli, tmp_path):
    poses, wrenches = load_rows(SAMPLES)
    out = tmp_path / "cal.json"
    cli("calibrate", "--samples", str(SAMPLES), "-o", str(out))
    cal = peghole.Calibration.load(out)
    fitted = peghole.calibrate(poses, wrenches).calibration
    assert cal.as_dict() == fitted.as_dict()
    compensated = cal.compensate(poses, wrenches)
    assert compensated.shape == (100, 6) and compensated.dtype == np.float64
    # Row by row gives the same numbers as the batch.
    for i in (0, 37, 99):
        assert np.array_equal(cal.compensate(poses[i], wrenches[i])[0], compensated[i])
    # A static tool compensated by its own fit reads near zero: the residual RMS the report gives.
    report = peghole.calibrate(poses, wrenches).as_dict()
    inliers = np.setdiff1d(np.arange(100), report.get("outliers", []))
    rms = np.sqrt(np.mean(np.sum(compensated[inliers, :3] ** 2, axis=1)))
    assert rms == pytest.approx(report["residual_rms_force_n"], rel=1e-9)


@pytest.mark.parametrize(
    "poses,wrenches,name,expect",
    [
        (np.zeros((5, 5)), np.zeros((5, 6)), "poses", "(N, 6)"),
        (np.zeros((5, 6)), np.zeros((4, 6)), "same number of rows", "4"),
        (np.zeros((5, 6)), np.zeros(6 * 5), "wrenches", "(N, 6)"),
        (np.full((5, 6), "x"), np.zeros((5, 6)), "poses", "dtype"),
        (np.zeros((5, 6)), np.zeros((5, 6), dtype=complex), "wrenches", "dtype"),
    ],
)
def test_bad_arrays_raise_value_error_naming_the_argument(poses, wrenches, name, expect):
    with pytest.raises(ValueError) as info:
        peghole.calibrate(poses, wrenches)
    assert name in str(info.value) and expect in str(info.value)


def test_nan_names_the_argument_and_the_cell():
    poses, wrenches = load_rows(SAMPLES)
    wrenches = wrenches.copy()
    wrenches[3, 2] = np.nan
    with pytest.raises(ValueError, match=r"wrenches must be finite: row 3, column 2"):
        peghole.calibrate(poses, wrenches)
    cal = peghole.calibrate(*load_rows(SAMPLES)).calibration
    with pytest.raises(ValueError, match="poses"):
        cal.compensate(np.full((2, 6), np.inf), np.zeros((2, 6)))


def test_a_refused_fit_is_a_peghole_error_not_an_abort():
    poses, wrenches = load_rows(SAMPLES)
    with pytest.raises(peghole.PegholeError, match="calibration failed"):
        peghole.calibrate(np.repeat(poses[:1], 10, axis=0), np.repeat(wrenches[:1], 10, axis=0))
    with pytest.raises(ValueError, match="model"):
        peghole.calibrate(poses, wrenches, model="best")


def test_calibration_files_that_are_not_calibrations(tmp_path):
    with pytest.raises(OSError, match="missing.json"):
        peghole.Calibration.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"hello": 1}))
    with pytest.raises(ValueError, match="invalid calibration"):
        peghole.Calibration.load(bad)


def test_stability_equals_the_cli_json(cli):
    assert peghole.stability() == cli_json(cli, "stability", "--json")
    args = dict(m=2.0, b=90.0, k_env=5e4, t_r=0.02, t_d=0.004, t_f=0.005, model="paper")
    flags = ["--m", "2", "--b", "90", "--k-env", "5e4", "--t-r", "0.02", "--t-d", "0.004", "--t-f", "0.005", "--model", "paper"]
    assert peghole.stability(**args) == cli_json(cli, "stability", *flags, "--json")
    with pytest.raises(ValueError, match="b"):
        peghole.stability(b=float("nan"))
    with pytest.raises(ValueError):
        peghole.stability(model="cubic")
