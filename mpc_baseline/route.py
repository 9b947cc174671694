"""The reference path and the map as the controller uses them.

`Route`: the person's progress along the reference path, the path planned anew when they
leave it, and the corridor along it that plans and reposition poses keep to. `MapPoints`:
the map's boundary points each stage plans against.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from guide_env.geometry import fixed_point
from guide_env.maps import OccupancyGrid
from guide_env.planning import PlannerParams, PlanningError, plan_reference_path
from guide_env.reference_path import ReferencePath

from .loop_params import RouteParams
from .params import RobotGeometry


def on_route(path: ReferencePath, xd: np.ndarray, s_h: float, params: RouteParams) -> np.ndarray:
    """Per robot position (n, 2): within route_width of the path, or the goal near (the person
    at arc s_h less than route_free_near_goal from its end)."""
    if path.length - s_h < params.route_free_near_goal:
        return np.ones(len(xd), dtype=bool)
    return path.distance_to(xd) <= params.route_width


class Route:
    """The reference path (`path`) and the person's arc length along it (`s_h`, from ``s_h``);
    a new path is planned with ``planner`` for a robot whose fixed point is ``d_cf`` behind it."""

    def __init__(self, grid: OccupancyGrid, path: ReferencePath, goal: np.ndarray, params: RouteParams,
                 planner: PlannerParams, d_cf: float, stats: dict, s_h: float = 0.0) -> None:
        self.grid, self.path, self.goal, self.params = grid, path, goal, params
        self.planner, self.d_cf, self.stats = planner, d_cf, stats
        self.s_h = s_h
        self.last_replan_t = -np.inf
        self.stops_from = 0.0  # arc length beyond the stops already made

    def plan_stops(self) -> None:
        """Where no route lets the robot and rope follow the env's path (its start to the goal),
        take the one the A* plans with stops (``stop_cost``); else, or if that fails too, keep it."""
        if self.path.robot_checked:  # the env's A* found the chain a route (reset needs no second search)
            return
        start = self.path.points[0]
        try:  # a path given by hand may still be one the chain can follow
            plan_reference_path(self.grid, start, self.goal, self.planner)
            return
        except PlanningError:
            pass
        try:
            # a stop route with gentle pulls may need the whole budget (142,000 expansions on
            # bend_1.5_0.9, 118,000 on random_office:1000039)
            stops = dataclasses.replace(self.planner, stop_cost=self.params.stop_cost,
                                        gentle_max_expansions=self.planner.max_expansions)
            self.path = plan_reference_path(self.grid, start, self.goal, stops)
        except PlanningError:
            self.stats["path_replan_failures"] += 1

    def stop_ahead(self) -> bool:
        """The person is within stop_lead of the path's next planned stop."""
        stop = self.path.next_stop(self.stops_from)
        return stop is not None and bool(self.s_h >= stop - self.params.stop_lead)

    def stop_pose(self) -> np.ndarray | None:
        """The robot pose planned for the next stop (x, y, yaw), None if none."""
        stop = self.path.next_stop(self.stops_from)
        return None if stop is None else self.path.stop_pose(stop)

    def stop_made(self) -> None:
        """The planned stop at hand is over: the next one is the one after it."""
        stop = self.path.next_stop(self.stops_from)
        if stop is not None:
            self.stops_from = stop + 1e-6

    def follow(self, human: np.ndarray) -> float:
        """The person's arc length now (searched near the last one)."""
        self.s_h = self.path.project(human, hint_s=self.s_h)
        return self.s_h

    def keep_near(self, t: float, human: np.ndarray, pose: np.ndarray) -> None:
        """`follow`, and a new path from the person to the goal when they are replan_deviation
        off this one (at most once per replan_interval; a failed search keeps this one)."""
        self.follow(human)
        if not np.linalg.norm(self.path.point_at(self.s_h) - human) > self.params.replan_deviation:
            return
        if t - self.last_replan_t < self.params.replan_interval:
            return
        self.last_replan_t = t
        fx, fy = fixed_point(pose[0], pose[1], pose[2], self.d_cf)
        heading = math.atan2(fy - human[1], fx - human[0])  # the human faces the pull
        try:
            self.path = plan_reference_path(self.grid, (human[0], human[1], heading), self.goal, self.planner)
        except PlanningError:
            self.stats["path_replan_failures"] += 1
            return
        self.s_h = 0.0
        self.stops_from = 0.0
        self.stats["path_replans"] += 1

    def on_route(self, xd: np.ndarray) -> np.ndarray:
        """`on_route` for the person's arc length now."""
        return on_route(self.path, xd, self.s_h, self.params)


class MapPoints:
    """The map's boundary points near the bodies, the obstacles of both stages."""

    def __init__(self, grid: OccupancyGrid, geometry: RobotGeometry, params: RouteParams) -> None:
        self.points = grid.boundary_points
        self.tree = grid.boundary_tree if len(self.points) else None
        self.geometry, self.params = geometry, params

    def near(self, centres: list[np.ndarray], radius: float) -> np.ndarray:
        """The points (n, 2) within radius of any of the centres, in index order."""
        if self.tree is None:
            return np.zeros((0, 2))
        idx = set()
        for c in centres:
            idx.update(self.tree.query_ball_point(np.asarray(c, dtype=float), radius))
        return self.points[sorted(idx)]

    def for_planner(self, human: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Stage 1's points: within plan_obstacle_radius of the person or the robot."""
        return self.near([human, pose[:2]], self.params.plan_obstacle_radius)

    def for_robot(self, pose: np.ndarray, human: np.ndarray) -> np.ndarray:
        """Stage 2's points: the map near the robot and a ring round the estimated person, of a
        radius that keeps the robot's circles r_h + r_d + human_clearance from the person's
        centre (stage 2 keeps d_s + r_d + r_obs from each point; 16 points: <= 1 cm sag)."""
        g = self.geometry
        radius = g.r_h + self.params.human_clearance - g.d_s - g.r_obs + 0.01
        a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
        ring = human + radius * np.column_stack([np.cos(a), np.sin(a)])
        return np.vstack([self.near([pose[:2]], self.params.robot_obstacle_radius), ring])
