"""The arrival pull: the last metre to a goal by a wall, where stage 1 has no room to plan.

A standing person within `ArrivalParams.radius` of the goal, the robot repositioned to the
arrival pose, is pulled straight along the rope at `force` while that straight walk reaches the
goal before the rope is shorter than `rope`.
"""

from __future__ import annotations

import math

import numpy as np

from guide_env.geometry import fixed_point, wrap_angle
from guide_env.maps import OccupancyGrid

from .loop_params import ArrivalParams
from .params import RobotGeometry, default_mpc_config
from .robot_mpc import body_circles
from .sight import base_from_fixed_point, line_clearance


class Arrival:
    """The arrival pose and pull towards ``goal``, reached within ``goal_tolerance`` (m)."""

    def __init__(self, grid: OccupancyGrid, goal: np.ndarray, goal_tolerance: float, geometry: RobotGeometry,
                 params: ArrivalParams | None = None) -> None:
        self.grid, self.goal, self.goal_tolerance, self.geometry = grid, goal, goal_tolerance, geometry
        self.params = params or default_mpc_config().arrival

    def line_clear(self, pose: np.ndarray, human: np.ndarray) -> bool:
        """The pull may go on (once the robot is repositioned): the person is near the goal and
        the straight walk towards the fixed point reaches it, the person's disk clear of the map,
        before the rope is shorter than ``rope``."""
        p, g = self.params, self.geometry
        if np.linalg.norm(human - self.goal) > p.radius:
            return False
        fixed = np.array(fixed_point(pose[0], pose[1], pose[2], g.d_cf))
        rope = float(np.linalg.norm(fixed - human))
        if rope <= p.rope:
            return False
        walk = human + np.linspace(0.0, 1.0, 12)[:, None] * ((rope - p.rope) / rope) * (fixed - human)
        if self.grid.clearance(walk).min() < g.r_h + 0.5 * g.d_s:
            return False
        return bool(np.linalg.norm(walk - self.goal, axis=1).min() < 0.8 * self.goal_tolerance)

    def pose(self, human: np.ndarray) -> np.ndarray | None:
        """Robot pose (x, y, yaw) for the pull: the fixed point on the person's line towards the
        goal, ``rope`` (and 5 cm) beyond the point half the goal tolerance short of it, the rope
        clear, the robot at the yaw that keeps its circles clearest (sideways along the wall by a
        goal near one: the sight poses, facing along the rope, all reached into it); None if the
        person is farther than ``radius`` or no pose keeps r_d + d_s / 2."""
        p, g = self.params, self.geometry
        to_goal = self.goal - human
        dist = float(np.linalg.norm(to_goal))
        if dist > p.radius or dist < 1e-6:
            return None
        e = to_goal / dist
        rope = max(dist - 0.5 * self.goal_tolerance, 0.0) + p.rope + 0.05
        xf = human + rope * e
        if line_clearance(self.grid, human, xf, rope) < g.rope_clearance:
            return None
        phi = math.atan2(e[1], e[0])
        best, best_clear = None, g.r_d + 0.5 * g.d_s
        for yaw in phi + np.linspace(-math.pi, math.pi, 16, endpoint=False):
            xd = base_from_fixed_point(xf, yaw, g.d_cf)
            clear = float(self.grid.clearance(body_circles(xd, yaw, g)).min())
            if clear >= best_clear:
                best, best_clear = np.array([xd[0], xd[1], float(wrap_angle(yaw))]), clear
        return best
