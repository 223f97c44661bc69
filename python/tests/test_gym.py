"""The Gymnasium environment: the checker, seeded resets, outcomes, the vector env."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import peghole
from peghole.gym import InsertEnv

OUTCOMES = {"inserted", "hole_not_found", "jammed", "wedged", "over_force_abort", "fault"}


def test_import_registers_the_env_and_the_checker_passes():
    assert "peghole/Insert-v0" in gymnasium.registry
    env = gymnasium.make("peghole/Insert-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.dt == pytest.approx(0.02)


def test_seeded_resets_are_reproducible_and_seeds_differ():
    env = InsertEnv()
    a, info_a = env.reset(seed=5)
    steps_a = [env.step(np.full(6, 0.3, dtype=np.float32))[0] for _ in range(20)]
    b, info_b = env.reset(seed=5)
    steps_b = [env.step(np.full(6, 0.3, dtype=np.float32))[0] for _ in range(20)]
    assert np.array_equal(a, b) and info_a == info_b
    assert all(np.array_equal(x, y) for x, y in zip(steps_a, steps_b))
    c, info_c = env.reset(seed=6)
    assert info_c["lateral_error_m"] != info_a["lateral_error_m"]


def test_zero_action_episodes_end_with_the_clis_outcomes():
    env = InsertEnv()
    seen = []
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        assert obs.shape == (18,) and obs.dtype == np.float32
        for _ in range(2000):
            obs, reward, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
            assert np.isfinite(obs).all() and np.isfinite(reward)
            if terminated or truncated:
                break
        assert terminated, f"seed {seed}: no end within 2000 steps ({info})"
        assert info["outcome"] in OUTCOMES
        seen.append(info["outcome"])
    # The task's own controller inserts on the sweep's default range most of the time.
    assert "inserted" in seen, seen


def test_reset_options_randomise_the_cell():
    env = InsertEnv()
    _, info = env.reset(seed=1, options={"lateral_max_mm": 0.0, "tilt_max_deg": 0.0, "friction": (0.3, 0.3), "stiffness_scale": (2.0, 2.0)})
    assert info["lateral_error_m"] == 0.0 and info["tilt_rad"] == 0.0
    assert info["friction"] == pytest.approx(0.3) and info["stiffness_scale"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="stiffness"):
        env.reset(seed=1, options={"stiffness": (1, 2)})
    with pytest.raises(ValueError, match="friction"):
        env.reset(seed=1, options={"friction": (0.5, 0.1)})


def test_bad_actions_raise_value_error():
    env = InsertEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(6,\)"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0]))


def test_vector_env_steps_in_batches_and_autoresets():
    envs = gymnasium.make_vec("peghole/Insert-v0", num_envs=4, vectorization_mode="vector_entry_point")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 18) and obs.dtype == np.float32
    ended = {}
    # Seeded the same, two vector envs step the same cells to the bit.
    again = gymnasium.make_vec("peghole/Insert-v0", num_envs=4, vectorization_mode="vector_entry_point")
    obs2, _ = again.reset(seed=0)
    assert np.array_equal(obs, obs2)
    for t in range(1500):
        actions = np.zeros((4, 6), dtype=np.float32)
        obs, rewards, terminated, truncated, info = envs.step(actions)
        obs2, rewards2, *_ = again.step(actions)
        assert np.array_equal(obs, obs2) and np.array_equal(rewards, rewards2)
        assert rewards.shape == (4,) and terminated.shape == (4,)
        if "outcome" in info:
            for i in np.flatnonzero(info["_outcome"]):
                ended.setdefault(int(i), info["outcome"][i])
        if len(ended) == 4:
            break
    assert len(ended) == 4 and set(ended.values()) <= OUTCOMES, ended
    with pytest.raises(ValueError, match=r"\(4, 6\)"):
        envs.step(np.zeros((3, 6)))
