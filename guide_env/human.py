"""The blind human: the paper's force-based standing/walking model, with a stochastic population.

The person walks where the rope pulls and avoids nothing. At every model step T the state
machine (paper, eq. q_{k+1}) runs on the felt force (the tension low-pass filtered and delayed
by the reaction time); while walking the speed along the rope is ``max(0, alpha*F + beta)``,
with a wandering heading offset, hesitating now and then on starting, swaying sideways at half
the step rate. :class:`HumanBatch` advances N people at once, one per env: each is drawn at
reset from that env's own random stream (:meth:`HumanParams.sample`), and the noise of their
decisions comes in per step from the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from guide_env.config import HumanConfig

# The paper's two identified subjects (Fig. "F-v curves").
SUBJECT_1 = (0.0105, -0.0290)
SUBJECT_2 = (0.0278, 0.0444)


@njit(cache=True)
def transition(q: int, F_next: float, F_now: float, F_th: float, delta_F: float, T: float) -> int:
    """The paper's standing(0)/walking(1) transition delta(q_k, F_{k+1}, F_k), exactly as printed."""
    dF = F_next - F_now
    if q == 0:
        return 1 if (dF >= delta_F * T or F_now >= F_th) else 0
    return 1 if (dF >= -delta_F * T and F_now >= F_th) else 0


@dataclass(frozen=True)
class HumanParams:
    alpha: float
    beta: float
    step_hz: float
    reaction_delay: float
    heading_noise: float
    sway: float
    hesitation_prob: float
    hesitation_time: float

    @staticmethod
    def paper() -> "HumanParams":
        """A deterministic person midway between the paper's subjects, with no noise."""
        return HumanParams(
            alpha=0.5 * (SUBJECT_1[0] + SUBJECT_2[0]),
            beta=0.5 * (SUBJECT_1[1] + SUBJECT_2[1]),
            step_hz=1.8, reaction_delay=0.2, heading_noise=0.0, sway=0.0,
            hesitation_prob=0.0, hesitation_time=0.0,
        )

    @staticmethod
    def sample(cfg: HumanConfig, rng: np.random.Generator) -> "HumanParams":
        mix = rng.uniform(*cfg.subject_mix)
        u = lambda r: float(rng.uniform(r[0], r[1]))  # noqa: E731
        return HumanParams(
            alpha=float(max(0.004, SUBJECT_1[0] + mix * (SUBJECT_2[0] - SUBJECT_1[0]) + rng.normal(0, cfg.alpha_noise))),
            beta=float(SUBJECT_1[1] + mix * (SUBJECT_2[1] - SUBJECT_1[1]) + rng.normal(0, cfg.beta_noise)),
            step_hz=u(cfg.step_hz), reaction_delay=u(cfg.reaction_delay), heading_noise=u(cfg.heading_noise),
            sway=u(cfg.sway), hesitation_prob=u(cfg.hesitation_prob), hesitation_time=u(cfg.hesitation_time),
        )


_FIELDS = ("alpha", "beta", "step_hz", "reaction_delay", "heading_noise", "sway", "hesitation_prob", "hesitation_time")


class HumanBatch:
    """N people advanced at the control rate ``control_dt``; decisions every step_T."""

    def __init__(self, cfg: HumanConfig, control_dt: float, n: int) -> None:
        self.cfg, self.dt, self.n = cfg, control_dt, n
        self.steps_per_decision = max(1, round(cfg.step_T / control_dt))
        self.max_delay = round(max(cfg.reaction_delay[1], 0.2) / control_dt)  # 0.2 s: HumanParams.paper()
        self.params = {k: np.zeros(n) for k in _FIELDS}
        self.delay = np.zeros(n, dtype=np.int64)
        self.felt_history = np.zeros((n, self.max_delay + 1))  # a ring: the newest at head
        self.head = np.zeros(n, dtype=np.int64)
        self.felt = np.zeros(n)
        self.q = np.zeros(n, dtype=np.int64)
        self.F_prev_decision = np.zeros(n)
        self.tick = np.zeros(n, dtype=np.int64)
        self.t = np.zeros(n)
        self.hesitate_until = np.zeros(n)
        self.heading_offset = np.zeros(n)
        self.walk_velocity = np.zeros((n, 2))
        self.sway_phase = np.zeros(n)
        self.sway_offset = np.zeros((n, 2))
        self.sway_velocity_last = np.zeros((n, 2))

    def reset(self, idx: np.ndarray, people: list[HumanParams], sway_phase: np.ndarray) -> None:
        """New people in envs ``idx``, standing, at sway phases (k,) drawn by the caller."""
        for k in _FIELDS:
            self.params[k][idx] = [getattr(p, k) for p in people]
        delay = np.round(self.params["reaction_delay"][idx] / self.dt).astype(np.int64)
        if (delay > self.max_delay).any():
            raise ValueError(f"reaction_delay {self.params['reaction_delay'][idx].max():g} s is beyond the config's "
                             f"human.reaction_delay range (at most {self.max_delay * self.dt:g} s); widen the range")
        self.delay[idx] = delay
        for a in (self.felt_history, self.head, self.felt, self.q, self.F_prev_decision, self.tick, self.t, self.heading_offset,
                  self.walk_velocity, self.sway_offset, self.sway_velocity_last):
            a[idx] = 0
        self.hesitate_until[idx] = -1.0
        self.sway_phase[idx] = sway_phase

    def step(self, tension: np.ndarray, rope_dir: np.ndarray, heading_normal: np.ndarray,
             hesitation_uniform: np.ndarray) -> np.ndarray:
        """Take each rope's tension (N,) and unit direction hand -> robot (N, 2), and this
        step's noise (a standard normal and a uniform per env); return the body velocities (N, 2)."""
        c, p = self.cfg, self.params
        velocity = np.empty((self.n, 2))
        _step(self.felt, self.felt_history, self.head, self.delay, self.q, self.F_prev_decision, self.tick, self.t,
              self.hesitate_until, self.heading_offset, self.walk_velocity, self.sway_phase, self.sway_offset,
              self.sway_velocity_last, p["alpha"], p["beta"], p["step_hz"], p["heading_noise"], p["sway"],
              p["hesitation_prob"], p["hesitation_time"], np.asarray(tension, dtype=float), np.asarray(rope_dir, dtype=float),
              np.asarray(heading_normal, dtype=float), np.asarray(hesitation_uniform, dtype=float),
              np.array([self.dt, c.felt_force_tau, c.F_th, c.delta_F, c.step_T, c.speed_max]), self.steps_per_decision,
              velocity)
        return velocity


@njit(cache=True)
def _step(felt, history, head, delay, q, F_prev, tick, t, hesitate_until, heading_offset, walk_velocity, sway_phase,
          sway_offset, sway_velocity_last, alpha, beta, step_hz, heading_noise, sway, hesitation_prob, hesitation_time,
          tension, rope_dir, normal, uniform, consts, steps_per_decision, velocity):  # pragma: no cover - compiled
    """One control step of every person, fused."""
    dt, tau, F_th, delta_F, T, speed_max = consts
    size = history.shape[1]
    for i in range(felt.shape[0]):
        felt[i] += dt / (tau + dt) * (tension[i] - felt[i])
        head[i] = (head[i] + 1) % size
        history[i, head[i]] = felt[i]
        ux, uy = rope_dir[i, 0], rope_dir[i, 1]
        if tick[i] % steps_per_decision == 0:
            F = history[i, (head[i] - delay[i]) % size]  # what the person reacts to, reaction_delay ago
            q_new = transition(q[i], F, F_prev[i], F_th, delta_F, T)
            F_prev[i] = F
            if q_new == 1 and q[i] == 0 and uniform[i] < hesitation_prob[i]:
                hesitate_until[i] = t[i] + hesitation_time[i]
            q[i] = q_new
            if q_new == 1 and t[i] >= hesitate_until[i]:
                # Heading noise is a slowly wandering offset, as a person's own drift would be.
                heading_offset[i] = 0.7 * heading_offset[i] + normal[i] * heading_noise[i]
                co, so = math.cos(heading_offset[i]), math.sin(heading_offset[i])
                speed = min(max(0.0, alpha[i] * F + beta[i]), speed_max)
                walk_velocity[i, 0] = speed * (co * ux - so * uy)
                walk_velocity[i, 1] = speed * (so * ux + co * uy)
            else:
                walk_velocity[i, 0] = 0.0
                walk_velocity[i, 1] = 0.0
        tick[i] += 1
        t[i] += dt
        # Sway: lateral, at half the step rate while walking (one cycle per two steps); the body
        # moves with a step's sway velocity during the next step, so the offset takes it then.
        sway_offset[i, 0] += sway_velocity_last[i, 0] * dt
        sway_offset[i, 1] += sway_velocity_last[i, 1] * dt
        vx = vy = 0.0
        if q[i] == 1 and sway[i] != 0.0:
            w = math.pi * step_hz[i]
            sway_phase[i] += w * dt
            a = sway[i] * w * math.cos(sway_phase[i])
            vx, vy = -a * uy, a * ux
        sway_velocity_last[i, 0], sway_velocity_last[i, 1] = vx, vy
        velocity[i, 0] = walk_velocity[i, 0] + vx
        velocity[i, 1] = walk_velocity[i, 1] + vy
