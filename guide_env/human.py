"""The blind human: the paper's force-based standing/walking model, with a stochastic population.

The person walks where the rope pulls and avoids nothing. At every model step T the state
machine (paper, eq. q_{k+1}) runs on the felt force (the tension low-pass filtered and delayed
by the reaction time); while walking the speed along the rope is ``max(0, alpha*F + beta)``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from guide_env.config import HumanConfig

# The paper's two identified subjects (Fig. "F-v curves").
SUBJECT_1 = (0.0105, -0.0290)
SUBJECT_2 = (0.0278, 0.0444)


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


class HumanModel:
    """Advances the person's state at the control rate; decisions happen every step T."""

    def __init__(self, cfg: HumanConfig, params: HumanParams, control_dt: float, rng: np.random.Generator) -> None:
        self.cfg, self.p, self.dt, self.rng = cfg, params, control_dt, rng
        self.steps_per_decision = max(1, round(cfg.step_T / control_dt))
        delay_steps = round(params.reaction_delay / control_dt)
        self._felt_history: deque[float] = deque([0.0] * (delay_steps + 1), maxlen=delay_steps + 1)
        self.felt = 0.0
        self.q = 0
        self._F_prev_decision = 0.0
        self._tick = 0
        self._hesitate_until = -1.0
        self._heading_offset = 0.0
        self.walk_velocity = np.zeros(2)
        self.sway_phase = float(rng.uniform(0, 2 * math.pi))
        self.t = 0.0
        self.state_changes = 0
        # Sway moves the body, not the walked track the comfort metrics read. The body moves
        # with a step's sway velocity during the next step's physics, so the offset takes it
        # in one step later.
        self.sway_offset = np.zeros(2)
        self._sway_velocity_last = np.zeros(2)

    def step(self, tension: float, rope_dir: np.ndarray) -> np.ndarray:
        """Take the rope's tension (N) and unit direction (hand -> robot); return the body velocity."""
        a = self.dt / (self.cfg.felt_force_tau + self.dt)
        self.felt += a * (tension - self.felt)
        self._felt_history.append(self.felt)
        if self._tick % self.steps_per_decision == 0:
            self._decide(rope_dir)
        self._tick += 1
        self.t += self.dt
        return self.walk_velocity + self._sway_velocity(rope_dir)

    def _decide(self, rope_dir: np.ndarray) -> None:
        F_felt = self._felt_history[0]  # what the person reacts to, reaction_delay ago
        q_new = transition(self.q, F_felt, self._F_prev_decision, self.cfg.F_th, self.cfg.delta_F, self.cfg.step_T)
        self._F_prev_decision = F_felt
        if q_new == 1 and self.q == 0 and self.rng.random() < self.p.hesitation_prob:
            self._hesitate_until = self.t + self.p.hesitation_time
        if q_new != self.q:
            self.state_changes += 1
        self.q = q_new
        if self.q == 1 and self.t >= self._hesitate_until:
            # Heading noise is a slowly wandering offset, as a person's own drift would be.
            self._heading_offset = 0.7 * self._heading_offset + self.rng.normal(0.0, self.p.heading_noise)
            c, s = math.cos(self._heading_offset), math.sin(self._heading_offset)
            d = np.array([c * rope_dir[0] - s * rope_dir[1], s * rope_dir[0] + c * rope_dir[1]])
            speed = min(max(0.0, self.p.alpha * F_felt + self.p.beta), self.cfg.speed_max)
            self.walk_velocity = speed * d
        else:
            self.walk_velocity = np.zeros(2)

    def _sway_velocity(self, rope_dir: np.ndarray) -> np.ndarray:
        """Lateral body sway at half the step rate while walking (one sway cycle per two steps)."""
        self.sway_offset = self.sway_offset + self._sway_velocity_last * self.dt
        if self.q == 0 or self.p.sway == 0.0:
            v = np.zeros(2)
        else:
            w = math.pi * self.p.step_hz
            self.sway_phase += w * self.dt
            lateral = np.array([-rope_dir[1], rope_dir[0]])
            v = self.p.sway * w * math.cos(self.sway_phase) * lateral
        self._sway_velocity_last = v
        return v
