"""A* reference path: corridors, doors, turns, failures, the robot-chain check, a real SLAM map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from guide_env.maps import OccupancyGrid, load_map
from guide_env.planning import PlannerParams, PlanningError, plan_reference_path, replan
from guide_env.reference_path import ReferencePath

PARAMS = PlannerParams()


def carve(width: float, height: float, rects: list[tuple[float, float, float, float]],
          res: float = 0.05) -> OccupancyGrid:
    """A grid that is non-free except for the given (x0, x1, y0, y1) rectangles."""
    free = np.zeros((round(height / res), round(width / res)), dtype=bool)
    for x0, x1, y0, y1 in rects:
        free[round(y0 / res):round(y1 / res), round(x0 / res):round(x1 / res)] = True
    return OccupancyGrid(free=free, resolution=res)


def dense(path: ReferencePath, spacing: float = 0.02) -> np.ndarray:
    return path.point_at(np.arange(0.0, path.length + spacing, spacing))


def assert_safe(grid: OccupancyGrid, path: ReferencePath, params: PlannerParams = PARAMS) -> None:
    """The human keeps its clearance along the whole path and never turns too fast.

    Clearance is per map cell and the planner samples steps every half cell, so a dense check
    may clip the corner of a cell it skipped: allow half a cell.
    """
    assert grid.clearance(dense(path)).min() >= params.human_clearance - 0.5 * grid.resolution
    turns = np.abs(np.diff(np.unwrap(path.points[:, 2])))
    assert turns.max(initial=0.0) <= params.max_dtheta + 1e-9


def test_straight_one_metre_corridor() -> None:
    grid = carve(14.0, 3.0, [(0.5, 13.5, 1.0, 2.0)])
    path = plan_reference_path(grid, (1.5, 1.5, 0.0), (10.0, 1.5))
    assert_safe(grid, path)
    assert np.allclose(path.points[0, :2], (1.5, 1.5))
    assert np.allclose(path.points[-1, :2], (10.0, 1.5))
    assert path.length == pytest.approx(8.5, abs=0.05)
    spacing = np.diff(path.arc_length)
    assert np.allclose(spacing, spacing[0]) and abs(spacing[0] - PARAMS.resample_spacing) < 0.02


def test_door_of_1_1_m_between_two_rooms() -> None:
    # Two 5 m rooms, a 0.2 m wall at x = 5.5..5.7, a 1.1 m door at y = 3.5..4.6.
    grid = carve(11.2, 7.0, [(0.5, 5.5, 0.5, 6.5), (5.7, 10.7, 0.5, 6.5), (5.5, 5.7, 3.5, 4.6)])
    path = plan_reference_path(grid, (1.5, 1.5, 0.0), (9.5, 5.5))
    assert_safe(grid, path)
    through = np.abs(dense(path)[:, 0] - 5.6) < 0.1
    assert through.any() and np.all(np.abs(dense(path)[through, 1] - 4.05) < 0.15)
    assert np.linalg.norm(path.points[-1, :2] - (9.5, 5.5)) <= PARAMS.tolerance + 1e-9


def test_l_turn_keeps_heading_bound_and_clearance() -> None:
    grid = carve(10.0, 10.0, [(0.5, 6.0, 0.5, 2.0), (4.5, 6.0, 0.5, 9.0)])
    path = plan_reference_path(grid, (1.2, 1.25, 0.0), (5.25, 6.5))
    assert_safe(grid, path)


def test_robot_check_rejects_an_l_turn_in_a_one_metre_corridor() -> None:
    # The human alone can take the corner; the chain cannot: whichever rope length, the robot
    # (1.25 to 1.95 m ahead along the rope) is in a wall when the human starts to turn.
    grid = carve(10.0, 10.0, [(0.5, 6.0, 0.5, 1.5), (5.0, 6.0, 0.5, 8.0)])
    start, goal = (1.2, 1.0, 0.0), (5.5, 5.5)
    human_only = plan_reference_path(grid, start, goal, PlannerParams(robot_check=False))
    assert_safe(grid, human_only)
    with pytest.raises(PlanningError, match="bend too tight for the robot"):
        plan_reference_path(grid, start, goal)


def test_start_inside_a_wall_says_so() -> None:
    grid = carve(14.0, 3.0, [(0.5, 13.5, 1.0, 2.0)])
    with pytest.raises(PlanningError, match=r"start \(0\.20, 1\.50\) is inside an obstacle or too close "
                                            r"to a wall: clearance 0\.00 m < needed 0\.40 m"):
        plan_reference_path(grid, (0.2, 1.5, 0.0), (10.0, 1.5))
    with pytest.raises(PlanningError, match=r"goal \(10\.00, 1\.85\) .* too close to a wall"):
        plan_reference_path(grid, (1.5, 1.5, 0.0), (10.0, 1.85))


def test_unreachable_goal_fails_fast_with_reason() -> None:
    grid = carve(12.0, 4.0, [(0.5, 5.5, 0.5, 3.5), (6.0, 11.5, 0.5, 3.5)])
    with pytest.raises(PlanningError, match="unreachable from start"):
        plan_reference_path(grid, (2.0, 2.0, 0.0), (9.0, 2.0))
    # A gap the human does not fit through (0.6 m) is no connection either.
    grid = carve(12.0, 4.0, [(0.5, 5.5, 0.5, 3.5), (6.0, 11.5, 0.5, 3.5), (5.5, 6.0, 1.7, 2.3)])
    with pytest.raises(PlanningError, match="no corridor with 0.40 m of clearance"):
        plan_reference_path(grid, (2.0, 2.0, 0.0), (9.0, 2.0))


def test_standing_start_may_turn_on_the_spot() -> None:
    grid = carve(14.0, 3.0, [(0.5, 13.5, 1.0, 2.0)])
    # Facing the far end of the corridor from the goal: a standing person turns toward the pull.
    path = replan(grid, (6.0, 1.5, math.pi), (10.0, 1.5))
    assert np.linalg.norm(path.points[-1, :2] - (10.0, 1.5)) <= PARAMS.tolerance
    assert path.length < 4.5
    with pytest.raises(PlanningError):
        plan_reference_path(grid, (6.0, 1.5, math.pi), (10.0, 1.5), PlannerParams(start_turn=PARAMS.max_dtheta))


def test_bad_inputs_are_value_errors() -> None:
    grid = carve(14.0, 3.0, [(0.5, 13.5, 1.0, 2.0)])
    with pytest.raises(ValueError, match="start"):
        plan_reference_path(grid, (1.5, 1.5), (10.0, 1.5))
    with pytest.raises(ValueError, match="goal"):
        plan_reference_path(grid, (1.5, 1.5, 0.0), (np.nan, 1.5))
    with pytest.raises(ValueError, match="heading_increment"):
        PlannerParams(heading_increment=math.radians(7.0))
    with pytest.raises(ValueError, match="step_length"):
        PlannerParams(step_length=0.0)


def test_reference_path_helpers() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, math.pi / 2], [2.0, 1.0, math.pi / 2]])
    path = ReferencePath(pts)
    assert path.length == pytest.approx(3.0)
    assert np.allclose(path.arc_length, [0, 1, 2, 3])
    assert np.allclose(path.point_at(2.5), (2.0, 0.5))
    assert np.allclose(path.point_at(10.0), (2.0, 1.0))
    assert np.allclose(path.waypoints_ahead(2.0, 3, 0.5), [[2.0, 0.5], [2.0, 1.0], [2.0, 1.0]])
    assert path.waypoints_ahead(0.0, 0, 0.5).shape == (0, 2)
    assert path.project((1.5, -0.3)) == pytest.approx(1.5)
    assert path.project((2.4, 0.8)) == pytest.approx(2.8)
    assert np.allclose(path.distance_to([(1.5, -0.3), (2.4, 0.8), (3.0, 2.0), (-1.0, 0.0)]),
                       [0.3, 0.4, math.sqrt(2.0), 1.0])


def test_project_with_hint_follows_a_path_that_doubles_back() -> None:
    # Out along y = 0 and back along y = 0.4: without a hint the nearest pass wins.
    pts = np.array([[0, 0, 0], [5, 0, 0], [5, 0.4, math.pi], [0, 0.4, math.pi]], dtype=float)
    path = ReferencePath(pts)
    assert path.project((1.0, 0.3)) == pytest.approx(5.4 + 4.0)
    assert path.project((1.0, 0.3), hint_s=1.2) == pytest.approx(1.0)


def test_willow_slam_map(willow_yaml: Path) -> None:
    grid = load_map(willow_yaml)
    start, goal = (27.45, 15.85, 0.0), (19.45, 23.45)  # both in wide free space
    assert grid.clearance(start[:2]) > 0.6 and grid.clearance(goal) > 0.6
    path = plan_reference_path(grid, start, goal)
    assert_safe(grid, path)
    assert np.linalg.norm(path.points[-1, :2] - goal) <= PARAMS.tolerance + 1e-9
    assert path.length > np.hypot(8.0, 7.6)
