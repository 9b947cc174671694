#!/usr/bin/env python
"""Per-step action latency of the PPO controller against the MPC, one observation at a time. Prints JSON.

Both controllers act on the observations of one MPC episode on corridor (CPU, one torch
thread). ppo's figure is the whole ``act``: flattening, normalisation, actor forward,
clipping to the action box and the braking shield. Without a trained policy folder an untrained one of the
configured architecture is timed (latency does not depend on the weights).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import guide_env  # noqa: F401
from agents.learned import MODEL_FILE, PRETRAINED, PolicyController


def _untrained_policy(folder: Path, config: str) -> Path:
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.ppo.algorithm import build_model
    from agents.ppo.config import load_train_config, normalize_kwargs
    from agents.ppo.saving import save_policy
    from agents.ppo.scenario_mix import make_vec_env

    cfg = load_train_config(config)
    vn = VecNormalize(make_vec_env(cfg, 1), **normalize_kwargs(cfg))
    save_policy(folder, build_model(cfg, vn), vn)
    vn.close()
    return folder


def _median_us(fn, items, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        for x in items:
            t0 = time.perf_counter()
            fn(x)
            times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", type=Path, default=PRETRAINED, help="policy folder (model.zip, vecnormalize.pkl)")
    p.add_argument("--config", default="configs/ppo.yaml", help="architecture of the untrained fallback")
    p.add_argument("--steps", type=int, default=200, help="MPC steps (observations) to time")
    p.add_argument("--repeats", type=int, default=5, help="passes of ppo over those observations")
    args = p.parse_args()
    torch.set_num_threads(1)
    from agents.demos import make_expert

    mpc, overrides = make_expert("mpc")
    env = gym.make("GuideDog-v0", scenario="corridor", **overrides)
    obs, info = env.reset(seed=0)
    mpc.reset(info["scenario"])
    observations, mpc_times = [], []
    for _ in range(args.steps):
        observations.append(obs)
        t0 = time.perf_counter()
        action = mpc.act(obs)
        mpc_times.append(time.perf_counter() - t0)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.policy if (args.policy / MODEL_FILE).exists() else _untrained_policy(Path(tmp), args.config)
        ppo, actor = PolicyController(folder), PolicyController(folder, shield=False)
        ppo.reset(info["scenario"]), actor.reset(info["scenario"])
        ppo_us = _median_us(ppo.act, observations, args.repeats)
        actor_us = _median_us(actor.act, observations, args.repeats)
    env.close()
    mpc_us = 1e6 * float(np.median(mpc_times))
    print(json.dumps({
        "policy": str(folder) if folder == args.policy else "untrained (configured architecture)",
        "observations": len(observations),
        "ppo_median_ms": round(ppo_us / 1e3, 4),
        "ppo_unshielded_median_ms": round(actor_us / 1e3, 4),
        "mpc_median_ms": round(mpc_us / 1e3, 3),
        "speedup": round(mpc_us / ppo_us, 1),
        "torch_threads": torch.get_num_threads(),
    }, indent=2))


if __name__ == "__main__":
    main()
