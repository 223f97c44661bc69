#!/usr/bin/env python3
"""Speed of the Gymnasium environment `peghole/Insert-v0`, next to Meta-World's peg-insert-side
in the same run: simulated seconds per wall second under random actions.

- peghole vector env: `gymnasium.make_vec("peghole/Insert-v0", num_envs=16,
  vectorization_mode="vector_entry_point")`, uniform random actions, next-step autoreset; the
  simulated time counted is what the cells actually simulated (an autoreset step adds none).
- Meta-World `peg-insert-side-v3` (MuJoCo), one env, uniform random actions, reset on
  truncation; simulated time = steps × its `dt` (frame skip × MuJoCo step).
- The single env's overhead: `InsertEnv.step` (Python, the GIL released around each step)
  against the same number of policy steps in Rust alone (`peghole.gym.rust_step_time`).

Not a test: it asserts nothing, it measures. Run it in a venv with both packages (Meta-World
pulls MuJoCo; keep it out of the test venv):

    python3 -m venv .venv-bench && .venv-bench/bin/pip install ./python metaworld
    .venv-bench/bin/python benches/gym_speed.py [--seconds 20] [--json]

docs/benchmarks.md records the figures with the machine and its load.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium
import numpy as np

import peghole  # noqa: F401  (registers peghole/Insert-v0)
from peghole.gym import InsertEnv, rust_step_time


def peghole_vector(num_envs: int, seconds: float) -> dict:
    envs = gymnasium.make_vec("peghole/Insert-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    dt = envs.unwrapped.dt if hasattr(envs, "unwrapped") else envs.dt
    ended = np.zeros(num_envs, dtype=bool)
    steps = simulated_steps = episodes = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        actions = rng.uniform(-1, 1, size=(num_envs, 6)).astype(np.float32)
        _, _, terminated, truncated, _ = envs.step(actions)
        simulated_steps += int((~ended).sum())
        ended = terminated | truncated
        episodes += int(ended.sum())
        steps += 1
    wall = time.perf_counter() - started
    envs.close()
    sim_s = simulated_steps * dt
    return {
        "num_envs": num_envs,
        "wall_s": wall,
        "env_steps": steps * num_envs,
        "episodes": episodes,
        "sim_s": sim_s,
        "sim_s_per_wall_s": sim_s / wall,
        "env_steps_per_s": steps * num_envs / wall,
    }


def metaworld_peg(seconds: float) -> dict:
    import metaworld  # noqa: F401  (registers Meta-World/*)

    env = gymnasium.make("Meta-World/MT1", env_name="peg-insert-side-v3", seed=0)
    dt = float(env.unwrapped.dt)
    env.reset(seed=0)
    env.action_space.seed(0)
    steps = episodes = 0
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            episodes += 1
            env.reset()
    wall = time.perf_counter() - started
    env.close()
    return {
        "wall_s": wall,
        "env_steps": steps,
        "episodes": episodes,
        "dt_s": dt,
        "sim_s": steps * dt,
        "sim_s_per_wall_s": steps * dt / wall,
        "env_steps_per_s": steps / wall,
    }


def single_env_overhead(steps: int) -> dict:
    env = InsertEnv()
    env.reset(seed=0)
    zero = np.zeros(6, dtype=np.float32)
    seed = 0
    started = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(zero)
        if terminated or truncated:
            seed += 1
            env.reset(seed=seed)
    python_s = time.perf_counter() - started
    rust_s, rust_sim_s = rust_step_time(steps)
    return {
        "steps": steps,
        "python_s": python_s,
        "rust_s": rust_s,
        "rust_sim_s": rust_sim_s,
        "overhead_us_per_step": (python_s - rust_s) / steps * 1e6,
        "overhead_fraction": (python_s - rust_s) / rust_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="wall time per measurement")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--overhead-steps", type=int, default=2000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    out = {
        "cpus": os.cpu_count(),
        "load_before": os.getloadavg(),
        "peghole_vector": peghole_vector(args.num_envs, args.seconds),
        "metaworld_peg_insert_side": metaworld_peg(args.seconds),
        "single_env": single_env_overhead(args.overhead_steps),
        "load_after": os.getloadavg(),
    }
    out["ratio_sim_s_per_wall_s"] = (
        out["peghole_vector"]["sim_s_per_wall_s"] / out["metaworld_peg_insert_side"]["sim_s_per_wall_s"]
    )
    if args.json:
        print(json.dumps(out, indent=2))
        return
    p, m, s = out["peghole_vector"], out["metaworld_peg_insert_side"], out["single_env"]
    print(f"cpus {out['cpus']}, load average before {out['load_before'][0]:.2f}, after {out['load_after'][0]:.2f}")
    print(f"peghole/Insert-v0 x{p['num_envs']} (vector): {p['sim_s_per_wall_s']:.1f} sim s / wall s, {p['env_steps_per_s']:.0f} env steps/s, {p['episodes']} episodes")
    print(f"Meta-World peg-insert-side-v3:      {m['sim_s_per_wall_s']:.1f} sim s / wall s, {m['env_steps_per_s']:.0f} env steps/s")
    print(f"ratio: {out['ratio_sim_s_per_wall_s']:.1f}x")
    print(f"single env: {s['overhead_us_per_step']:.1f} us per step over Rust alone ({100 * s['overhead_fraction']:.1f} %)")


if __name__ == "__main__":
    main()
