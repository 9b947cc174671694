"""The safe stop: the person eased to standing while the robot repositions.

The commanded force drops at stop_force_rate to stop_force (below F_th: the person stands, the
rope stays taut) and the robot moves, obstacle-aware (stage 2), to a pose plans can start from:
the arrival pose near the goal, else the sight pose (a straight pull towards the path ahead),
else the path a rope length ahead of the person. Where the straight line there passes the
person or a wall, it takes `robot_route` round them.
"""

from __future__ import annotations

import math

import numpy as np

from guide_env.geometry import point_segment_distance, wrap_angle
from guide_env.maps import OccupancyGrid

from .arrival import Arrival
from .loop_params import SafeStopParams
from .params import HumanPlannerParams, RobotGeometry
from .reposition import robot_route
from .route import Route
from .sight import SightPose, base_from_fixed_point
from .solver import PlanFailed
from .stages import RobotStage


class SafeStop:
    """One safe stop at a time: `begin` it, then `reposition` every control step until
    `repositioned` lets plans resume."""

    def __init__(self, grid: OccupancyGrid, geometry: RobotGeometry, planner: HumanPlannerParams,
                 params: SafeStopParams, route: Route, sight: SightPose, arrival: Arrival, stage2: RobotStage,
                 stats: dict) -> None:
        self.grid, self.geometry, self.planner, self.params = grid, geometry, planner, params
        self.route, self.sight, self.arrival, self.stage2, self.stats = route, sight, arrival, stage2, stats
        self.begin(0.0)
        self.human = np.zeros(2)  # where the person was when the target was chosen

    def begin(self, t: float, target: np.ndarray | None = None) -> None:
        """A new stop at time t towards ``target`` (a planned stop's pose, kept however the person
        moves), else towards the target chosen at the first `reposition`."""
        self.t0 = t
        self.planned = target
        self.target: np.ndarray | None = target  # the reposition pose (x, y, yaw) ...
        self.way: np.ndarray | None = None  # ... and the route there round the person

    def ease(self, force: float, dt: float) -> float:
        """The commanded force one step on: down at stop_force_rate, to stop_force at the least
        (or kept, if lower)."""
        p = self.params
        return max(min(force, p.stop_force), force - p.stop_force_rate * dt)

    def reposition(self, t: float, pose: np.ndarray, human: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Body velocity (3,) towards the reposition pose, zero where stage 2 fails."""
        moved = np.linalg.norm(human - self.human) > self.params.retarget_distance
        if self.planned is None and self.target is not None and moved:
            self.target, self.way, self.t0 = None, None, t
        if self.target is None:
            self.human = human.copy()
            self.target = self.arrival.pose(human)
        if self.target is None:
            self.target = self.sight.pose(human, self.route.s_h)
        target = self.target if self.target is not None else self._ahead()
        ref = self.reference(pose, human, target)
        try:
            return self.stage2.inputs(pose, ref, human, False, u_prev)[0]
        except PlanFailed:
            self.stats["robot_failures"] += 1
            self.stats["solver_failures"] += 1
            self.stage2.reset()
            return np.zeros(3)

    def _ahead(self) -> np.ndarray:
        """The fallback target: on the path a middle rope length ahead of the person, along it."""
        path, s_h = self.route.path, self.route.s_h
        lead = 0.5 * (self.planner.l_min + self.planner.l_max)
        anchor = path.point_beyond(s_h + lead)
        tangent = path.point_beyond(s_h + lead + 0.3) - anchor
        yaw = math.atan2(tangent[1], tangent[0])
        return np.array([*base_from_fixed_point(anchor, yaw, self.geometry.d_cf), yaw])

    def reference(self, pose: np.ndarray, human: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Stage 2's reference (M+1, 3) towards the target at the reposition speeds: a straight
        line, or, where that line passes the person or a wall, `robot_route` (yaw along it,
        turning to the target's over its last half metre); in a planned stop, slowed so that the
        fixed point moves away from the person at reposition_radial_speed at most.

        At the reposition speed (0.3 m/s) the reel lags the rope by 8 N over the stop force as the
        robot leaves a door it has taken round the person: over F_th, the person walks on, towards
        the door's jamb."""
        T = self.stage2.params.T
        k = np.arange(self.stage2.params.M + 1) * T
        ref = self._towards(pose, human, target, k)
        if self.planned is None:
            return ref
        yaw = ref[:, 2]
        fixed = ref[:, :2] - self.geometry.d_cf * np.column_stack([np.cos(yaw), np.sin(yaw)])
        rate = float(np.diff(np.linalg.norm(fixed - human, axis=1)).max()) / T
        limit = self.params.reposition_radial_speed
        return ref if rate <= limit else self._towards(pose, human, target, k * (limit / rate))

    def _towards(self, pose: np.ndarray, human: np.ndarray, target: np.ndarray, k: np.ndarray) -> np.ndarray:
        """`reference` at the full reposition speeds, at the times k (M+1,)."""
        p, g, M = self.params, self.geometry, self.stage2.params.M
        keep = g.r_h + g.r_d + self.stage2.points.params.human_clearance
        if self.way is None and not self.straight_clear(pose, human, target, keep + 0.1):
            reach = self.planner.l_max + g.d_cf - 0.05
            for rope in (g.rope_clearance, None):  # in the person's sight if it can be
                self.way = robot_route(self.grid, pose[:2], target[:2], human, need=g.r_d + g.d_s,
                                       keep=keep + 0.015, reach=reach, rope_clearance=rope)
                if self.way is not None:
                    break
            if self.way is not None:
                self.stats["routed_stops"] += 1
        if self.way is None:
            if point_segment_distance(human[None], pose[:2], target[:2])[0] < keep:
                # no way round the person: on a line through them stage 2 slides round its ring
                # towards them, its relaxed rows giving way a little each solve, until it backs
                # into them; hold until the stop times out and plans start from here
                return np.tile(pose, (M + 1, 1))
            d = target[:2] - pose[:2]
            dyaw = float(wrap_angle(target[2] - pose[2]))
            frac = np.minimum(1.0, k * p.reposition_speed / max(float(np.linalg.norm(d)), 1e-6))
            frac_yaw = np.minimum(1.0, k * p.reposition_yaw_rate / max(abs(dyaw), 1e-6))
            return np.column_stack([pose[0] + frac * d[0], pose[1] + frac * d[1], pose[2] + frac_yaw * dyaw])
        way = self.way
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(way, axis=0), axis=1))])
        s0 = float(arc[np.linalg.norm(way - pose[:2], axis=1).argmin()])
        s = np.minimum(s0 + k * p.reposition_speed, arc[-1])
        xy = np.column_stack([np.interp(s, arc, way[:, 0]), np.interp(s, arc, way[:, 1])])
        ahead = np.minimum(s + 0.3, arc[-1])
        dx = np.interp(ahead, arc, way[:, 0]) - np.interp(ahead - 0.3, arc, way[:, 0])
        dy = np.interp(ahead, arc, way[:, 1]) - np.interp(ahead - 0.3, arc, way[:, 1])
        along = np.arctan2(dy, dx)
        blend = np.clip((arc[-1] - s) / 0.5, 0.0, 1.0)  # 1 on the way, 0 at the target
        yaw = target[2] + blend * wrap_angle(along - target[2])
        return np.column_stack([xy, pose[2] + np.unwrap(np.concatenate([[0.0], wrap_angle(yaw - pose[2])]))[1:]])

    def straight_clear(self, pose: np.ndarray, human: np.ndarray, target: np.ndarray, keep: float) -> bool:
        """The straight line from the robot to the target passes the person by ``keep`` and the
        map by the robot's circle radius."""
        if point_segment_distance(human[None], pose[:2], target[:2])[0] < keep:
            return False
        n = int(np.linalg.norm(target[:2] - pose[:2]) / 0.05) + 2
        line = pose[:2] + np.linspace(0.0, 1.0, n)[:, None] * (target[:2] - pose[:2])
        return bool(self.grid.clearance(line).min() >= self.geometry.r_d)

    def repositioned(self, t: float, pose: np.ndarray) -> bool:
        """The stop may end at time t: the robot reached its target, or gave up on it
        (reposition_timeout, plus the route's length at the reposition speed)."""
        p, target = self.params, self.target
        timeout = p.reposition_timeout
        if self.way is not None:
            timeout += float(np.linalg.norm(np.diff(self.way, axis=0), axis=1).sum()) / p.reposition_speed
        if target is None or t - self.t0 >= timeout:
            return True
        dyaw = abs(float(wrap_angle(target[2] - pose[2])))
        return float(np.linalg.norm(target[:2] - pose[:2])) <= p.reposition_tolerance and dyaw <= 2 * p.reposition_tolerance
