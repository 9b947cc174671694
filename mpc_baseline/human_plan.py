"""Stage 1's data: the plan it returns, and what passes between the steps of a plan() call
(the start state, one schedule's solution, the warm start, the effort spent)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .human_nlp import NG, NV


def shift_rows(a: np.ndarray) -> np.ndarray:
    """Rows one step on (the first dropped, the last repeated), raveled."""
    return np.vstack([a[1:], a[-1:]]).ravel()


@dataclass
class HumanPlan:
    """Plan over k = 0..N (index 0: now). Forces act on the human, towards the robot."""

    F: np.ndarray  # (N+1, 2) force vectors; F[0] the measured one
    e_F: np.ndarray  # (N+1, 2) force (= rope) directions, defined also where F = 0
    l: np.ndarray  # (N+1,) distance human -> fixed point x^f
    theta: np.ndarray  # (N+1,) robot yaw (continuous from theta0)
    xh: np.ndarray  # (N+1, 2) human positions (exact roll-out of F and q)
    xd: np.ndarray  # (N+1, 2) robot centre positions
    q: np.ndarray  # (N+1,) 0 standing, 1 walking
    success: bool
    status: str
    iterations: int  # IPOPT iterations, all schedules tried
    solve_time_s: float  # wall time of the whole plan() call
    cost: float = float("nan")
    schedules_tried: int = 0
    horizon_s: float = 3.0  # N * T
    obstacles: np.ndarray | None = None  # (3, n_obstacles, 2) the map points planned against: human, robot circles, rope
    clearance: np.ndarray | None = None  # (3, n_obstacles) their clearances
    slack: np.ndarray | None = None  # (N+1,) m of clearance given up at each step (<= slack_max)

    def robot_reference(self, t0: float, M: int, T: float) -> np.ndarray:
        """Stage-2 reference (M+1, 3): robot (x, y, yaw) at t0 + kT after the plan's start,
        linearly interpolated, held at the horizon's end."""
        t_plan = np.arange(len(self.xd)) * (self.horizon_s / (len(self.xd) - 1))
        t = np.clip(t0 + T * np.arange(M + 1), 0.0, t_plan[-1])
        return np.column_stack([np.interp(t, t_plan, self.xd[:, 0]), np.interp(t, t_plan, self.xd[:, 1]),
                                np.interp(t, t_plan, self.theta)])


@dataclass(frozen=True)
class Start:
    """The state a plan starts from (k = 0, fixed in the NLP) and the walking law."""

    xh0: np.ndarray  # (2,) the human
    theta0: float  # the robot's yaw as measured ...
    th0: float  # ... and on the branch of the rope angle, so that |phi0 - th0| is the true angle
    F0: float  # N, the tension now
    phi0: float  # the rope's angle, human -> fixed point
    l0: float  # m, the rope's length
    q0: int  # 0 standing, 1 walking
    alpha: float
    beta: float

    @property
    def s0(self) -> np.ndarray:
        """The NLP's parameter s0: (F0, phi0, l0, theta0), theta0 on the rope angle's branch."""
        return np.array([self.F0, self.phi0, self.l0, self.th0])


@dataclass
class ScheduleSolution:
    """One schedule's NLP solved: the solution as IPOPT left it and its checks."""

    success: bool  # IPOPT succeeded (or stopped at its cap, feasible) and the rule gives the schedule
    status: str  # IPOPT's return status
    iterations: int
    cost: float
    w: np.ndarray  # (N, NV) decision variables, columns `Var`
    q: np.ndarray  # (N+1,) the schedule
    Fm: np.ndarray  # (N+1,) force magnitudes, F_0 included
    lam_x: np.ndarray  # (N * NV,) multipliers of the bounds ...
    lam_g: np.ndarray  # (N * NG,) ... and of the constraint rows
    slack: np.ndarray  # (N,) m of clearance given up at each step k = 1..N


@dataclass
class WarmStart:
    """The previous plan's solution, which starts the incumbent schedule's next solve."""

    w: np.ndarray  # (N, NV)
    q: np.ndarray  # (N+1,)
    lam_x: np.ndarray
    lam_g: np.ndarray

    def shifted(self) -> WarmStart:
        """One planner step on: every row moves up one, the last repeated."""
        N = len(self.w)
        return WarmStart(np.vstack([self.w[1:], self.w[-1:]]), np.concatenate([self.q[1:], self.q[-1:]]),
                         shift_rows(self.lam_x.reshape(N, NV)), shift_rows(self.lam_g.reshape(N, NG)))


@dataclass(frozen=True)
class Attempts:
    """What a plan() call spent: since ``t_start`` (perf_counter), IPOPT ``iterations`` over
    ``tries`` schedules."""

    t_start: float
    iterations: int
    tries: int
