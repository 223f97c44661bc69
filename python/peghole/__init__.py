"""peghole for Python: force-feedback peg-in-hole insertion for Universal Robots arms.

Units are SI (m, s, N, N·m, rad, kg) and frames are those of peghole's docs/ARCHITECTURE.md:
{B} robot base, {W} flange, {S} sensor, {T} tool frame at the peg tip (z along the peg into the
hole), {H} hole entry frame (z along the bore into the hole).

- :func:`calibrate`, :class:`Calibration`: the wrist-sensor calibration on numpy arrays, the
  same fit and the same report as ``peghole calibrate --json``.
- :func:`stability`: ``peghole stability --json``.
- :func:`read_log`: a run log's cycles as arrays (a killed run's complete chunks too).
- :class:`Scenario`, :func:`insert_sim`, :func:`sweep`: the simulated task and its sweep,
  returning the CLI's JSON as dicts.
- :class:`Emulator`: the UR controller and wrist sensor on loopback, in-process.
- ``import peghole`` registers the Gymnasium environment ``peghole/Insert-v0`` (see
  :mod:`peghole.gym`).
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Optional, Sequence, Tuple

from . import _peghole
from ._arrays import finite, rows
from ._peghole import PegholeError, __version__

__all__ = [
    "Calibration",
    "CalibrationReport",
    "Emulator",
    "PegholeError",
    "Scenario",
    "__version__",
    "calibrate",
    "insert_sim",
    "read_log",
    "stability",
    "sweep",
]


class Calibration:
    """A wrist-sensor calibration: biases ``F0, M0`` in {S}, tool weight ``G`` (N) and centre of
    mass ``p`` in {S} (m), the mounting rotation ``R_SW`` and the gravity direction in {B}.

    Load the file ``peghole calibrate -o cal.json`` wrote with :meth:`load`.
    """

    __slots__ = ("_core",)

    def __init__(self, core: "_peghole.Calibration") -> None:
        self._core = core

    @classmethod
    def load(cls, path: "os.PathLike[str] | str") -> "Calibration":
        """Reads a calibration file (``peghole calibrate -o``). ``OSError`` if unreadable,
        ``ValueError`` if it is not a valid calibration."""
        return cls(_peghole.Calibration.load(os.fspath(path)))

    @classmethod
    def from_dict(cls, value: Dict[str, Any]) -> "Calibration":
        """A calibration from its dict (a calibration's, or a report's ``as_dict()``)."""
        return cls(_peghole.Calibration.from_json(json.dumps(value)))

    def compensate(self, poses: Any, wrenches: Any) -> Any:
        """External wrenches on the tool, ``(N, 6)`` ``[fx, fy, fz, tx, ty, tz]`` in {S} about
        its origin (N, N·m), from flange poses ``(N, 6)`` ``[x, y, z, rx, ry, rz]`` in {B} (m,
        UR rotation vector in rad) and raw readings ``(N, 6)`` in {S}: ``F − F0 − g_S``,
        ``M − M0 − p × g_S`` (paper eqs. 20–21). ``ValueError`` for a wrong shape, dtype or a
        non-finite value."""
        p = rows(poses, "poses", 6)
        w = rows(wrenches, "wrenches", 6)
        if p.shape[0] != w.shape[0]:
            raise ValueError(
                f"poses and wrenches must have the same number of rows N, got {p.shape[0]} and {w.shape[0]}"
            )
        return self._core.compensate(p, w)

    @property
    def mass_kg(self) -> float:
        """Tool mass, kg."""
        return self._core.mass_kg

    @property
    def mounting_angle_rad(self) -> float:
        """Rotation θ of the sensor about the flange z axis, rad (paper eq. 9)."""
        return self._core.mounting_angle_rad

    def as_dict(self) -> Dict[str, Any]:
        """The calibration as the JSON object peghole writes."""
        return json.loads(self._core.to_json())

    def save(self, path: "os.PathLike[str] | str") -> None:
        """Writes the calibration as JSON (readable by ``peghole insert --calibration``)."""
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.as_dict(), f, indent=2)
            f.write("\n")


class CalibrationReport:
    """The fit's report: ``as_dict()`` is ``peghole calibrate --json`` for the same rows."""

    __slots__ = ("_dict",)

    def __init__(self, value: Dict[str, Any]) -> None:
        self._dict = value

    def as_dict(self) -> Dict[str, Any]:
        """The report as a dict (a fresh copy)."""
        return json.loads(json.dumps(self._dict))

    @property
    def calibration(self) -> Calibration:
        """The fitted calibration (the report's calibration fields)."""
        return Calibration.from_dict(self._dict)

    def __getitem__(self, key: str) -> Any:
        return self._dict[key]

    def __repr__(self) -> str:
        d = self._dict
        return (
            f"CalibrationReport(residual_rms_force_n={d.get('residual_rms_force_n')!r}, "
            f"samples_used={d.get('samples_used')!r}, outliers={d.get('outliers')!r})"
        )


def calibrate(poses: Any, wrenches: Any, model: str = "auto", robust: bool = True) -> CalibrationReport:
    """Fits the sensor calibration from static samples.

    ``poses``: ``(N, 6)`` flange poses ``[x, y, z, rx, ry, rz]`` in {B} as UR reports them (m,
    rotation vector in rad; only the rotation enters the fit). ``wrenches``: ``(N, 6)`` raw
    readings ``[fx, fy, fz, tx, ty, tz]`` in {S} (N, N·m). ``model``: ``"auto"`` (the paper's
    model unless an F-test needs the full one), ``"paper"`` or ``"full"``. ``robust``: detect,
    report and exclude samples taken while something touched the tool.

    The same fit as ``peghole calibrate --samples FILE --model MODEL [--no-robust] --json``:
    the report's :meth:`CalibrationReport.as_dict` equals that JSON. Raises ``ValueError`` for
    bad arrays or arguments and :class:`PegholeError` when the fit refuses (too few or
    degenerate poses). Runs without the GIL.
    """
    p = rows(poses, "poses", 6)
    w = rows(wrenches, "wrenches", 6)
    if p.shape[0] != w.shape[0]:
        raise ValueError(
            f"poses and wrenches must have the same number of rows N, got {p.shape[0]} and {w.shape[0]}"
        )
    if not isinstance(model, str):
        raise ValueError(f"model must be \"auto\", \"paper\" or \"full\", got {model!r}")
    return CalibrationReport(json.loads(_peghole.calibrate_json(p, w, model, bool(robust))))


def stability(
    m: float = 1.0,
    b: float = 160.0,
    k_env: float = 2e4,
    t_r: float = 0.03,
    t_d: float = 0.008,
    t_f: float = 0.01,
    model: str = "spring",
) -> Dict[str, Any]:
    """The closed-loop stability of one admittance axis, as ``peghole stability --json``.

    ``m`` admittance mass (kg), ``b`` damping (N·s/m), ``k_env`` environment stiffness (N/m;
    N·s/m in the ``"paper"`` model), ``t_r`` the robot's velocity-loop time constant (s),
    ``t_d`` its delay (s), ``t_f`` the force filter's time constant (s). The defaults are the
    CLI's. ``ValueError`` for a parameter outside its range.
    """
    args = [finite(v, n) for v, n in ((m, "m"), (b, "b"), (k_env, "k_env"), (t_r, "t_r"), (t_d, "t_d"), (t_f, "t_f"))]
    return json.loads(_peghole.stability_json(*args, str(model)))


def read_log(path: "os.PathLike[str] | str") -> Dict[str, Any]:
    """A run log's control cycles as numpy arrays, one row per cycle.

    Keys: ``cycle`` (uint64), ``time_s`` (s since the run's start), ``phase`` (uint8, an index
    into ``phase_names``), ``wrench_raw_in_sensor`` and ``wrench_ext_in_sensor`` (N×6, {S}, N
    and N·m), ``wrench_filtered`` (N×6, the controller's input in the control frame),
    ``twist_cmd_in_base`` (N×6, m/s and rad/s in {B}), ``base_from_flange`` (N×7, ``[x, y, z,
    qx, qy, qz, qw]``), ``depth_m`` (N), plus ``phase_names`` and ``truncated`` (``True`` for a
    killed run's file, read up to its last complete chunk). ``OSError`` for a missing file,
    :class:`PegholeError` for an unreadable one.
    """
    return _peghole.read_log(os.fspath(path))


class Scenario:
    """A scenario file: ``[cell]``, ``[sim]``, ``[controller]`` and ``[task]`` (every physical
    quantity a key, SI units; ``peghole insert --print-scenario`` shows them all).

    Keys are dotted paths: ``s["sim.contact.friction"] = 0.3``. Setting a key checks the whole
    scenario again (``ValueError`` for a bad value, ``KeyError`` for an unknown key).
    """

    __slots__ = ("_core",)

    def __init__(self, core: Optional["_peghole.Scenario"] = None) -> None:
        self._core = core if core is not None else _peghole.Scenario.default()

    @classmethod
    def default(cls) -> "Scenario":
        """The built-in scenario."""
        return cls(_peghole.Scenario.default())

    @classmethod
    def load(cls, path: "os.PathLike[str] | str") -> "Scenario":
        """Reads a scenario TOML file (unknown keys are errors)."""
        return cls(_peghole.Scenario.load(os.fspath(path)))

    @classmethod
    def from_toml(cls, text: str) -> "Scenario":
        """Parses scenario TOML text."""
        return cls(_peghole.Scenario.from_toml(text))

    def to_toml(self) -> str:
        """The scenario as TOML text."""
        return self._core.to_toml()

    def save(self, path: "os.PathLike[str] | str") -> None:
        """Writes the scenario as TOML."""
        self._core.save(os.fspath(path))

    def get(self, key: str) -> Any:
        """The value at a dotted key (``"sim.geometry.hole_diameter_m"``)."""
        return json.loads(self._core.get_json(key))

    def set(self, key: str, value: Any) -> None:
        """Sets the value at a dotted key; the value must have the key's type."""
        self._core.set_json(key, json.dumps(value, allow_nan=False))

    def __getitem__(self, key: str) -> Any:
        return self.get(key)

    def __setitem__(self, key: str, value: Any) -> None:
        self.set(key, value)

    def copy(self) -> "Scenario":
        """An independent copy."""
        return Scenario.from_toml(self.to_toml())

    def __repr__(self) -> str:
        return "Scenario(<%d lines of TOML>)" % self.to_toml().count("\n")


def insert_sim(
    scenario: Optional[Scenario] = None,
    seed: int = 0,
    calibration: Optional[Calibration] = None,
) -> Dict[str, Any]:
    """One simulated insertion: the summary ``peghole insert --sim --seed SEED --json --no-log``
    prints (``outcome`` is one of ``inserted``, ``hole_not_found``, ``jammed``, ``wedged``,
    ``over_force_abort``, ``fault``). Without ``calibration`` the simulated sensor is calibrated
    first, as the CLI does; with one, ``calibration.source`` is ``"python"``. Runs without the GIL.
    """
    scenario = scenario if scenario is not None else Scenario.default()
    core = calibration._core if calibration is not None else None
    return json.loads(_peghole.insert_sim_json(scenario._core, _seed(seed), core))


def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64:
        raise ValueError(f"seed must be an integer in 0..2**64, got {seed!r}")
    return seed


def sweep(
    n: int = 50,
    seed: int = 0,
    scenario: Optional[Scenario] = None,
    lateral_max_mm: float = 0.6,
    tilt_max_deg: float = 3.0,
    friction_min: float = 0.2,
    friction_max: float = 0.5,
    stiffness_min_n_per_m: Optional[float] = None,
    stiffness_max_n_per_m: Optional[float] = None,
    clearance_min_um: Optional[float] = None,
    clearance_max_um: Optional[float] = None,
    tool_mass_min_kg: Optional[float] = None,
    tool_mass_max_kg: Optional[float] = None,
) -> Dict[str, Any]:
    """Monte Carlo over the initial lateral and tilt errors and friction, as ``peghole sweep
    --sim --json``: run ``i`` draws from seed ``seed + i``, runs go over every core, and the
    summary has the CLI's fields and numbers (``wall_time_s`` and the runs' ``wall_time_s``
    are this run's). Runs without the GIL.

    The arguments are the CLI's flags: ``lateral_max_mm`` (mm, uniform over the disc),
    ``tilt_max_deg`` (degrees), ``friction_min``/``friction_max`` (uniform), and, both or
    neither of each pair:

    - ``stiffness_min_n_per_m``/``stiffness_max_n_per_m`` (``--stiffness-min/--stiffness-max``,
      N/m, each in (0, 1e9]): each run draws the simulated wrist's linear stiffness
      log-uniformly between them (its angular stiffness scaled by the same factor, its damping
      kept); the summary reports success per half-decade;
    - ``clearance_min_um``/``clearance_max_um`` (``--clearance-min-um/--clearance-max-um``,
      diametral clearance in µm, each in (0, 10000]): each run's hole diameter is the peg's
      plus a clearance drawn uniformly between them; the summary reports success per band;
    - ``tool_mass_min_kg``/``tool_mass_max_kg`` (``--tool-mass-min-kg/--tool-mass-max-kg``,
      kg, each in (0, 50]): each run draws the tool's mass uniformly between them (its centre
      of mass kept, its inertia scaled) and runs its own simulated calibration of that tool.

    A bad range raises ``ValueError`` naming the argument (the checks are the CLI's)."""
    from . import _sweep

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    scenario = scenario if scenario is not None else Scenario.default()
    return _sweep.sweep(
        scenario,
        n,
        _seed(seed),
        lateral_max_mm,
        tilt_max_deg,
        friction_min,
        friction_max,
        stiffness_min_n_per_m=stiffness_min_n_per_m,
        stiffness_max_n_per_m=stiffness_max_n_per_m,
        clearance_min_um=clearance_min_um,
        clearance_max_um=clearance_max_um,
        tool_mass_min_kg=tool_mass_min_kg,
        tool_mass_max_kg=tool_mass_max_kg,
    )


from ._emulator import Emulator  # noqa: E402
from . import gym as _gym  # noqa: E402,F401  (registers peghole/Insert-v0)
