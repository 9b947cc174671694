"""Behaviour cloning reproduces an expert on held-out episodes and in closed loop on corridor.

The expert here is the path follower ("baseline"): it labels ~1000 steps/s, so the test
stays fast; the MPC expert goes through exactly the same code (agents/demos.py).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import guide_env  # noqa: F401
from agents.demos import Job, concat, run_episode
from agents.imitation import behaviour_clone, r2_score
from agents.learned import PolicyController
from agents.ppo.algorithm import BCRegularisedPPO, set_obs_stats
from agents.ppo.saving import save_policy


@pytest.mark.slow
def test_bc_clones_the_expert_on_corridor(tmp_path):
    torch.manual_seed(0)
    torch.set_num_threads(1)
    demos = concat(run_episode(Job("corridor", seed, expert="baseline")) for seed in range(6))
    train, holdout = demos.split(0.34, np.random.default_rng(0))
    assert len(holdout) > 0 and len(train) > len(holdout)
    env = DummyVecEnv([lambda: gym.make("GuideDog-v0", obs_mode="flat", scenario="corridor")])
    vn = VecNormalize(env, norm_obs=True, norm_reward=False)
    set_obs_stats(vn, train.obs)
    model = BCRegularisedPPO("MlpPolicy", vn, seed=0, device="cpu",
                             policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh,
                                            "log_std_init": -1.0})
    result = behaviour_clone(model.policy, train, holdout, vn.normalize_obs, gamma=0.99, epochs=40, batch_size=64,
                             learning_rate=1e-3, vf_coef=0.5, min_log_std=-3.0, seed=0)
    assert result.r2_holdout >= 0.8, result
    assert result.r2_train >= result.r2_holdout - 0.1

    folder = save_policy(tmp_path / "bc", model, vn)
    controller = PolicyController(folder)
    env2 = gym.make("GuideDog-v0", scenario="corridor")
    obs, info = env2.reset(seed=1_000_000)
    controller.reset(info["scenario"])
    while True:
        obs, _, terminated, truncated, step_info = env2.step(controller.act(obs))
        if terminated or truncated:
            break
    env2.close()
    vn.close()
    assert step_info["metrics"]["success"], step_info["metrics"]
    # The same model answers the same observation identically (a deterministic controller).
    x = holdout.obs[:50]
    a = np.array([controller.act_flat(o) for o in x])
    assert r2_score(holdout.actions[:50], a) > 0.5
