#!/usr/bin/env python3
"""A fixed amount of the vector env's work, for comparing builds by CPU time on a loaded
machine (wall-clock rates such as `gym_speed.py`'s move with the machine's load; the CPU time
of a fixed job moves much less), and a digest of everything it returned, to show that two
builds step the same physics to the bit.

`gymnasium.make_vec("peghole/Insert-v0", num_envs=16, vectorization_mode="vector_entry_point")`,
`reset(seed=0)`, then `--steps` steps of uniform random actions from a fixed generator
(next-step autoreset), exactly as `gym_speed.py` steps it. Prints the process's CPU time (all
threads), the simulated seconds, the CPU seconds per simulated second, and a SHA-256 of the
observations, rewards, flags and outcomes in order. Not a test: it asserts nothing.

    .venv-bench/bin/python benches/gym_work.py [--steps 1000] [--num-envs 16]

Run it under `perf stat -r 3 -e task-clock` to count the interpreter's start too.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import time

import gymnasium
import numpy as np

import peghole  # noqa: F401  (registers peghole/Insert-v0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--num-envs", type=int, default=16)
    args = parser.parse_args()
    envs = gymnasium.make_vec("peghole/Insert-v0", num_envs=args.num_envs, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(0)
    digest = hashlib.sha256()
    obs, _ = envs.reset(seed=0)
    digest.update(obs.tobytes())
    dt = envs.unwrapped.dt if hasattr(envs, "unwrapped") else envs.dt
    ended = np.zeros(args.num_envs, dtype=bool)
    simulated_steps = episodes = 0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for _ in range(args.steps):
        actions = rng.uniform(-1, 1, size=(args.num_envs, 6)).astype(np.float32)
        obs, reward, terminated, truncated, info = envs.step(actions)
        for array in (obs, reward, terminated, truncated):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(repr(list(info.get("outcome", []))).encode())
        simulated_steps += int((~ended).sum())
        ended = terminated | truncated
        episodes += int(ended.sum())
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    envs.close()
    sim_s = simulated_steps * dt
    print(
        f"steps {args.steps} x {args.num_envs} envs: {sim_s:.1f} sim s, {episodes} episodes; "
        f"cpu {cpu:.3f} s ({cpu / sim_s * 1e3:.3f} cpu ms per sim s), wall {wall:.3f} s, "
        f"load {os.getloadavg()[0]:.2f}; digest {digest.hexdigest()[:16]}"
    )


if __name__ == "__main__":
    main()
