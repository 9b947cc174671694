"""Every built-in scenario is feasible for the whole human-rope-robot chain."""

import numpy as np
import pytest

from guide_env.config import EnvConfig
from guide_env.planning import PlannerParams, plan_reference_path
from guide_env.scenarios import BUILTINS, load_scenario, random_office


def _params() -> PlannerParams:
    cfg = EnvConfig()
    r = cfg.robot
    return PlannerParams(d_cf=r.d_cf, robot_circle_radius=r.body_circle_radius, robot_circle_offset=r.body_circle_offset)


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_is_feasible_for_the_chain(name):
    """A* with the robot-feasibility check (robot body and rope at the default lengths) gets through."""
    sc = load_scenario(name)
    path = plan_reference_path(sc.grid, sc.human_start, sc.goal, _params())
    assert np.linalg.norm(path.points[-1, :2] - np.asarray(sc.goal)) < 0.5
    assert (sc.grid.clearance(path.points[:, :2]) >= 0.3).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_office_seeds_are_feasible(seed):
    sc = random_office(seed)
    plan_reference_path(sc.grid, sc.human_start, sc.goal, _params())
