#!/usr/bin/env python
"""Batched GuideDog throughput against the single PyBullet env, in one run. Prints JSON.

single_steps_per_s: GuideDog-v0 env steps/s (random actions, resets included).
batched_steps_per_s: GuideDogVecEnv env steps/s (N envs x steps / s) for each N, same-step
autoresets included. physics_bound_steps_per_s: the same batch's dynamics alone (World and
HumanBatch: rope, reel, drive, planar base, the person), without contacts, sensors, UKF,
observation or reward. ratio_1024: batched at N = 1024 over single.

Run: ``.venv/bin/python bench/vec_throughput.py [--sizes 1,64,256,1024,4096] [--seconds 3]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import guide_env  # noqa: E402,F401
from guide_env.vector_env import GuideDogVecEnv  # noqa: E402


def timed_steps(step, seconds: float, min_steps: int = 5) -> float:
    """Calls of ``step`` per second, over at least ``seconds`` and ``min_steps`` calls (after one warm-up)."""
    step()
    n, t0 = 0, time.perf_counter()
    while n < min_steps or time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return n / (time.perf_counter() - t0)


def single(scenario: str, seconds: float) -> float:
    env = gym.make("GuideDog-v0", scenario=scenario, obs_mode="flat")
    rng = np.random.default_rng(0)
    env.reset(seed=0)

    def step() -> None:
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        if term or trunc:
            env.reset()

    rate = timed_steps(step, seconds, min_steps=200)
    env.close()
    return rate


def batched(scenario: str, n: int, seconds: float) -> tuple[float, float]:
    """(env steps/s, physics-bound steps/s) of a batch of n."""
    env = GuideDogVecEnv(n, scenario=scenario)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (64, n, 4)).astype(np.float32)
    k = [0]

    def step() -> None:
        env.step(actions[k[0] % 64])
        k[0] += 1

    full = timed_steps(step, seconds) * n
    world, people, all_envs = env.world, env.people, np.arange(n)

    def physics() -> None:
        noise = env.noise.take(all_envs)
        world.apply_command(env.scale.to_command(actions[k[0] % 64]), env.dt)
        tension = world.step(noise["load_cell"])
        world.state.human_velocity = people.step(tension, np.tile([1.0, 0.0], (n, 1)), noise["heading"][:, 0],
                                                 noise["hesitation"][:, 0])
        k[0] += 1

    bound = timed_steps(physics, seconds) * n
    env.close()
    return full, bound


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="1,64,256,1024,4096", help="batch sizes N, comma-separated")
    p.add_argument("--seconds", type=float, default=3.0, help="seconds timed per measurement")
    p.add_argument("--scenario", default="corridor")
    args = p.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    out: dict = {"scenario": args.scenario, "single_steps_per_s": round(single(args.scenario, args.seconds), 1),
                 "batched_steps_per_s": {}, "physics_bound_steps_per_s": {}}
    for n in sizes:
        full, bound = batched(args.scenario, n, args.seconds)
        out["batched_steps_per_s"][n] = round(full, 1)
        out["physics_bound_steps_per_s"][n] = round(bound, 1)
    if 1024 in out["batched_steps_per_s"]:
        out["ratio_1024"] = round(out["batched_steps_per_s"][1024] / out["single_steps_per_s"], 1)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
