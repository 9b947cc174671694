"""What the simulator knows and a robot does not stays out of every controller's reach."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import guide_env  # noqa: F401
from agents.evaluation import planned_metrics
from guide_env.config import load_env_config

ROOT = Path(__file__).resolve().parents[2]
TRUTH = re.compile(r"""\[\s*["']truth["']\s*\]|\.get\(\s*["']truth["']|["']human_params["']\s*\]""")


def reads_truth(line: str) -> bool:
    """A subscript or get of "truth" that is not the target of an assignment (a log write)."""
    return any(not re.match(r"\s*=(?!=)", line[m.end():]) for m in TRUTH.finditer(line))


def test_reset_puts_the_sampled_person_under_truth_only() -> None:
    env = gym.make("GuideDog-v0", scenario="corridor")
    _, info = env.reset(seed=4)
    assert "human_params" not in info
    assert info["truth"]["human_params"] == env.unwrapped.human_params
    env.close()


def test_no_controller_or_run_loop_reads_the_truth() -> None:
    places = [*(ROOT / d for d in ("agents", "mpc_baseline", "deploy", "bench")),
              *(ROOT / f for f in ("evaluate.py", "train.py", "deploy.py"))]
    files = [p for place in places for p in ([place] if place.is_file() else sorted(place.rglob("*.py")))]
    assert len(files) > 20
    offenders = [f"{p.relative_to(ROOT)}:{i}" for p in files
                 for i, line in enumerate(p.read_text().splitlines(), 1) if reads_truth(line)]
    assert offenders == []
    assert reads_truth('alpha = info["truth"]["human_params"].alpha')  # the scan bites
    assert reads_truth('p = info.get("truth")') and not reads_truth('record["truth"] = sim.truth()')


def test_f_max_is_read_from_the_env_config_by_metric_and_planner() -> None:
    from mpc_baseline.controller import MPCController

    env = gym.make("GuideDog-v0", scenario="corridor", human={"F_max": 20.0}, episode={"time_limit": 2.0, "time_per_metre": 0.0})
    obs, info = env.reset(seed=0)
    controller = MPCController()
    controller.reset(info["scenario"])
    assert controller.hp.F_max == 20.0
    env.unwrapped.world.state.tension[0] = 25.0  # recorded at the next step's log; metric sees > 20 N
    while True:
        obs, _, terminated, truncated, step_info = env.step(np.array([0.0, 0.0, 0.0, 1.0]))
        if terminated or truncated:
            break
    force = env.unwrapped.episode_log["force"]
    expected = np.count_nonzero(force > 20.0) * env.unwrapped.dt
    assert expected > 0 and step_info["metrics"]["t_over_Fmax"] == pytest.approx(expected)
    env.close()


def test_the_planned_row_counts_a_planned_stop() -> None:
    """Pull at 15 N, drop to 2 N for 2 s (a stop), pull again: walk, stand, walk."""
    dt, human = 0.05, load_env_config().human
    force = np.r_[np.linspace(0, 15, 40), np.full(40, 15.0), np.full(40, 2.0), np.full(60, 15.0)]
    direction = np.zeros(len(force))
    m = planned_metrics({"t": np.arange(len(force)) * dt, "force": force, "direction": direction}, dt, human)
    assert m["n_state_changes"] == 3
    assert m["theta_dot_rms"] == 0.0 and m["t_over_Fmax"] == 0.0
    # walking from the first second on while the pull turns at 0.2 rad/s: the planned heading
    # turns with it (the RMS runs over the standing start too)
    pull = np.r_[np.linspace(0, 15, 40), np.full(140, 15.0)]
    turning = planned_metrics({"t": np.arange(len(pull)) * dt, "force": pull,
                               "direction": np.arange(len(pull)) * dt * 0.2}, dt, human)
    assert turning["n_state_changes"] == 1 and 0.15 < turning["theta_dot_rms"] <= 0.2 + 1e-9
