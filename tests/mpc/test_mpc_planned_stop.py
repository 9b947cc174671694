"""The planned stop: where the robot and rope cannot follow the env's path, the route is the A*'s
with stops, and the controller stands the person at each while the robot repositions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from guide_env.controller import ControllerStepper
from mpc_checks import scene
from mpc_baseline.controller import MPCController, Mode


def test_the_route_takes_stops_only_where_the_chain_cannot_follow():
    sc = scene("corridor")
    route = sc.route()
    route.plan_stops()
    assert route.path is sc.info.reference_path and route.path.stops == ()
    sc = scene("side_door_1.0_1.0")
    route = sc.route()
    route.plan_stops()
    assert len(route.path.stops) == 1


def test_a_stop_is_ahead_from_stop_lead_before_it_until_it_is_made():
    sc = scene("side_door_1.0_1.0")
    route = sc.route()
    route.plan_stops()
    (stop,) = route.path.stops
    lead = route.params.stop_lead
    for s_h, ahead in ((0.0, False), (stop - lead - 0.05, False), (stop - lead + 0.05, True), (stop + 0.3, True)):
        route.s_h = s_h
        assert route.stop_ahead() is ahead
    route.stop_made()
    assert not route.stop_ahead()


@pytest.fixture(scope="module")
def side_door_episode():
    """The MPC through a 0.9 m door off a 1.0 m corridor (seed 0): no route lets the robot and
    rope follow it without a stop. Per step: the mode, the person's state, the tension."""
    env = gym.make("GuideDog-v0", scenario="side_door_0.9_1.0")
    c = MPCController()
    stepper = ControllerStepper.for_env(c, env)  # as evaluate.py runs it: the UKF gets the identified law
    obs, info = env.reset(seed=0)
    stepper.reset(info["scenario"])
    modes, walking, tension = [], [], []
    while True:
        obs, _, terminated, truncated, step_info = env.step(stepper.act(obs))
        modes.append(c.mode)
        walking.append(env.unwrapped.human_state)
        tension.append(step_info["tension"])
        if terminated or truncated:
            break
    env.close()
    return c, step_info["metrics"], np.array(modes), np.array(walking), np.array(tension)


@pytest.mark.slow
def test_the_planned_stop_brings_the_person_through_the_side_door(side_door_episode):
    c, m, modes, _, _ = side_door_episode
    assert m["success"] and m["human_collisions"] == 0 and m["robot_collisions"] == 0 and m["rope_contacts"] == 0
    assert c.stats["planned_stops"] == 1 and np.sum(modes == Mode.PLANNED_STOP) > 20


@pytest.mark.slow
def test_the_person_stands_while_the_robot_repositions(side_door_episode):
    """The reel pays the string out as the robot leaves the person, within F_th (it failed while
    the robot repositioned at 0.3 m/s whatever the rope's rate)."""
    _, _, modes, walking, tension = side_door_episode
    during = np.flatnonzero(modes == Mode.PLANNED_STOP)
    settled = during[during >= during[0] + 20]  # once the force is down
    assert np.all(walking[settled] == 0) and np.max(tension[settled]) < 8.0  # F_th
