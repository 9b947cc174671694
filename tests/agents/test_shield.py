"""The learned controllers' braking shield: it passes free motion, stops short of walls, escapes them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.ppo import ScenarioMixEnv
from agents.shield import BrakingShield
from guide_env.config import EnvConfig
from guide_env.controller import ScenarioInfo
from guide_env.scenarios import load_scenario

DT = 0.05


@pytest.fixture(scope="module")
def shield_factory():
    scenario = load_scenario("corridor")  # free space y in [1.0, 2.5]
    cfg = EnvConfig()

    def make() -> BrakingShield:
        return BrakingShield(ScenarioInfo(scenario.name, scenario.grid, np.array(scenario.goal), None, cfg, DT))

    return make


def _drive(shield: BrakingShield, pose: np.ndarray, command: np.ndarray, steps: int) -> tuple[np.ndarray, float]:
    """Rate-limited kinematic motion under the shield; the end pose and the least circle clearance."""
    v, least = np.zeros(3), math.inf
    for _ in range(steps):
        target = shield.filter(pose, v, command)
        v = v + np.clip(target - v, -shield.step_change, shield.step_change)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + DT * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        centres = shield._centres(np.array(complex(pose[0], pose[1])), np.exp(1j * np.array(pose[2])))
        least = min(least, float(shield.grid.clearance(centres).min()))
    return pose, least


def test_free_motion_passes_unchanged(shield_factory):
    shield = shield_factory()
    command = np.array([0.8, 0.0, 0.0])  # along the corridor's axis, far from its end
    assert np.array_equal(shield.filter(np.array([4.0, 1.75, 0.0]), np.zeros(3), command), command)
    assert shield.interventions == 0


def test_full_speed_at_a_wall_stops_short_of_it(shield_factory):
    shield = shield_factory()
    start = np.array([5.0, 1.75, math.pi / 2])  # facing the wall 0.75 m away
    end, least = _drive(shield, start, np.array([0.8, 0.0, 0.0]), steps=100)
    assert least > 0.235  # the chassis never touches
    assert end[1] > start[1] + 0.1 and shield.interventions > 0  # it did approach, then held


def test_inside_the_margin_it_backs_away_without_turning_into_the_wall(shield_factory):
    shield = shield_factory()
    pose = np.array([5.0, 2.05, math.pi / 2])  # front circle 0.27 m from the wall ahead, inside 0.285
    safe = shield.filter(pose, np.zeros(3), np.array([0.5, 0.1, 0.8]))
    assert safe[0] < 0.0  # forward (towards the wall) became backward
    assert abs(safe[2]) < 0.2  # the commanded turn is dropped (what is left turns away from the wall point)
    assert 0.0 < safe[1] <= 0.1  # motion along the wall is kept (the wall point is a cell centre)


def test_shielded_training_env_matches_the_flat_space():
    env = ScenarioMixEnv(["corridor"], (0, 10), {"episode": {"time_limit": 1.0}}, shield=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.ones(4, np.float32))
        assert env.observation_space.contains(obs)
        done = terminated or truncated
    assert info["shield_interventions"] >= 0
    env.close()


def test_a_circle_crabbing_along_a_wall_turns_away_from_it(shield_factory):
    shield = shield_factory()
    pose = np.array([5.0, 1.3, -0.8])  # heading into the wall at y = 1.0, front circle inside the margin
    safe = shield.filter(pose, np.zeros(3), np.array([0.3, 0.3, -0.5]))
    assert safe[2] > 0.0  # the commanded clockwise turn would swing the front circle into the wall
