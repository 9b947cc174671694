"""The traction chain: a thin string of reel length s in series with an elastic rope.

With d the planar distance from the robot's fixed point to the hand, the tension is
``F = K * max(0, d - s - L0)`` plus damping while taut; it pulls the two ends toward each other.
In ``fcd`` mode a PI force loop drives the reel at ``loop_hz`` with speed and travel limits;
``hold`` locks the reel (the paper's "FCD disabled"). ``elastic`` and ``inelastic`` keep s fixed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from guide_env.config import FcdConfig, RopeConfig


def rope_tension(distance: float, distance_rate: float, string_length: float, K: float, L0: float, damping: float) -> float:
    """Tension (N, >= 0) of the string+rope chain; a slack rope pulls with zero force."""
    stretch = distance - string_length - L0
    if stretch <= 0.0:
        return 0.0
    return max(0.0, K * stretch + damping * distance_rate)


def rope_forces(p_robot: tuple[float, float], p_hand: tuple[float, float], tension: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Equal and opposite planar forces (on the robot's fixed point, on the hand)."""
    dx, dy = p_hand[0] - p_robot[0], p_hand[1] - p_robot[1]
    d = math.hypot(dx, dy)
    if d < 1e-9 or tension == 0.0:
        return (0.0, 0.0), (0.0, 0.0)
    ux, uy = dx / d, dy / d
    return (tension * ux, tension * uy), (-tension * ux, -tension * uy)


@dataclass
class TractionState:
    string_length: float
    reel_speed: float = 0.0
    integral: float = 0.0
    tension: float = 0.0
    measured: float = 0.0


class Traction:
    """String, rope and reel; ``substep`` advances them by one physics step."""

    def __init__(self, mode: str, rope: RopeConfig, fcd: FcdConfig, physics_dt: float) -> None:
        self.mode, self.rope, self.fcd, self.dt = mode, rope, fcd, physics_dt
        self.K = rope.inelastic_K if mode == "inelastic" else rope.K
        self.damping = rope.inelastic_damping if mode == "inelastic" else rope.damping
        self.loop_every = max(1, round(1.0 / (fcd.loop_hz * physics_dt)))
        self.hold = fcd.hold
        self.command = 0.0
        self.state = TractionState(rope.string_length)
        self._tick = 0
        # An external FCD that owns the reel (deploy's hardware-in-the-loop): called at the loop
        # rate with (true tension N, loop period s), returns the string length; replaces the PI loop.
        self.external: Callable[[float, float], float] | None = None

    def reset(self, string_length: float | None = None) -> None:
        s = self.rope.string_length if string_length is None else string_length
        if self.mode == "fcd":
            s = min(max(s, self.fcd.s_min), self.fcd.s_max)
        self.state = TractionState(s)
        self.command = 0.0
        self._tick = 0

    @property
    def reel_active(self) -> bool:
        return self.mode == "fcd" and not self.hold

    def substep(self, distance: float, distance_rate: float, measure) -> float:
        """Advance one physics step; ``measure(true_tension)`` is the load cell, read at the loop rate."""
        st = self.state
        st.tension = rope_tension(distance, distance_rate, st.string_length, self.K, self.rope.L0, self.damping)
        if self._tick % self.loop_every == 0:
            st.measured = measure(st.tension)
            if self.external is not None:
                st.string_length = self.external(st.tension, self.loop_every * self.dt)
            elif self.reel_active:
                self._force_loop(st.measured)
        self._tick += 1
        if self.reel_active and st.reel_speed != 0.0:
            s = st.string_length + st.reel_speed * self.dt
            st.string_length = min(max(s, self.fcd.s_min), self.fcd.s_max)
        return st.tension

    def _force_loop(self, measured: float) -> None:
        # Reeling in (s decreasing) stretches the rope and raises the force.
        st, f = self.state, self.fcd
        error = self.command - measured
        loop_dt = self.loop_every * self.dt
        speed = -(f.kp * error + f.ki * (st.integral + error * loop_dt))
        at_travel_limit = (speed < 0 and st.string_length <= f.s_min) or (speed > 0 and st.string_length >= f.s_max)
        if abs(speed) <= f.reel_speed_max and not at_travel_limit:
            st.integral += error * loop_dt  # anti-windup: integrate only while unsaturated
        st.reel_speed = min(max(speed, -f.reel_speed_max), f.reel_speed_max)
