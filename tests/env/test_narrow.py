"""The narrow suite: drawn widths, walkable by a person, reset by the env whatever the robot can
follow; and the A*'s stop edge, which plans where the person stands while the robot repositions."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import guide_env  # noqa: F401  (registers GuideDog-v0)
from guide_env.config import load_env_config
from guide_env.maps import MapError
from guide_env.narrow import NARROW_SUITE, narrow_scenario
from guide_env.planning import PlanningError, episode_reference_path, plan_reference_path
from guide_env.scenarios import load_scenario, scenario_problem
from guide_env.planning import env_planner_params

PARAMS = env_planner_params(load_env_config())  # the env's A*, robot check on
PERSON = dataclasses.replace(PARAMS, robot_check=False)


def free_width(grid, x: float | None = None, y: float | None = None) -> float:
    """Free extent (m) of the map's column at x or row at y."""
    if x is not None:
        return float(grid.free[:, int((x - grid.origin[0]) / grid.resolution)].sum() * grid.resolution)
    return float(grid.free[int((y - grid.origin[1]) / grid.resolution)].sum() * grid.resolution)


@pytest.mark.parametrize("name", NARROW_SUITE)
def test_every_suite_scenario_loads_and_a_person_can_walk_it(name):
    sc = load_scenario(name)
    path = plan_reference_path(sc.grid, sc.human_start, sc.goal, PERSON)
    assert np.linalg.norm(path.points[-1, :2] - sc.goal) < 0.3


@pytest.mark.parametrize("w_in, w_out", [(1.1, 1.1), (0.9, 1.5), (1.2, 1.0)])
def test_a_bend_is_drawn_at_its_widths(w_in, w_out):
    sc = narrow_scenario(f"bend_{w_in}_{w_out}")
    assert free_width(sc.grid, x=sc.human_start[0]) == pytest.approx(w_in)
    assert free_width(sc.grid, y=sc.goal[1]) == pytest.approx(w_out)


def test_a_side_door_is_drawn_at_its_width_in_the_corridor_wall():
    sc = narrow_scenario("side_door_0.85_1.0")
    assert free_width(sc.grid, x=sc.human_start[0]) == pytest.approx(1.0)
    in_the_wall = 1.0 + 1.0 + 0.1  # the margin, the corridor, half the wall
    assert free_width(sc.grid, y=in_the_wall) == pytest.approx(0.85)


@pytest.mark.parametrize("name, match", [("bend_0.2_1.0", r"widths must be in \[0.5, 3.0\] m, got 0.2"),
                                         ("bend_1.0", "unknown scenario"), ("side_dor_1.0_1.0", "unknown scenario")])
def test_a_bad_suite_name_says_what_is_wrong(name, match):
    assert match.split(" ")[0] in scenario_problem(name)
    with pytest.raises(MapError, match=match):
        load_scenario(name)


def test_the_env_resets_where_the_robot_cannot_follow_and_the_path_is_the_persons():
    """bend_0.9_1.2: no route lets the robot and rope follow, gentle pulls or not (the
    GuideEnv.reset of the U-shaped office once raised PlanningError for that); the env's path is
    then the person's."""
    sc = narrow_scenario("bend_0.9_1.2")
    with pytest.raises(PlanningError, match="too tight for the robot and rope"):
        plan_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS)
    env = gym.make("GuideDog-v0", scenario="bend_0.9_1.2")
    try:
        _, info = env.reset(seed=0)
        person = plan_reference_path(sc.grid, sc.human_start, sc.goal, PERSON)
        np.testing.assert_array_equal(info["scenario"].reference_path.points, person.points)
    finally:
        env.close()


def test_where_the_robot_can_follow_the_episode_path_is_the_robot_checked_one():
    sc = load_scenario("doorway")  # its robot-checked and person-only paths differ
    checked = plan_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS)
    person = plan_reference_path(sc.grid, sc.human_start, sc.goal, PERSON)
    assert checked.points.shape != person.points.shape or not np.array_equal(checked.points, person.points)
    np.testing.assert_array_equal(episode_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS).points,
                                  checked.points)


def test_a_scenario_no_person_can_walk_stays_an_error():
    sc = narrow_scenario("side_door_0.7_1.0")  # 0.7 m < the person's 2 x 0.4 m clearance
    with pytest.raises(PlanningError, match="no corridor with 0.40 m of clearance"):
        episode_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS)


def test_the_stop_edge_plans_one_stop_before_a_sideways_door():
    sc = narrow_scenario("side_door_1.0_1.0")  # the door's jambs at x = 6.6 and 7.6
    with pytest.raises(PlanningError, match="stop_cost lets the person stop"):
        plan_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS)
    path = plan_reference_path(sc.grid, sc.human_start, sc.goal, dataclasses.replace(PARAMS, stop_cost=2.0))
    assert len(path.stops) == 1
    x, y = path.point_at(path.stops[0])
    assert 6.0 < x < 7.6 and y < 2.0  # in the corridor, by the door
    assert path.next_stop(0.0) == path.stops[0] and path.next_stop(path.stops[0] + 0.01) is None


def test_a_route_the_chain_passes_takes_no_stop():
    sc = load_scenario("l_turn")
    plain = plan_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS)
    with_stops = plan_reference_path(sc.grid, sc.human_start, sc.goal, dataclasses.replace(PARAMS, stop_cost=2.0))
    assert with_stops.stops == () and with_stops.length == pytest.approx(plain.length, abs=0.3)


def test_stop_cost_must_be_nonnegative():
    with pytest.raises(ValueError, match="stop_cost must be >= 0 or None"):
        dataclasses.replace(PARAMS, stop_cost=-1.0)


def test_a_bend_into_a_one_metre_corridor_passes_only_with_gentle_pulls():
    """The person's band in the 1.0 m corridor is 0.2 m wide; with the robot within the paper's
    60 degrees of the rope, its body is in a wall wherever the person turns (the A* finds no
    route, stops or not: a stop re-aims the rope but the person still walks along it)."""
    sc = narrow_scenario("bend_1.2_1.0")
    paper = dataclasses.replace(PARAMS, gentle_yaw_offsets=(), stop_cost=2.0)
    with pytest.raises(PlanningError, match="bend too tight for the robot"):
        plan_reference_path(sc.grid, sc.human_start, sc.goal, paper)
    path = plan_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS)
    assert path.robot_checked and path.gentle and path.stops == ()
    assert np.linalg.norm(path.points[-1, :2] - sc.goal) < 0.3
    # smoothed away from the corner: the finer lattice's zig-zags (217 degrees of turning in
    # all when only a whole-stretch smoothing was tried) are ironed out
    assert np.abs(np.diff(np.unwrap(path.points[:, 2]))).sum() < np.radians(160.0)


def test_a_route_the_paper_yaw_passes_is_not_gentle():
    sc = narrow_scenario("bend_1.5_1.5")
    path = plan_reference_path(sc.grid, sc.human_start, sc.goal, PARAMS)
    assert path.robot_checked and not path.gentle
    assert len(path.points) == len(plan_reference_path(sc.grid, sc.human_start, sc.goal,
                                                       dataclasses.replace(PARAMS, gentle_yaw_offsets=())).points)
