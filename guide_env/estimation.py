"""The UKF's model of the human-robot state (paper, State Observation and Estimation).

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
process model. Walking stays walking while F_k >= F_th and F_{k+1} - F_k >=
-delta_F step_T; standing starts walking once F_{k+1} - F_k >= delta_F step_T or
F_k >= F_th. The exposed ``walking`` flag is the force rule OR an estimated
speed of at least ``walking_speed``: a person seen moving is walking whatever the
force says (e.g. still finishing a step after the force dropped). The speed does
not feed back into the process model, because the walking model's own
velocity alpha*F + beta could then keep the flag on below F_th.

Implementation: this module holds the model's parameters (EstimatorParams) and the state's
size; the filter runs in guide_env/batched_ukf.py (BatchedHumanRobotUKF, N filters over a
leading env axis, N = 1 in the single env and on the robot) through the numba kernels of
guide_env/ukf_kernels.py, which also hold the force rule. tests/env/ukf_reference.py keeps the
single filter written for reading, the reference the kernels are checked against.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

STATE_DIM = 7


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
