"""The straight-pull pose of the safe stop, and the line-of-sight tests it is built from.

At a bend, where the robot stood when the plans failed is often a pose no plan starts from,
and a pull across a door jamb walks the person into it; from the sight pose the person can
walk a straight line to a point of the path ahead, and planning can start again.
"""

from __future__ import annotations

import math

import numpy as np

from guide_env.geometry import wrap_angle
from guide_env.maps import OccupancyGrid
from guide_env.reference_path import ReferencePath

from .loop_params import RouteParams, SafeStopParams
from .params import HumanPlannerParams, RobotGeometry, default_mpc_config
from .robot_mpc import body_circles
from .route import on_route


def line_clearance(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray, length: float) -> float:
    """Least map clearance along the segment a-b (``length`` long), sampled about every 5 cm."""
    return float(grid.clearance(a + np.linspace(0.0, 1.0, int(length / 0.05) + 2)[:, None] * (b - a)).min())


def base_from_fixed_point(xf: np.ndarray, yaw: float, d_cf: float) -> np.ndarray:
    """The robot's centre (2,) whose fixed point, d_cf behind it at ``yaw``, is ``xf``."""
    return xf + d_cf * np.array([math.cos(yaw), math.sin(yaw)])


class SightPose:
    """Straight pulls along the reference path ``path`` on ``grid``, for a robot of ``geometry``
    (its d_cf the robot's own), the rope lengths and force-to-yaw angle of stage 1 (``planner``)."""

    def __init__(self, grid: OccupancyGrid, path: ReferencePath, geometry: RobotGeometry,
                 planner: HumanPlannerParams | None = None, params: SafeStopParams | None = None,
                 route: RouteParams | None = None) -> None:
        self.grid, self.path, self.geometry = grid, path, geometry
        self.planner = planner or default_mpc_config().human
        self.params = params or default_mpc_config().safe_stop
        self.route = route or default_mpc_config().route

    def aim(self, human: np.ndarray, s_h: float, need: float) -> tuple[np.ndarray, float] | None:
        """The farthest path point within sight_lead of arc s_h that the person's disk reaches in a
        straight line, clear of the map by ``need``: (point, its arc length), None if none."""
        for s in np.arange(s_h + self.params.sight_lead, s_h + 0.2, -0.1):
            aim = self.path.point_beyond(float(s))
            dist = float(np.linalg.norm(aim - human))
            if dist < 0.2:
                continue
            if line_clearance(self.grid, human, aim, dist) >= need:
                return aim, float(s)
        return None

    def lean(self, phi: float, s: float) -> float:
        """Robot yaw offset from the rope angle phi towards the path's heading beyond arc s
        (within phi_theta, or phi_theta_gentle on a gentle route)."""
        a, b = self.path.point_beyond(s), self.path.point_beyond(s + 0.3)
        along = math.atan2(b[1] - a[1], b[0] - a[0])
        bound = self.planner.yaw_bound(self.path.gentle)
        return float(np.clip(wrap_angle(along - phi), -bound, bound))

    def pose(self, human: np.ndarray, s_h: float) -> np.ndarray | None:
        """Robot pose (x, y, yaw) for a straight pull of the person at ``human`` (arc s_h): the
        fixed point on the line from them to `aim`'s point, at a rope length the planner allows,
        the robot's circles and the rope clear of the map, the robot on the route and never
        turned from the way on; the first with sight_room to spare in preference order, else the
        clearest; None if there is none."""
        g, hp = self.geometry, self.planner
        need_h = min(g.r_h + 0.5 * g.d_s, float(self.grid.clearance(human)) - 0.01)
        need_d = g.r_d + 0.5 * g.d_s
        found = self.aim(human, s_h, need_h)
        if found is None:
            return None
        aim, s = found
        e = (aim - human) / np.linalg.norm(aim - human)
        phi = math.atan2(e[1], e[0])
        lean = self.lean(phi, s)
        best, best_clear = None, need_d
        for l in (0.5 * (hp.l_min + hp.l_max), hp.l_min, hp.l_max):
            xf = human + l * e
            if line_clearance(self.grid, human, xf, l) < g.rope_clearance:
                continue
            for turn in (lean, 0.0, 0.5 * lean, math.pi / 6, -math.pi / 6, math.pi / 3, -math.pi / 3):
                if turn * lean < 0:
                    continue  # turned from the way on: every plan from a robot facing back fails
                yaw = phi + turn
                xd = base_from_fixed_point(xf, yaw, g.d_cf)
                if not on_route(self.path, xd[None], s_h, self.route)[0]:
                    continue
                clear = float(self.grid.clearance(body_circles(xd, yaw, g)).min())
                if clear >= g.r_d + g.d_s + self.params.sight_room:
                    return np.array([xd[0], xd[1], yaw])
                if clear >= best_clear:  # else the clearest: stage 1 cannot start the walk by a wall
                    best, best_clear = np.array([xd[0], xd[1], yaw]), clear
        return best
