"""HumanRobotUKF: the single filter written for reading, the reference of the production filter.

Production runs ``guide_env.batched_ukf.BatchedHumanRobotUKF`` (N filters over a leading env
axis, N = 1 in the single env and on the robot) through the numba kernels of
``guide_env.ukf_kernels``. This module keeps the same filter for one env as plain, vectorised
NumPy: the model of ``guide_env.estimation`` (its docstring) as 15 Julier sigma points through
fx and hx, circular means and wrapped residuals, the force rule and the walking-dependent
process noise. tests/env/test_batched_ukf.py checks the batched kernels against it within
1e-9, and the reference against filterpy's Julier points. It is test code, not timed.

Implementation: predict and update are vectorised over all 15 sigma points. filterpy's
UnscentedKalmanFilter calls fx, the residuals and np.outer once per sigma point in Python; it
gives the same numbers to rounding, and filterpy supplies the Julier weights here.

Imported as ``ukf_reference`` by the tests next to it (pytest puts tests/env on sys.path, as
for tests/mpc/mpc_checks.py) and as ``tests.env.ukf_reference`` from the repo root.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from filterpy.kalman import JulierSigmaPoints

from guide_env.estimation import STATE_DIM, EstimatorParams
from guide_env.geometry import wrap_angle, wrap_float

_THETA = 4  # index of the robot yaw in the state


def force_rule(q: bool, f_next: float, f_prev: float, F_th: float, delta_F: float,
               step_T: float) -> bool:
    """The paper's transition equation q_{k+1} = delta(q_k, F_{k+1}, F_k)."""
    dF = f_next - f_prev
    if q:
        return dF >= -delta_F * step_T and f_prev >= F_th
    return dF >= delta_F * step_T or f_prev >= F_th


# --- models, vectorised over sigma points (rows) ---------------------------------------

def _circular_mean(sigmas: np.ndarray, wm: np.ndarray, angle_idx: tuple[int, ...]) -> np.ndarray:
    """Weighted mean of the rows of sigmas, circular in the columns angle_idx."""
    m = wm @ sigmas
    for i in angle_idx:
        m[i] = math.atan2(wm @ np.sin(sigmas[:, i]), wm @ np.cos(sigmas[:, i]))
    return m


def _residuals(sigmas: np.ndarray, mean: np.ndarray, angle_idx: tuple[int, ...]) -> np.ndarray:
    """Rows sigmas - mean, wrapped in the columns angle_idx."""
    d = sigmas - mean
    for i in angle_idx:
        d[:, i] = wrap_angle(d[:, i])
    return d


def _range_bearing(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dx, dy = s[:, 0] - s[:, 2], s[:, 1] - s[:, 3]
    return np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - s[:, _THETA])


def _h_full(s: np.ndarray) -> np.ndarray:
    z = np.empty((s.shape[0], 5))
    z[:, 0], z[:, 1] = _range_bearing(s)
    z[:, 2:5] = s[:, 2:5]
    return z


def _h_human(s: np.ndarray) -> np.ndarray:
    return np.column_stack(_range_bearing(s))


def _h_pose(s: np.ndarray) -> np.ndarray:
    return s[:, 2:5].copy()


# measurement layouts: model and the angle components of z
_MEASUREMENTS = {"full": (_h_full, (1, 4)), "human": (_h_human, (1,)), "pose": (_h_pose, (2,))}


class HumanRobotUKF:
    """UKF of (human position, robot pose, human velocity), the model of guide_env.estimation
    (its docstring); the single-env reference of BatchedHumanRobotUKF."""

    def __init__(self, params: EstimatorParams | None, x0: np.ndarray,
                 P0: np.ndarray | None = None, walking: bool = False) -> None:
        """params None means the defaults; x0, P0, walking as in reset()."""
        self.params = params if params is not None else EstimatorParams()
        points = JulierSigmaPoints(STATE_DIM, kappa=self.params.kappa)
        self._wm, self._wc = points.Wm, points.Wc
        self.reset(x0, P0, walking)

    # --- lifecycle ------------------------------------------------------------------

    def default_P0(self) -> np.ndarray:
        """Initial covariance: a human seen once, a localized robot, velocity unknown."""
        p = self.params
        return np.diag([0.1**2, 0.1**2, p.sigma_pos**2, p.sigma_pos**2, p.sigma_yaw**2,
                        p.sigma_v_walk**2, p.sigma_v_walk**2])

    def reset(self, x0: np.ndarray, P0: np.ndarray | None = None, walking: bool = False) -> None:
        """Restart from x0 (5,) with zero human velocity, or (7,)."""
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape not in ((5,), (STATE_DIM,)) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be 5 or 7 finite numbers, got {x0!r}")
        x = np.zeros(STATE_DIM)
        x[: x0.size] = x0
        x[_THETA] = wrap_float(float(x[_THETA]))
        P = self.default_P0() if P0 is None else np.asarray(P0, dtype=float)
        if P.shape != (STATE_DIM, STATE_DIM) or not np.all(np.isfinite(P)):
            raise ValueError(f"P0 must be a finite {STATE_DIM}x{STATE_DIM} matrix, got shape {P.shape}")
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            raise ValueError("P0 must be symmetric positive definite") from None
        self._x = x
        self._P = P.copy()
        self._q_force = bool(walking)
        self._force_filt: float | None = None
        self._force_sample = 0.0
        self._since_step = 0.0

    def set_human_params(self, alpha: float, beta: float) -> None:
        """Use identified force-model parameters (paper, Adaptive Parameter Estimation)."""
        if not (np.isfinite(alpha) and np.isfinite(beta)):
            raise ValueError(f"alpha and beta must be finite, got {alpha!r}, {beta!r}")
        self.params = replace(self.params, alpha=float(alpha), beta=float(beta))

    # --- filter ---------------------------------------------------------------------

    def _sigma_points(self) -> np.ndarray:
        """Julier points of (x, P) in filterpy's convention: x, x + U[k], x - U[k] with U'U =
        (n + kappa) P and theta wrapped. Drawn here because JulierSigmaPoints.sigma_points
        (scipy Cholesky, a Python loop calling the subtract per point) costs 3x as much."""
        n = STATE_DIM
        # numpy's lower factor L is the transpose of scipy's upper U, so U[k] = L[:, k]
        L = np.linalg.cholesky((n + self.params.kappa) * self._P)
        sigmas = np.empty((2 * n + 1, n))
        sigmas[0] = self._x
        sigmas[1 : n + 1] = self._x + L.T
        sigmas[n + 1 :] = self._x - L.T
        sigmas[1:, _THETA] = wrap_angle(sigmas[1:, _THETA])
        return sigmas

    def _fx(self, s: np.ndarray, dt: float, u: tuple[float, float, float], force: float,
            walking: bool) -> np.ndarray:
        """Process model applied to each row of the sigma points s."""
        p = self.params
        theta = s[:, _THETA]
        c, sn = np.cos(theta), np.sin(theta)
        if walking:
            rope_x = s[:, 2] - p.d_cf * c - s[:, 0]
            rope_y = s[:, 3] - p.d_cf * sn - s[:, 1]
            dist = np.hypot(rope_x, rope_y)
            taut = dist > 1e-6  # a rope of zero length has no direction: pull along the heading
            speed = max(0.0, p.alpha * force + p.beta)
            vm_x = speed * np.divide(rope_x, dist, out=c.copy(), where=taut)
            vm_y = speed * np.divide(rope_y, dist, out=sn.copy(), where=taut)
            d = p.discount_walking
        else:
            vm_x = vm_y = 0.0
            d = (1.0, 1.0, 1.0)
        a = math.exp(-dt / p.vel_tau)
        xn = np.empty_like(s)
        xn[:, 0:2] = s[:, 0:2] + s[:, 5:7] * dt
        xn[:, 5] = vm_x + a * (s[:, 5] - vm_x)
        xn[:, 6] = vm_y + a * (s[:, 6] - vm_y)
        xn[:, 2] = s[:, 2] + d[0] * (c * u[0] - sn * u[1]) * dt
        xn[:, 3] = s[:, 3] + d[1] * (sn * u[0] + c * u[1]) * dt
        xn[:, _THETA] = wrap_angle(theta + d[2] * u[2] * dt)
        return xn

    def _process_noise(self, dt: float, walking: bool) -> np.ndarray:
        """Diagonal of the per-step process noise covariance."""
        p = self.params
        sigma_v = p.sigma_v_walk if walking else p.sigma_v_stand
        var_v = sigma_v**2 * (1.0 - math.exp(-2.0 * dt / p.vel_tau))
        return np.array([p.q_human_pos**2 * dt, p.q_human_pos**2 * dt, p.q_robot_pos**2 * dt,
                         p.q_robot_pos**2 * dt, p.q_robot_yaw**2 * dt, var_v, var_v])

    def _update_force_rule(self, force: float, dt: float) -> None:
        p = self.params
        if self._force_filt is None:
            self._force_filt = force
            self._force_sample = force
            return
        k = 1.0 if p.force_tau == 0.0 else 1.0 - math.exp(-dt / p.force_tau)
        self._force_filt += k * (force - self._force_filt)
        self._since_step += dt
        if self._since_step >= p.step_T - 1e-9:
            self._since_step -= p.step_T
            self._q_force = force_rule(self._q_force, self._force_filt, self._force_sample,
                                       p.F_th, p.delta_F, p.step_T)
            self._force_sample = self._force_filt

    def predict(self, u_body: np.ndarray, force_magnitude: float, dt: float | None = None) -> None:
        """Propagate one step with the robot's body velocity u = (vx, vy, omega)
        (commanded or odometry) and the load-cell force magnitude (N)."""
        u = np.asarray(u_body, dtype=float).ravel()
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            raise ValueError(f"u_body must be 3 finite numbers (vx, vy, omega), got {u_body!r}")
        if not np.isfinite(force_magnitude):
            raise ValueError(f"force_magnitude must be finite, got {force_magnitude!r}")
        dt = self.params.dt if dt is None else float(dt)
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0, got {dt!r}")
        force = max(0.0, float(force_magnitude))  # a slack rope can read slightly negative
        self._update_force_rule(force, dt)
        u0, u1, u2 = u.tolist()  # floats: cheaper than numpy scalars in the products below
        sigmas = self._fx(self._sigma_points(), dt, (u0, u1, u2), force, self._q_force)
        self._x = _circular_mean(sigmas, self._wm, (_THETA,))
        res = _residuals(sigmas, self._x, (_THETA,))
        P = (res.T * self._wc) @ res
        P.flat[:: STATE_DIM + 1] += self._process_noise(dt, self._q_force)  # + Q (diagonal)
        self._P = 0.5 * (P + P.T)

    def update(self, range_bearing: tuple[float, float] | None,
               pose: tuple[float, float, float] | None) -> None:
        """Fuse a human detection (l, phi) and/or a localization (xd, yd, theta);
        None marks a missing part. With both None nothing happens."""
        p = self.params
        parts: list[np.ndarray] = []
        noise: list[float] = []
        if range_bearing is not None:
            rb = np.asarray(range_bearing, dtype=float).ravel()
            if rb.shape != (2,) or not np.all(np.isfinite(rb)) or rb[0] <= 0.0:
                raise ValueError(f"range_bearing must be (l > 0, phi) finite, got {range_bearing!r}")
            rb[1] = wrap_float(float(rb[1]))
            parts.append(rb)
            noise += [p.sigma_l**2, p.sigma_phi**2]
        if pose is not None:
            ps = np.asarray(pose, dtype=float).ravel()
            if ps.shape != (3,) or not np.all(np.isfinite(ps)):
                raise ValueError(f"pose must be 3 finite numbers (xd, yd, theta), got {pose!r}")
            ps[2] = wrap_float(float(ps[2]))
            parts.append(ps)
            noise += [p.sigma_pos**2, p.sigma_pos**2, p.sigma_yaw**2]
        if not parts:
            return
        kind = "full" if len(parts) == 2 else ("human" if range_bearing is not None else "pose")
        hx, z_angles = _MEASUREMENTS[kind]
        z = np.concatenate(parts)
        sigmas = self._sigma_points()  # of the current (x, P); sigma 0 is x itself
        sigmas_z = hx(sigmas)
        zp = _circular_mean(sigmas_z, self._wm, z_angles)
        dz = _residuals(sigmas_z, zp, z_angles)
        dx = _residuals(sigmas, self._x, (_THETA,))
        S = (dz.T * self._wc) @ dz
        S.flat[:: z.size + 1] += noise  # + R (diagonal)
        Pxz = (dx.T * self._wc) @ dz
        K = np.linalg.solve(S, Pxz.T).T  # K S = Pxz, S symmetric
        y = z - zp
        for i in z_angles:
            y[i] = wrap_float(float(y[i]))
        x = self._x + K @ y
        x[_THETA] = wrap_float(float(x[_THETA]))
        self._x = x
        P = self._P - K @ (S @ K.T)
        self._P = 0.5 * (P + P.T)

    # --- outputs --------------------------------------------------------------------

    @property
    def x(self) -> np.ndarray:
        """State (xh, yh, xd, yd, theta, vhx, vhy), a copy."""
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        """State covariance (7x7), a copy."""
        return self._P.copy()

    @property
    def human_position(self) -> np.ndarray:
        return self._x[0:2].copy()

    @property
    def human_velocity(self) -> np.ndarray:
        return self._x[5:7].copy()

    @property
    def robot_pose(self) -> np.ndarray:
        """(xd, yd, theta)."""
        return self._x[2:5].copy()

    @property
    def position_cov_human(self) -> np.ndarray:
        """2x2 covariance of the human position."""
        return self._P[0:2, 0:2].copy()

    @property
    def walking_by_force(self) -> bool:
        """The paper's force rule alone; this drives the process model."""
        return self._q_force

    @property
    def walking(self) -> bool:
        """Estimated walking: force rule or estimated speed >= walking_speed."""
        return self._q_force or math.hypot(self._x[5], self._x[6]) >= self.params.walking_speed
