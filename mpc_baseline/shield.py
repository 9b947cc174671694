"""The MPC's shield: a walking person heading into a wall is stopped at once.

Stage 1 plans against a few map points near its guess and is checked on the whole map, but
the person walks the estimated rope line with a reaction delay, not the plan. When their
estimated track over the shield's horizon enters the wall margin while nearing the wall (by
``approach``: a track along a wall, as in a 1.0 m corridor, only wobbles by the estimate's
noise), or the track reaches the wall itself, the controller drops the force (the transition
rule's jerk stops them at their next step) and the safe stop begins. The distance to the wall
is continuous (`OccupancyGrid.wall_distance`): the grid's per-cell clearance steps by 5 cm,
more than the margin.
"""

from __future__ import annotations

import math

import numpy as np

from guide_env.maps import OccupancyGrid

from .loop_params import ShieldParams
from .params import default_mpc_config


class Shield:
    """The shield's test for a person of radius ``r_h`` on ``grid``."""

    def __init__(self, grid: OccupancyGrid, r_h: float, params: ShieldParams | None = None) -> None:
        self.grid, self.r_h = grid, r_h
        self.params = params or default_mpc_config().shield

    def trips(self, human: np.ndarray, pose: np.ndarray, velocity: np.ndarray) -> bool:
        """The person at ``human`` with the estimated velocity ``velocity`` (robot frame, the
        observation's human_velocity) comes within r_h + margin of a wall over the horizon,
        nearing it by ``approach`` or more, or reaches the wall (within r_h) nearing it at all."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        vb = np.asarray(velocity, dtype=float)
        v = np.array([c * vb[0] - s * vb[1], s * vb[0] + c * vb[1]])
        track = human + np.linspace(0.0, self.params.horizon, 6)[:, None] * v
        clear = self.grid.wall_distance(track)
        nearing = clear[0] - clear[-1]
        if clear.min() < self.r_h and nearing > 0:  # the track reaches the wall, however slowly
            return True
        return bool(clear.min() < self.r_h + self.params.margin and nearing >= self.params.approach)
