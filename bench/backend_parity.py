#!/usr/bin/env python
"""The same controller on GuideDog-v0 and on the batched env (a batch of one), seed by seed. Prints JSON.

Each controller drives both backends from the same seeds, each through its own instance and its
own observations (the batched env's ``observations``); the two differ only by contacts and LiDAR
rays (PyBullet against the maps' grids). Per controller: the seeds whose outcome (success,
collisions, steps) differs, and the largest difference of any metric.

Run: ``.venv/bin/python bench/backend_parity.py [--controllers baseline,mpc] [--seeds 10] [--scenario corridor]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import guide_env  # noqa: E402,F401
from agents.registry import make_controller  # noqa: E402
from guide_env.controller import ControllerStepper  # noqa: E402
from guide_env.vector_env import GuideDogVecEnv  # noqa: E402


def single_episode(name: str, scenario: str, seed: int) -> tuple[dict, int]:
    env = gym.make("GuideDog-v0", scenario=scenario)
    controller, _ = make_controller(name)
    stepper = ControllerStepper.for_env(controller, env)
    obs, info = env.reset(seed=seed)
    stepper.reset(info["scenario"])
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(stepper.act(obs))
        steps += 1
        if terminated or truncated:
            env.close()
            return info["metrics"], steps


def batched_episode(name: str, scenario: str, seed: int) -> tuple[dict, int]:
    env = GuideDogVecEnv(1, scenario=scenario)
    controller, _ = make_controller(name)
    stepper = ControllerStepper(controller, env.set_estimator_human_params)
    env.reset(seed=[seed])
    stepper.reset(env.scenario_info(0))
    steps = 0
    while True:
        obs = {key: value[0] for key, value in env.observations.items()}
        _, _, terminated, truncated, info = env.step(np.asarray(stepper.act(obs), dtype=np.float32)[None])
        steps += 1
        if terminated[0] or truncated[0]:
            return {key: value[0].item() for key, value in info["final_info"]["metrics"].items()}, steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--controllers", default="baseline,mpc", help="comma-separated controller names")
    p.add_argument("--seeds", type=int, default=10, help="episodes per controller, seeds 0..")
    p.add_argument("--scenario", default="corridor")
    args = p.parse_args()
    out: dict = {"scenario": args.scenario, "seeds": args.seeds, "controllers": {}}
    for name in args.controllers.split(","):
        differ, worst = [], 0.0
        for seed in tqdm(range(args.seeds), desc=name, leave=False):
            (a, na), (b, nb) = single_episode(name, args.scenario, seed), batched_episode(name, args.scenario, seed)
            outcome = ("success", "human_collisions", "robot_collisions")
            if na != nb or any(float(a[k]) != float(b[k]) for k in outcome):
                differ.append(seed)
            for key, value in a.items():
                x, y = float(value), float(b[key])
                if not (math.isnan(x) and math.isnan(y)):
                    worst = max(worst, abs(x - y))
        out["controllers"][name] = {"seeds_with_other_outcomes": differ, "max_metric_difference": worst}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
