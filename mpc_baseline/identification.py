"""Adaptive identification of the force-velocity law v = alpha F + beta
(paper, Force-Based Human Motion Model 4).

The manoeuvre ramps the rope tension slowly through the walking range (`force_reference`)
once the person walks. The fit (`fit_displacement`) is on the law integrated: the distance the
person walked along the path against the impulse of the lagged force and time. The paper
low-passes and differentiates the positions instead; the estimated positions' noise and the
UKF's prior-built walking model then bias and scatter the speed (alpha 10-30 % off in the
simulator), while the integral form needs no differentiation.

`IdentificationManoeuvre` runs the manoeuvre (FCD traction only: the FCD holds the reference
while the robot follows the reference path at the prior's speed, a PI on the reel's travel
keeping the reel mid-travel) and fits its log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from guide_env.geometry import wrap_angle
from guide_env.maps import OccupancyGrid

from .params import IdentificationParams, RobotMPCParams, default_mpc_config
from .route import Route


def force_reference(t: np.ndarray | float, ramp_from: float | None = None,
                    params: IdentificationParams | None = None) -> np.ndarray:
    """Tension reference F_ref(t) of the manoeuvre: from 0 at F_start_rate up to F_start while the
    person starts walking; from ``ramp_from`` (s, once they walk steadily) at F_rate up to F_end."""
    p = params or default_mpc_config().identification
    t = np.asarray(t, dtype=float)
    if np.any(t < 0):
        raise ValueError("t: the manoeuvre starts at t = 0; negative times given")
    if ramp_from is None:
        return np.minimum(p.F_start_rate * t, p.F_start)
    return np.clip(p.F_start + p.F_rate * (t - ramp_from), p.F_start, p.F_end)


def _check_times(t: np.ndarray) -> float:
    dt = np.diff(t)
    if t.ndim != 1 or len(t) < 20 or np.any(dt <= 0) or np.ptp(dt) > 1e-6 * max(dt.mean(), 1e-12) + 1e-9:
        raise ValueError("t: need at least 20 strictly increasing, uniformly spaced samples (resample first)")
    return float(dt.mean())


def fit_displacement(t: np.ndarray, force: np.ndarray, distance: np.ndarray, lags: tuple[float, float],
                     params: IdentificationParams | None = None) -> tuple[float, float, float, float]:
    """Fit the walked distance d(t) = d0 + alpha int F(t' - lag) dt' + beta t (the force-velocity
    law integrated: no differentiation of noisy positions) over samples of steady walking;
    the lag in [lags[0], lags[1]] (s) of the smallest residual. Returns (alpha, beta, residual
    std (m), lag)."""
    t, force, distance = (np.asarray(a, dtype=float) for a in (t, force, distance))
    if force.shape != t.shape or distance.shape != t.shape:
        raise ValueError(f"t, force, distance: expected equal 1-D shapes, got {t.shape}, {force.shape}, {distance.shape}")
    for name, a in (("t", t), ("force", force), ("distance", distance)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    dt = _check_times(t)
    if not 0 <= lags[0] <= lags[1]:
        raise ValueError(f"lags: expected 0 <= low <= high, got {lags}")
    best: tuple[float, float, float, float] | None = None
    for k in range(int(round(lags[0] / dt)), int(round(lags[1] / dt)) + 1):
        F = np.concatenate([np.full(k, force[0]), force[: len(force) - k]])  # F(t - lag)
        impulse = np.concatenate([[0.0], np.cumsum(0.5 * (F[1:] + F[:-1]) * dt)])
        A = np.column_stack([np.ones_like(t), impulse, t - t[0]])
        coef = np.linalg.lstsq(A, distance, rcond=None)[0]
        res = float(np.std(distance - A @ coef, ddof=3))
        alpha, beta = coef[1], coef[2]
        if best is None or res < best[2]:
            best = (float(alpha), float(beta), res, k * dt)
    if np.ptp(force) < 1.0:
        raise ValueError("force: too narrow a force range to fit (run the manoeuvre longer)")
    assert best is not None
    return best


@dataclass(frozen=True)
class Identified:
    """The fitted law v = alpha F + beta (m/(s N), m/s) and the force-to-speed lag (s)."""

    alpha: float
    beta: float
    lag: float


class IdentificationManoeuvre:
    """The manoeuvre, one control step (``dt``) at a time, on ``route``; ``s_mid`` the reel's
    mid-travel (m), ``robot`` stage 2's velocity limits."""

    def __init__(self, params: IdentificationParams, route: Route, grid: OccupancyGrid, robot: RobotMPCParams,
                 dt: float, s_mid: float) -> None:
        self.params, self.route, self.grid, self.robot, self.dt, self.s_mid = params, route, grid, robot, dt, s_mid
        self.log: dict[str, list] = {"t": [], "force": [], "s": []}  # the fit's samples
        self.vx = 0.0  # m/s, the robot's forward speed
        self.integral = 0.0  # m/s, the PI's integral term
        self.hold_from: float | None = None  # s, when F_ref reached F_end
        self.ramp_from: float | None = None  # s, when F_ref starts ramping
        self.walk_time = 0.0  # s the UKF has said walking, without a break

    def step(self, t: float, pose: np.ndarray, human: np.ndarray, force: float, walking: bool,
             string_length: float) -> np.ndarray | None:
        """The command (vx, vy, omega, F_cmd) at time t; None once the manoeuvre has ended."""
        ip, r, route = self.params, self.robot, self.route
        c, s = math.cos(pose[2]), math.sin(pose[2])
        s_h = route.follow(human)
        if self.ramp_from is not None:  # steady walking: the samples of the fit
            for key, value in (("t", t), ("force", force), ("s", s_h)):
                self.log[key].append(value)
        s_robot = route.path.project(pose[:2], hint_s=s_h + 1.4)
        self.walk_time = self.walk_time + self.dt if walking else 0.0
        if self.ramp_from is None and self.walk_time >= ip.settle_time and force_reference(t, None, ip) >= ip.F_start:
            self.ramp_from = t
        F_ref = float(force_reference(t, self.ramp_from, ip))
        if F_ref >= ip.F_end and self.hold_from is None:
            self.hold_from = t
        if (t >= ip.max_time or (self.hold_from is not None and t - self.hold_from >= ip.hold_time)
                or self.ends_ahead(s_robot, self.vx)):
            return None
        # the FCD holds F_ref; the robot walks at the prior's speed for F_ref, corrected by a PI
        # on the reel's travel off mid-travel
        err = string_length - self.s_mid
        self.integral -= ip.reel_integral_gain * err * self.dt
        self.vx = float(np.clip(ip.alpha * F_ref + ip.beta - ip.reel_gain * err + self.integral, 0.0, r.vx_max))
        # follow the path: heading to a point ahead, lateral offset corrected by vy
        aim = route.path.point_beyond(s_robot + 0.6) - pose[:2]
        heading = math.atan2(aim[1], aim[0])
        near = route.path.point_beyond(s_robot) - pose[:2]
        lateral = -s * near[0] + c * near[1]
        yaw_err = float(wrap_angle(heading - pose[2]))
        vy = float(np.clip(ip.lateral_gain * lateral, -r.vy_max, r.vy_max))
        w = float(np.clip(ip.yaw_gain * yaw_err, -r.omega_max, r.omega_max))
        return np.array([self.vx, vy, w, F_ref])

    def ends_ahead(self, s_robot: float, speed: float) -> bool:
        """The path turns within the next 2 s of travel plus a metre, or ends there, or the
        person's path up to there passes a place narrower than a 1.0 m corridor: a person walks
        the rope's line, not the path, which can meet a door jamb before the shield (which the
        controller runs during the manoeuvre too) can stop them."""
        ip, path = self.params, self.route.path
        ahead = 2.0 * speed + 1.0
        s = np.linspace(s_robot, s_robot + ahead, 6)
        pts = np.array([path.point_beyond(v) for v in s])
        d = np.diff(pts, axis=0)
        h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        walk = np.array([path.point_beyond(v) for v in np.arange(self.route.s_h, s_robot + ahead, 0.1)])
        narrow = len(walk) > 0 and float(self.grid.clearance(walk).min()) < ip.clearance_min
        return bool(np.ptp(h) > ip.turn_limit) or narrow or s_robot + ahead > path.length + 1.5

    def fit(self) -> Identified | None:
        """The law fitted to the log; None if the log is too short (a turn came early, or the
        person never walked steadily) or the fit lies outside alpha_range, beta_range."""
        ip = self.params
        log = {k: np.asarray(v, dtype=float) for k, v in self.log.items()}
        try:
            alpha, beta, _, lag = fit_displacement(log["t"], log["force"], log["s"], ip.lags, ip)
        except ValueError:
            return None
        if not (ip.alpha_range[0] <= alpha <= ip.alpha_range[1] and ip.beta_range[0] <= beta <= ip.beta_range[1]):
            return None
        return Identified(alpha, beta, lag)
