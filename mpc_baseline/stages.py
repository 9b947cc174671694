"""Both stages as the controller runs them: built once per parameter set and process, stage 1's
parameters set from the env's rope and reel, and stage 2 against the map and the person."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .loop_params import GuidanceParams
from .params import HumanPlannerParams, MPCConfig
from .robot_mpc import RobotMPC
from .route import MapPoints
from .solver import require

_SOLVERS: dict[tuple[type, object], Any] = {}


def cached_solver(cls: type, params: object) -> Any:
    """One solver per class, parameter set and process (building an NLP costs ~1 s; episodes
    reuse it), reset for a new episode."""
    key = (cls, params)
    if key not in _SOLVERS:
        _SOLVERS[key] = cls(params)
    solver = _SOLVERS[key]
    solver.reset()
    return solver


def planner_params(config: MPCConfig, cfg, guidance: GuidanceParams) -> HumanPlannerParams:
    """Stage 1's parameters for the env config ``cfg``: its comfort limit F_max, and rope lengths
    the traction mode can give."""
    hp = dataclasses.replace(config.human, F_max=cfg.human.F_max)  # the env's comfort limit
    if cfg.traction == "fcd":
        # l = s + L0 + F/K with the reel's travel s in [s_min, s_max] for every planned F
        # (a margin keeps the reel off its stops): the yaml's 0.9..1.6 m asks the reel for more
        m, rope, fcd = guidance.reel_margin, cfg.rope, cfg.fcd
        l_min = max(hp.l_min, fcd.s_min + m + rope.L0 + hp.F_max / rope.K)
        l_max = min(hp.l_max, fcd.s_max - m + rope.L0 + hp.F_min / rope.K)
        return dataclasses.replace(hp, K=rope.K, l_min=l_min, l_max=max(l_max, l_min + 0.05))
    K = cfg.rope.inelastic_K if cfg.traction == "inelastic" else cfg.rope.K
    L = cfg.rope.string_length + cfg.rope.L0
    return dataclasses.replace(hp, K=K, l_min=L + hp.F_min / K, l_max=L + hp.F_max / K, w_l=guidance.fixed_rope_w_l)


class RobotStage:
    """Stage 2 (``mpc``) against the map near the robot and a ring round the estimated person;
    every solve's wall time goes to ``timing``."""

    def __init__(self, mpc: RobotMPC, points: MapPoints, timing: list[float]) -> None:
        self.mpc, self.points, self.timing = mpc, points, timing
        self.params = mpc.params

    def inputs(self, pose: np.ndarray, ref: np.ndarray, human: np.ndarray, walking: bool,
               u_prev: np.ndarray) -> np.ndarray:
        """Body velocities (M, 3) tracking ``ref`` (M+1, 3) from ``pose``, the command now
        ``u_prev``; PlanFailed if the solve fails."""
        rp = self.mpc.solve(pose, ref, self.points.for_robot(pose, human), walking, u_prev=u_prev)
        self.timing.append(rp.solve_time_s)
        return require(rp).u

    def reset(self) -> None:
        """Forget the warm start."""
        self.mpc.reset()
