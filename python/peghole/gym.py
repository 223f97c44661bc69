"""Gymnasium environments: ``peghole/Insert-v0`` and its vector form.

The cell is the simulated one of ``peghole insert --sim`` (rapier, a 0.1 mm-clearance bore, the
UR ``speedl`` plant, the wrist compliance and the F/T sensor with noise), its sensor calibrated
once when the environment is built, the task the CLI's: approach, orientation adjustment, hole
search and insertion under the paper's admittance law, one control cycle per simulator step.

**Decimation and ``dt``.** A control cycle is the scenario's ``sim.solver.dt_s`` (1 ms in the
built-in scenario; an e-Series controller's 500 Hz is 2 ms). One policy step runs
``decimation`` control cycles (default 20), so ``dt = decimation × sim.solver.dt_s`` of
simulated time per step (0.02 s, a 50 Hz policy, by default).

**Action** (``Box(-1, 1, (6,), float32)``): a residual twist of the peg tip in the tool frame
{T}, ``[vx, vy, vz, wx, wy, wz]``, scaled by 5 mm/s and 0.05 rad/s, *added* to the twist the
task commands (the paper's admittance law, or the approach speed before contact), held for the
step's control cycles. Why a residual and not the setpoint: an all-zero action is the CLI's own
insertion, which succeeds on most of the sweep's range, so a policy starts from a working
controller and learns corrections (search, tilt recovery) instead of having to learn the
force regulation that keeps a 0.1 mm fit from wedging; the bounded scale keeps one step from
ramming the part. Actions outside [-1, 1] are clipped.

**Observation** (``Box(-inf, inf, (18,), float32)``), from what a robot measures (the flange
pose and the compensated sensor reading) and the taught hole frame {H}, not the simulator's
truth:

- ``[0:3]`` force, ``[3:6]`` torque: the environment's wrench on the tool (compensated, moved to
  the tip, low-passed with the task's ``detect_filter_s``), in {T}, N and N·m;
- ``[6:9]`` the tip's position in {H}, m (x, y lateral error from the bore axis; z depth below
  the taught entry, negative above it);
- ``[9:12]`` the tip's tilt: the rotation vector (rad, in {H}) of the smallest rotation taking
  the peg axis onto the bore axis (z component 0);
- ``[12:15]`` the tip's linear velocity in {H}, m/s, and ``[15:18]`` its angular velocity in
  {H}, rad/s, over the last control cycle.

**Reward** per step: ``1000 × Δinserted_m`` (1 per mm of insertion progress) ``− 0.001 × |F|``
(the contact force at the tip, N), plus ``+10`` on the step the peg is inserted and ``−10`` on a
step that ends the task any other way.

**Termination**: the task ended (``terminated``), with ``info["outcome"]`` the CLI's outcome
name: ``inserted``, ``hole_not_found``, ``jammed``, ``wedged``, ``over_force_abort`` or
``fault`` (``None`` on other steps). **Truncation**: ``max_sim_time_s`` (default 20 s) of
simulated time without an end.

**Randomisation** at ``reset``: ``options`` (or the constructor's defaults) with
``lateral_max_mm`` (0.6; uniform over the disc), ``tilt_max_deg`` (3.0; about a random
horizontal axis), ``friction`` ((0.2, 0.5); uniform), ``stiffness_scale`` ((1.0, 1.0); a factor
on the wrist's translational and rotational stiffness, uniform). A cell is drawn from a 64-bit
cell seed exactly as ``peghole sweep`` draws its run with that seed (the wrist scale from a
stream of its own), and the same seed drives the sensor noise. ``InsertEnv.reset(seed=…)``
draws the cell seed from ``np_random``, so it is reproducible; the vector env's
``reset(seed=s)`` gives env ``i`` the cell seed ``s + i`` — with the sweep's ranges, the cells
of ``peghole sweep --seed s`` runs ``i``.

The vector env (``gymnasium.make_vec("peghole/Insert-v0", num_envs=N,
vectorization_mode="vector_entry_point")``) steps the N cells on Rust threads over every core
with the GIL released and returns batched arrays; it resets an env on the step after its
episode ended (Gymnasium's next-step autoreset), and ``info["outcome"]`` is an object array
with ``info["_outcome"]`` marking the envs whose episode ended.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _peghole
from ._arrays import finite, rows, vector

ENV_ID = "peghole/Insert-v0"
OBS_SIZE = 18
_OPTION_KEYS = ("lateral_max_mm", "tilt_max_deg", "friction", "stiffness_scale")


def _pair(value: Any, name: str) -> Tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (min, max) pair, got {value!r}") from None
    return finite(lo, f"{name}[0]"), finite(hi, f"{name}[1]")


def _ranges(defaults: Dict[str, Any], options: Optional[Dict[str, Any]]) -> Dict[str, Any]:
    merged = dict(defaults)
    for key, value in (options or {}).items():
        if key not in _OPTION_KEYS:
            raise ValueError(f"reset option {key!r} is unknown; known: {list(_OPTION_KEYS)}")
        merged[key] = value
    return {
        "lateral_max_mm": finite(merged["lateral_max_mm"], "lateral_max_mm"),
        "tilt_max_deg": finite(merged["tilt_max_deg"], "tilt_max_deg"),
        "friction": _pair(merged["friction"], "friction"),
        "stiffness_scale": _pair(merged["stiffness_scale"], "stiffness_scale"),
    }


def _spaces() -> Tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
    return obs, act


class InsertEnv(gymnasium.Env):
    """``peghole/Insert-v0``: one simulated peg-in-hole cell (see the module doc)."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        scenario: Optional[Any] = None,
        decimation: int = 20,
        max_sim_time_s: float = 20.0,
        lateral_max_mm: float = 0.6,
        tilt_max_deg: float = 3.0,
        friction: Tuple[float, float] = (0.2, 0.5),
        stiffness_scale: Tuple[float, float] = (1.0, 1.0),
        render_mode: Optional[str] = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (no rendering), got {render_mode!r}")
        core_scenario = getattr(scenario, "_core", None) if scenario is not None else None
        self._core = _peghole.EnvCore(core_scenario, int(decimation), float(max_sim_time_s))
        self._defaults = _ranges(
            {},
            {
                "lateral_max_mm": lateral_max_mm,
                "tilt_max_deg": tilt_max_deg,
                "friction": friction,
                "stiffness_scale": stiffness_scale,
            },
        )
        self.observation_space, self.action_space = _spaces()
        self.decimation = int(decimation)
        #: Simulated seconds per step: ``decimation × sim.solver.dt_s``.
        self.dt = self._core.dt
        self.render_mode = None

    def _info(self, outcome: Optional[str]) -> Dict[str, Any]:
        phase, inserted_m, sim_time_s, (lateral_m, tilt_rad, friction, scale) = self._core.status()
        return {
            "outcome": outcome,
            "phase": phase,
            "inserted_m": inserted_m,
            "sim_time_s": sim_time_s,
            "lateral_error_m": lateral_m,
            "tilt_rad": tilt_rad,
            "friction": friction,
            "stiffness_scale": scale,
        }

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        r = _ranges(self._defaults, options)
        self._core.set_randomization(r["lateral_max_mm"], r["tilt_max_deg"], r["friction"], r["stiffness_scale"])
        cell_seed = int(self.np_random.integers(0, 2**63))
        obs = self._core.reset(cell_seed)
        return obs.astype(np.float32), self._info(None)

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        a = vector(action, "action", 6)
        obs, reward, terminated, truncated, outcome = self._core.step(a)
        return obs.astype(np.float32), float(reward), bool(terminated), bool(truncated), self._info(outcome)

    def true_depth_m(self) -> Optional[float]:
        """The simulator's true inserted depth now, m (ground truth, not in the observation)."""
        return self._core.true_depth_m()


class InsertVectorEnv(VectorEnv):
    """``num_envs`` cells stepped in parallel in Rust (see the module doc)."""

    metadata: Dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: Optional[Any] = None,
        decimation: int = 20,
        max_sim_time_s: float = 20.0,
        lateral_max_mm: float = 0.6,
        tilt_max_deg: float = 3.0,
        friction: Tuple[float, float] = (0.2, 0.5),
        stiffness_scale: Tuple[float, float] = (1.0, 1.0),
        render_mode: Optional[str] = None,
        **_ignored: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (no rendering), got {render_mode!r}")
        core_scenario = getattr(scenario, "_core", None) if scenario is not None else None
        self.num_envs = int(num_envs)
        self._core = _peghole.VecEnvCore(self.num_envs, core_scenario, int(decimation), float(max_sim_time_s))
        self._defaults = _ranges(
            {},
            {
                "lateral_max_mm": lateral_max_mm,
                "tilt_max_deg": tilt_max_deg,
                "friction": friction,
                "stiffness_scale": stiffness_scale,
            },
        )
        self.single_observation_space, self.single_action_space = _spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.decimation = int(decimation)
        self.dt = self._core.dt
        self.render_mode = None

    def reset(
        self,
        *,
        seed: Optional[Union[int, Sequence[int]]] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed if isinstance(seed, int) or seed is None else None)
        if seed is None:
            seeds = [int(s) for s in self.np_random.integers(0, 2**63, size=self.num_envs)]
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = [int(s) for s in seed]
        r = _ranges(self._defaults, options)
        self._core.set_randomization(r["lateral_max_mm"], r["tilt_max_deg"], r["friction"], r["stiffness_scale"])
        obs = self._core.reset(seeds)
        return obs.astype(np.float32), {}

    def step(self, actions: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        a = rows(actions, "actions", 6)
        if a.shape[0] != self.num_envs:
            raise ValueError(f"actions must have shape ({self.num_envs}, 6), got {a.shape}")
        obs, rewards, terminated, truncated, outcomes = self._core.step(a)
        ended = np.array([o is not None for o in outcomes], dtype=bool)
        info: Dict[str, Any] = {}
        if ended.any():
            info["outcome"] = np.array(outcomes, dtype=object)
            info["_outcome"] = ended
        return obs.astype(np.float32), rewards, terminated, truncated, info


def rust_step_time(steps: int, decimation: int = 20) -> Tuple[float, float]:
    """``(wall_s, simulated_s)`` of ``steps`` policy steps of a zero action in Rust alone (no
    Python per step): the yardstick of the environment's overhead (benches/gym_speed.py)."""
    return _peghole.bench_rust_steps(int(steps), int(decimation))


def _register() -> None:
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="peghole.gym:InsertEnv",
        vector_entry_point="peghole.gym:InsertVectorEnv",
        disable_env_checker=False,
    )


_register()
