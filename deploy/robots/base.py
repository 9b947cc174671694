"""The one interface every robot adapter (laikago, go1, sim) implements."""

from __future__ import annotations

import math
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

from guide_env.geometry import wrap_float

Clock = Callable[[], float]


@dataclass(frozen=True)
class RobotState:
    """Planar pose and body-frame velocity of the robot.

    x, y [m], yaw [rad]: odometry frame (each adapter documents its origin).
    vx, vy [m/s], yaw_rate [rad/s]: body frame (x forward, y left, z up).
    stamp [s]: when the adapter received this state, on the adapter's clock.
    """

    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    yaw_rate: float
    stamp: float


class RobotError(RuntimeError):
    """The link to the robot failed; the robot must be treated as uncontrolled."""


class Robot(ABC):
    """Body-velocity interface to a legged robot.

    ``with make_robot(...) as robot:`` stops and closes the robot on leaving,
    whatever the reason.
    """

    @abstractmethod
    def send_velocity(self, vx: float, vy: float, yaw_rate: float) -> None:
        """Command body-frame velocity: vx, vy [m/s], yaw_rate [rad/s]."""

    @abstractmethod
    def read_state(self) -> RobotState:
        """Latest state received from the robot (check ``stamp`` for its age)."""

    @abstractmethod
    def stop(self) -> None:
        """Zero velocity and stand; the robot stays controlled."""

    @abstractmethod
    def close(self) -> None:
        """Stop, then release the connection. Idempotent."""

    def __enter__(self) -> Robot:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            self.stop()
        finally:
            self.close()


def check_velocity(vx: float, vy: float, yaw_rate: float) -> tuple[float, float, float]:
    """Return the command as floats; a non-finite component is a ValueError naming it."""
    values = {"vx": vx, "vy": vy, "yaw_rate": yaw_rate}
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"velocity command {name}={value!r} is not finite")
    return float(vx), float(vy), float(yaw_rate)


@dataclass(frozen=True)
class VelocityCommand:
    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    walking: bool = False  # False: stand still (the stop command)


STAND = VelocityCommand()


class CommandHolder:
    """Latest velocity command, shared with an adapter's I/O thread.

    A command older than ``timeout_s`` reads as STAND, so a hung controller
    cannot leave the robot walking on its last command.
    """

    def __init__(self, timeout_s: float, clock: Clock) -> None:
        if not timeout_s > 0:
            raise ValueError(f"command timeout_s must be > 0, got {timeout_s!r}")
        self._timeout_s = timeout_s
        self._clock = clock
        self._lock = threading.Lock()
        self._command = STAND
        self._stamp = -math.inf

    def set(self, vx: float, vy: float, yaw_rate: float) -> None:
        command = VelocityCommand(*check_velocity(vx, vy, yaw_rate), walking=True)
        with self._lock:
            self._command, self._stamp = command, self._clock()

    def stand(self) -> None:
        with self._lock:
            self._command, self._stamp = STAND, self._clock()

    def current(self) -> VelocityCommand:
        with self._lock:
            if self._clock() - self._stamp > self._timeout_s:
                return STAND
            return self._command


class PlanarOdometry:
    """Dead reckoning of (x, y) from body velocity and a measured yaw.

    The pose starts at the origin with yaw 0 at the first sample; yaw is the
    measured yaw minus the first one, wrapped to (-pi, pi].
    """

    def __init__(self, max_dt_s: float = 0.1) -> None:
        self._max_dt_s = max_dt_s  # a gap longer than this is not integrated across
        self._yaw0: float | None = None
        self._last: tuple[float, float, float, float] | None = None  # t, yaw, vx, vy
        self.x = 0.0
        self.y = 0.0
        self.yaw = 0.0

    def update(self, t: float, yaw_measured: float, vx: float, vy: float) -> None:
        if self._yaw0 is None:
            self._yaw0 = yaw_measured
        yaw = wrap_float(yaw_measured - self._yaw0)
        if self._last is not None:
            t0, yaw_prev, vx0, vy0 = self._last
            dt = t - t0
            if 0.0 < dt <= self._max_dt_s:
                # trapezoid in velocity, midpoint in heading
                heading = yaw_prev + 0.5 * wrap_float(yaw - yaw_prev)
                ux, uy = 0.5 * (vx + vx0), 0.5 * (vy + vy0)
                self.x += (ux * math.cos(heading) - uy * math.sin(heading)) * dt
                self.y += (ux * math.sin(heading) + uy * math.cos(heading)) * dt
        self.yaw = yaw
        self._last = (t, yaw, vx, vy)
