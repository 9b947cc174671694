"""UKF of the human-robot state (paper, State Observation and Estimation).

State (7,), world frame, SI, radians:
    x = (xh, yh, xd, yd, theta, vhx, vhy)
the paper's 5-D state (human position, robot position, robot yaw) augmented with
the human's velocity. Why augment: the paper's walking model sets the human's
velocity to (alpha*F + beta) e_F exactly, so a 5-D filter can only report the
model's velocity, never the measured one, and it turns every model error (a
person slower than the fitted line, reaction delay, a step to the side) into
white position noise, which it is not: it is a velocity error that persists for
about a step. Here the velocity is a first-order Gauss-Markov process that
relaxes toward the paper's force model with time constant ``vel_tau``; its
stationary spread ``sigma_v_walk`` is the paper's "error of fitting the F-v
relationship". The force model keeps its role as the prior, while the
controllers get a velocity estimate backed by the detections, and the walking
flag can use it.

Process model per step dt (paper eqs. sys, sys1), with q the walking flag of
the force rule, F the load-cell magnitude and e_F the rope direction from the
human to the fixed point x^f = x^d - d_cf e_theta (taken from each sigma point):
    v_model = q * max(0, alpha*F + beta) * e_F
    v+      = v_model + a (v - v_model),  a = exp(-dt / vel_tau)
    x_h+    = x_h + v dt
    (x_d, y_d, theta)+ = (x_d, y_d, theta) + D R_z(theta) u dt
D = diag(discount_walking) while walking, identity while standing.

Measurements (paper eq. ob): z = (l, phi, xd, yd, theta), l and phi the range and
bearing of the human from the camera at x^d in the robot body frame, so
x^h = x^d + l (cos(theta+phi), sin(theta+phi)); phi is near +-pi (the human is
behind). Either part may be missing; with neither, the filter only predicts.

Standing/walking rule. The force rule is the paper's transition equation
delta(q_k, F_{k+1}, F_k), run every ``step_T`` (the human's step) on the load-cell
force low-pass filtered with ``force_tau`` (what the person feels); it drives the
process model. The exposed ``walking`` flag is the force rule OR an estimated
speed of at least ``walking_speed``: a person seen moving is walking whatever the
force says (e.g. still finishing a step after the force dropped). The speed does
not feed back into the process model, because the walking model's own
velocity alpha*F + beta could then keep the flag on below F_th.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Callable

import numpy as np
from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter
from scipy.stats import chi2

STATE_DIM = 7
_THETA = 4  # index of the robot yaw in the state


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass
class EstimatorParams:
    """Filter parameters. Noise terms named ``q_*`` are white-noise densities
    (per sqrt(s)), so the per-step process noise is q * sqrt(dt)."""

    dt: float = 0.05  # s, predict period (the control step)
    d_cf: float = 0.35  # m, robot centre to the rope's fixed point
    # human force model v = alpha*F + beta along the rope (midway between the paper's subjects)
    alpha: float = 0.019  # m/s per N
    beta: float = 0.008  # m/s
    # measurement noise
    sigma_l: float = 0.05  # m
    sigma_phi: float = 0.03  # rad
    sigma_pos: float = 0.02  # m, localization
    sigma_yaw: float = 0.01  # rad, localization
    # paper's transition equation
    F_th: float = 8.0  # N
    delta_F: float = 15.0  # N/s
    step_T: float = 0.2  # s
    force_tau: float = 0.1  # s, low-pass of the load cell before the rule
    walking_speed: float = 0.1  # m/s, estimated speed that counts as walking
    discount_walking: tuple[float, float, float] = (0.85, 0.85, 0.9)  # D while walking
    # human velocity: Gauss-Markov about the force model
    vel_tau: float = 0.5  # s, correlation time of the model error
    sigma_v_walk: float = 0.1  # m/s, stationary spread about the model while walking
    sigma_v_stand: float = 0.02  # m/s, sway while standing
    # process noise densities
    q_human_pos: float = 0.02  # m/sqrt(s)
    q_robot_pos: float = 0.03  # m/sqrt(s), robot velocity tracking error (beyond D)
    q_robot_yaw: float = 0.02  # rad/sqrt(s)
    kappa: float = 1.0  # Julier weights w0 = k/(n+k) (paper); > 0 keeps w0 positive for n = 7

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if not all(np.isfinite(v) for v in values):
                raise ValueError(f"EstimatorParams.{f.name} must be finite, got {value!r}")
        positive = ("dt", "sigma_l", "sigma_phi", "sigma_pos", "sigma_yaw", "step_T", "vel_tau",
                    "sigma_v_walk", "sigma_v_stand", "q_human_pos", "q_robot_pos", "q_robot_yaw",
                    "kappa")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"EstimatorParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("d_cf", "force_tau", "walking_speed", "F_th", "delta_F"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"EstimatorParams.{name} must be >= 0, got {getattr(self, name)!r}")
        if len(self.discount_walking) != 3:
            raise ValueError("EstimatorParams.discount_walking must have 3 entries (vx, vy, omega)")


def force_rule(q: bool, f_next: float, f_prev: float, F_th: float, delta_F: float,
               step_T: float) -> bool:
    """The paper's transition equation q_{k+1} = delta(q_k, F_{k+1}, F_k)."""
    dF = f_next - f_prev
    if q:
        return dF >= -delta_F * step_T and f_prev >= F_th
    return dF >= delta_F * step_T or f_prev >= F_th


def ellipse_axes(cov: np.ndarray, prob: float = 0.95) -> tuple[np.ndarray, float]:
    """Semi-axes (major, minor) in m and major-axis angle (rad) of the `prob`
    confidence ellipse of a 2-D Gaussian with covariance `cov`."""
    cov = np.asarray(cov, dtype=float)
    if cov.shape != (2, 2):
        raise ValueError(f"cov must be 2x2, got shape {cov.shape}")
    if not 0.0 < prob < 1.0:
        raise ValueError(f"prob must be in (0, 1), got {prob}")
    eigval, eigvec = np.linalg.eigh(0.5 * (cov + cov.T))
    eigval = np.clip(eigval[::-1], 0.0, None)
    semi = np.sqrt(chi2.ppf(prob, 2) * eigval)
    major = eigvec[:, 1]
    return semi, float(np.arctan2(major[1], major[0]))


# --- models --------------------------------------------------------------------------

def _residual_x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.subtract(a, b)
    d[_THETA] = wrap_angle(d[_THETA])
    return d


def _state_add(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    s = np.add(x, dx)
    s[_THETA] = wrap_angle(s[_THETA])
    return s


def _mean_fn(angle_idx: tuple[int, ...]) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Weighted mean of sigma points, circular for the components in angle_idx."""
    idx = list(angle_idx)

    def mean(sigmas: np.ndarray, wm: np.ndarray) -> np.ndarray:
        m = np.dot(wm, sigmas)
        m[idx] = np.arctan2(np.dot(wm, np.sin(sigmas[:, idx])), np.dot(wm, np.cos(sigmas[:, idx])))
        return m

    return mean


def _residual_fn(angle_idx: tuple[int, ...]) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    idx = list(angle_idx)

    def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = np.subtract(a, b)
        d[idx] = wrap_angle(d[idx])
        return d

    return residual


def _range_bearing(x: np.ndarray) -> tuple[float, float]:
    dx, dy = x[0] - x[2], x[1] - x[3]
    return float(np.hypot(dx, dy)), float(wrap_angle(np.arctan2(dy, dx) - x[_THETA]))


def _h_full(x: np.ndarray) -> np.ndarray:
    return np.array([*_range_bearing(x), x[2], x[3], x[_THETA]])


def _h_human(x: np.ndarray) -> np.ndarray:
    return np.array(_range_bearing(x))


def _h_pose(x: np.ndarray) -> np.ndarray:
    return np.array([x[2], x[3], x[_THETA]])


# measurement layouts: model, mean and residual (circular in the angle components of z)
_MEASUREMENTS = {
    kind: (h, _mean_fn(angles), _residual_fn(angles))
    for kind, h, angles in (("full", _h_full, (1, 4)), ("human", _h_human, (1,)),
                            ("pose", _h_pose, (2,)))
}


class HumanRobotUKF:
    """UKF of (human position, robot pose, human velocity); see the module docstring."""

    def __init__(self, params: EstimatorParams | None, x0: np.ndarray,
                 P0: np.ndarray | None = None, walking: bool = False) -> None:
        """params None means the defaults; x0, P0, walking as in reset()."""
        self.params = params if params is not None else EstimatorParams()
        points = JulierSigmaPoints(STATE_DIM, kappa=self.params.kappa, subtract=_residual_x)
        self._ukf = UnscentedKalmanFilter(
            dim_x=STATE_DIM, dim_z=5, dt=self.params.dt, hx=_h_full, fx=self._fx, points=points,
            x_mean_fn=_mean_fn((_THETA,)), residual_x=_residual_x, state_add=_state_add)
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
        x[_THETA] = wrap_angle(x[_THETA])
        P = self.default_P0() if P0 is None else np.asarray(P0, dtype=float)
        if P.shape != (STATE_DIM, STATE_DIM) or not np.all(np.isfinite(P)):
            raise ValueError(f"P0 must be a finite {STATE_DIM}x{STATE_DIM} matrix, got shape {P.shape}")
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            raise ValueError("P0 must be symmetric positive definite") from None
        self._ukf.x = x
        self._ukf.P = P.copy()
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

    def _fx(self, x: np.ndarray, dt: float, u: np.ndarray, force: float, walking: bool) -> np.ndarray:
        p = self.params
        c, s = np.cos(x[_THETA]), np.sin(x[_THETA])
        xn = x.copy()
        v = x[5:7]
        if walking:
            rope = np.array([x[2] - p.d_cf * c - x[0], x[3] - p.d_cf * s - x[1]])
            dist = np.hypot(rope[0], rope[1])
            e_f = rope / dist if dist > 1e-6 else np.array([c, s])
            v_model = max(0.0, p.alpha * force + p.beta) * e_f
            d = p.discount_walking
        else:
            v_model = np.zeros(2)
            d = (1.0, 1.0, 1.0)
        a = np.exp(-dt / p.vel_tau)
        xn[0:2] = x[0:2] + v * dt
        xn[5:7] = v_model + a * (v - v_model)
        xn[2] += d[0] * (c * u[0] - s * u[1]) * dt
        xn[3] += d[1] * (s * u[0] + c * u[1]) * dt
        xn[_THETA] = wrap_angle(x[_THETA] + d[2] * u[2] * dt)
        return xn

    def _process_noise(self, dt: float, walking: bool) -> np.ndarray:
        p = self.params
        sigma_v = p.sigma_v_walk if walking else p.sigma_v_stand
        var_v = sigma_v**2 * (1.0 - np.exp(-2.0 * dt / p.vel_tau))
        return np.diag([p.q_human_pos**2 * dt, p.q_human_pos**2 * dt, p.q_robot_pos**2 * dt,
                        p.q_robot_pos**2 * dt, p.q_robot_yaw**2 * dt, var_v, var_v])

    def _update_force_rule(self, force: float, dt: float) -> None:
        p = self.params
        if self._force_filt is None:
            self._force_filt = force
            self._force_sample = force
            return
        k = 1.0 if p.force_tau == 0.0 else 1.0 - np.exp(-dt / p.force_tau)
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
        self._ukf.Q = self._process_noise(dt, self._q_force)
        self._ukf.predict(dt=dt, u=u, force=force, walking=self._q_force)
        self._symmetrize()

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
            rb[1] = wrap_angle(rb[1])
            parts.append(rb)
            noise += [p.sigma_l**2, p.sigma_phi**2]
        if pose is not None:
            ps = np.asarray(pose, dtype=float).ravel()
            if ps.shape != (3,) or not np.all(np.isfinite(ps)):
                raise ValueError(f"pose must be 3 finite numbers (xd, yd, theta), got {pose!r}")
            ps[2] = wrap_angle(ps[2])
            parts.append(ps)
            noise += [p.sigma_pos**2, p.sigma_pos**2, p.sigma_yaw**2]
        if not parts:
            return
        ukf = self._ukf
        kind = "full" if len(parts) == 2 else ("human" if range_bearing is not None else "pose")
        hx, ukf.z_mean, ukf.residual_z = _MEASUREMENTS[kind]
        # redraw: filterpy reuses the sigma points of the last predict, stale after an update
        ukf.sigmas_f = ukf.points_fn.sigma_points(ukf.x, ukf.P)
        ukf.update(np.concatenate(parts), R=np.diag(noise), hx=hx)
        self._symmetrize()

    def _symmetrize(self) -> None:
        self._ukf.P = 0.5 * (self._ukf.P + self._ukf.P.T)

    # --- outputs --------------------------------------------------------------------

    @property
    def x(self) -> np.ndarray:
        """State (xh, yh, xd, yd, theta, vhx, vhy), a copy."""
        return self._ukf.x.copy()

    @property
    def P(self) -> np.ndarray:
        """State covariance (7x7), a copy."""
        return self._ukf.P.copy()

    @property
    def human_position(self) -> np.ndarray:
        return self._ukf.x[0:2].copy()

    @property
    def human_velocity(self) -> np.ndarray:
        return self._ukf.x[5:7].copy()

    @property
    def robot_pose(self) -> np.ndarray:
        """(xd, yd, theta)."""
        return self._ukf.x[2:5].copy()

    @property
    def position_cov_human(self) -> np.ndarray:
        """2x2 covariance of the human position (for ellipse_axes)."""
        return self._ukf.P[0:2, 0:2].copy()

    @property
    def walking_by_force(self) -> bool:
        """The paper's force rule alone; this drives the process model."""
        return self._q_force

    @property
    def walking(self) -> bool:
        """Estimated walking: force rule or estimated speed >= walking_speed."""
        return self._q_force or bool(np.hypot(*self._ukf.x[5:7]) >= self.params.walking_speed)
