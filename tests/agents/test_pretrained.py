"""The shipped model (agents/pretrained/ppo_guidedog/) loads by name and acts deterministically."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import guide_env  # noqa: F401
from agents.learned import PRETRAINED
from agents.registry import make_controller

pytestmark = pytest.mark.skipif(
    not (PRETRAINED / "model.zip").exists(),
    reason=f"no shipped model in {PRETRAINED}: produce it with the command in agents/README.md",
)


SCRATCH = PRETRAINED.parent / "ppo_scratch"


@pytest.mark.parametrize("name", ["ppo", "bc", pytest.param("ppo_scratch", marks=pytest.mark.skipif(
    not (SCRATCH / "model.zip").exists(), reason=f"no {SCRATCH}"))])
def test_shipped_policy_acts_deterministically(name):
    controller, overrides = make_controller(name)
    actions = []
    for _ in range(2):
        env = gym.make("GuideDog-v0", scenario="corridor", **overrides)
        obs, info = env.reset(seed=1_000_001)
        controller.reset(info["scenario"])
        run = []
        for _ in range(40):
            a = controller.act(obs)
            assert a.shape == (4,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
            run.append(a)
            obs, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                break
        env.close()
        actions.append(np.array(run))
    np.testing.assert_array_equal(actions[0], actions[1])


@pytest.mark.parametrize("folder", [PRETRAINED, SCRATCH])
def test_shipped_folder_is_complete_and_small(folder):
    if not folder.exists():
        pytest.skip(f"no {folder}")
    files = {p.name for p in folder.iterdir()}
    assert {"model.zip", "vecnormalize.pkl", "ppo.yaml", "command.txt"} <= files
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    assert size < 5 * 2**20
