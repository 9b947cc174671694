"""Every built-in scenario is feasible for the whole human-rope-robot chain; scenario files and
random offices start clear of walls with a reachable goal; offices are reproducible per seed."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

import guide_env.scenarios as scenarios
from guide_env.config import load_env_config
from guide_env.loader import ConfigError
from guide_env.maps import MapError
from guide_env.planning import PlannerParams, PlanningError, plan_reference_path
from guide_env.reference_path import ReferencePath
from guide_env.scenarios import (BUILTINS, SCENARIO_DIR, Scenario, _builtin, _draw_office, check_scenario, load_scenario,
                                 random_office)

# Seeds whose office is drawn and planned in well under a second (seeds 0, 2 and 5 take 8-35 s).
FAST_OFFICES = (1, 3, 4)
SCENARIO_FILES = sorted(p for p in SCENARIO_DIR.glob("*.yaml") if not p.stem.endswith("_map"))


def _params() -> PlannerParams:
    cfg = load_env_config()
    r = cfg.robot
    return PlannerParams(d_cf=r.d_cf, robot_circle_radius=r.body_circle_radius, robot_circle_offset=r.body_circle_offset)


def _assert_chain_reaches_goal(sc: Scenario, path: ReferencePath) -> None:
    """The planned path starts at the human, ends within the goal tolerance and keeps the human's radius."""
    cfg = load_env_config()
    np.testing.assert_allclose(path.points[0, :2], sc.human_start[:2], atol=1e-6)
    assert np.linalg.norm(path.points[-1, :2] - np.asarray(sc.goal)) < cfg.episode.goal_tolerance
    assert (sc.grid.clearance(path.points[:, :2]) >= cfg.human.radius).all()


def _assert_same_scenario(a: Scenario, b: Scenario) -> None:
    assert a.name == b.name
    assert a.human_start == b.human_start and a.goal == b.goal and a.robot_start == b.robot_start
    assert a.grid.resolution == b.grid.resolution and a.grid.origin == b.grid.origin
    assert np.array_equal(a.grid.free, b.grid.free) and np.array_equal(a.grid.occupied, b.grid.occupied)


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_is_feasible_for_the_chain(name: str) -> None:
    """A* with the robot-feasibility check (robot body and rope at the default lengths) gets through."""
    sc = load_scenario(name)
    path = plan_reference_path(sc.grid, sc.human_start, sc.goal, _params())
    _assert_chain_reaches_goal(sc, path)


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_goal_leaves_room_ahead_for_the_robot(name: str) -> None:
    """Beyond the path's end, along its final heading, 1.6 m (the robot's lead) is free by a body circle's radius."""
    sc = load_scenario(name)
    end = plan_reference_path(sc.grid, sc.human_start, sc.goal, _params()).points[-1]
    ahead = end[:2] + 1.6 * np.array([np.cos(end[2]), np.sin(end[2])])
    assert sc.grid.segment_is_free(end[:2], ahead, margin=load_env_config().robot.body_circle_radius)


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_scenario_files_start_clear_of_walls_with_a_reachable_goal(path: Path) -> None:
    """Each file in configs/scenarios loads under its own name, its human starts a body radius off
    every wall, and free space connects that start to a free goal."""
    sc = load_scenario(str(path))
    assert sc.name == path.stem
    start = np.array(sc.human_start[:2])
    assert sc.grid.clearance(start) >= load_env_config().human.radius
    assert sc.grid.is_free(np.array(sc.goal)) and sc.grid.connected(start, np.array(sc.goal))
    assert sc.robot_start is None or sc.grid.is_free(np.array(sc.robot_start[:2]))


def test_builtin_names_load_their_files() -> None:
    """A built-in name is its file in configs/scenarios: the same map and the same starts."""
    for name in BUILTINS:
        _assert_same_scenario(load_scenario(name), load_scenario(str(SCENARIO_DIR / f"{name}.yaml")))


@pytest.mark.parametrize("seed", FAST_OFFICES)
def test_random_office_seeds_are_feasible(seed: int) -> None:
    """Each office is named by its seed, starts the human clear of walls and has a route a person can walk."""
    sc = random_office(seed)
    assert sc.name == f"random_office:{seed}" and sc.robot_start is None
    assert sc.grid.clearance(np.array(sc.human_start[:2])) >= load_env_config().human.radius
    assert -np.pi <= sc.human_start[2] <= np.pi
    _assert_chain_reaches_goal(sc, plan_reference_path(sc.grid, sc.human_start, sc.goal, replace(_params(), robot_check=False)))


def test_random_office_keeps_an_office_the_chain_cannot_follow() -> None:
    """Seed 1000002's first draw is walkable but has no route for the robot and rope: it is kept
    (an episode where the controller must stop and reposition), not redrawn."""
    first = _draw_office(np.random.default_rng([1000002, 0x0FF1CE]), 1000002)
    with pytest.raises(PlanningError):
        plan_reference_path(first.grid, first.human_start, first.goal, _params())
    _assert_same_scenario(first, random_office(1000002))


def test_random_office_is_deterministic_per_seed() -> None:
    """The same seed draws the same office (map, starts, goal), however it is asked for; another seed draws another."""
    a = random_office(1)
    _assert_same_scenario(a, random_office(1))
    _assert_same_scenario(a, load_scenario("random_office:1"))
    _assert_same_scenario(a, load_scenario("random_office:1", seed=3))  # the name's seed wins
    b = load_scenario("random_office", seed=3)
    _assert_same_scenario(b, random_office(3))
    assert a.grid.shape != b.grid.shape or not np.array_equal(a.grid.free, b.grid.free)
    assert a.human_start != b.human_start and a.goal != b.goal


def test_random_office_without_a_seed_is_seed_zero(monkeypatch: pytest.MonkeyPatch) -> None:
    """``random_office`` alone is seed 0; a seed that is not an integer is an error."""
    drawn: list[int] = []
    monkeypatch.setattr(scenarios, "random_office", lambda seed: drawn.append(seed))  # seed 0 takes ~8 s to draw
    load_scenario("random_office")
    load_scenario("random_office:7")
    assert drawn == [0, 7]
    with pytest.raises(MapError, match="integer"):
        load_scenario("random_office:one")


def test_check_scenario_rejects_a_start_within_the_human_radius_of_a_wall() -> None:
    """A free start 0.2 m from the corridor's wall (human radius 0.3 m) and a robot start in a wall are errors."""
    grid, _ = _builtin("corridor")  # free space y in [1.0, 2.5]
    ok = Scenario("corridor", grid, (2.0, 1.75, 0.0), (12.0, 1.75))
    assert check_scenario(ok) is ok
    with pytest.raises(MapError, match="closer than the human's radius"):
        check_scenario(Scenario("corridor", grid, (2.0, 1.22, 0.0), (12.0, 1.75)))
    with pytest.raises(MapError, match="robot_start"):
        check_scenario(Scenario("corridor", grid, (2.0, 1.75, 0.0), (12.0, 1.75), robot_start=(3.0, 0.5, 0.0)))


def test_check_scenario_keeps_every_robot_body_circle_its_radius_off_the_walls() -> None:
    """A robot_start whose centre is free but whose body circles reach 0.05 m into the wall is an
    error (it used to load and end at step 1 as a collision); one a radius clear loads."""
    grid, _ = _builtin("corridor")  # free space y in [1.0, 2.5]
    r = load_env_config().robot.body_circle_radius
    assert check_scenario(Scenario("corridor", grid, (2.0, 1.75, 0.0), (12.0, 1.75), robot_start=(4.0, 1.0 + r + 0.05, 0.0)))
    with pytest.raises(MapError, match=r"robot_start \(4\.0, 1\.15, 0\.0\) puts a body circle 0\.1\d m from a wall, "
                                       r"closer than its radius 0\.2 m"):
        check_scenario(Scenario("corridor", grid, (2.0, 1.75, 0.0), (12.0, 1.75), robot_start=(4.0, 1.0 + r - 0.05, 0.0)))
    # turned across the corridor, the front circle reaches the far wall
    with pytest.raises(MapError, match="robot_start .* body circle"):
        check_scenario(Scenario("corridor", grid, (2.0, 1.75, 0.0), (12.0, 1.75), robot_start=(4.0, 2.2, np.pi / 2)))


def test_check_scenario_rejects_a_robot_start_overlapping_the_person() -> None:
    """A body circle closer to human_start than human radius + body circle radius (0.5 m) is an error."""
    grid, _ = _builtin("corridor")
    cfg = load_env_config()
    reach = cfg.human.radius + cfg.robot.body_circle_radius + cfg.robot.body_circle_offset  # centre to centre
    ok = Scenario("corridor", grid, (2.0, 1.75, 0.0), (12.0, 1.75), robot_start=(2.0 + reach + 0.01, 1.75, 0.0))
    assert check_scenario(ok) is ok
    with pytest.raises(MapError, match=r"robot_start .* overlaps the human: a body circle is 0\.4\d m from human_start, "
                                       r"closer than 0\.5 m"):
        check_scenario(Scenario("corridor", grid, (2.0, 1.75, 0.0), (12.0, 1.75), robot_start=(2.0 + reach - 0.05, 1.75, 0.0)))


def test_a_scenario_file_with_a_robot_start_in_a_wall_does_not_load(tmp_path: Path) -> None:
    body = {"map": str(SCENARIO_DIR / "corridor_map.yaml"), "human_start": [2.0, 1.75, 0.0], "goal": [12.0, 1.75],
            "robot_start": [4.0, 1.15, 0.0]}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(body))
    with pytest.raises(MapError, match="robot_start .* body circle"):
        load_scenario(str(tmp_path / "s.yaml"))
    body["robot_start"] = [4.0, 1.75, 0.0]
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(body))
    assert load_scenario(str(tmp_path / "s.yaml")).robot_start == (4.0, 1.75, 0.0)


def test_an_unknown_scenario_name_lists_the_builtins_before_drawing_anything(monkeypatch: pytest.MonkeyPatch) -> None:
    drawn: list[int] = []
    monkeypatch.setattr(scenarios, "random_office", lambda seed: drawn.append(seed))
    for name in ("corridr", "random_ofice", "random_office2"):
        with pytest.raises(MapError, match=rf"scenario '{name}': unknown scenario \(built-ins: corridor, l_turn, doorway, "
                                           r"paper_route, random_office\[:SEED\], the narrow suite \(bend_IN_OUT, .*; else the path of a scenario YAML\)"):
            load_scenario(name)
    assert drawn == []
    assert scenarios.scenario_problem("random_office:12") is None and scenarios.scenario_problem("doorway") is None
    assert scenarios.scenario_problem(str(SCENARIO_DIR / "hairpin.yaml")) is None


def test_an_unknown_scenario_name_is_a_config_error_at_make_not_a_map_to_skip() -> None:
    """gym.make (as the training scenario mix calls it) names the key: the mix retries a MapError
    (an office with no route) 50 times, and must not take a typo for one."""
    import gymnasium as gym

    with pytest.raises(ConfigError, match=r"^scenario: unknown scenario") as e:
        gym.make("GuideDog-v0", scenario="corridr")
    assert not isinstance(e.value, MapError)
