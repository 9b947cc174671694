"""Safety supervisor between the controller and the hardware.

Pure logic on an injected clock: it never touches a robot or an FCD. Each
control step the run loop passes the controller's physical action and the ages
of the FCD telemetry and of the localization; it gets back a SafeCommand to
apply. ``stop=True`` means: zero velocity (``robot.stop()``) and release the
FCD (force setpoint 0 / disarm). A stop latches until ``reset()``.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields
from types import FrameType
from typing import Any

Clock = Callable[[], float]


@dataclass(frozen=True)
class SafetyLimits:
    """Hard limits; defaults follow docs/design.md's robot limits and human F_max."""

    vx_min: float = -0.5  # m/s
    vx_max: float = 0.8  # m/s
    vy_max: float = 0.3  # m/s, symmetric
    yaw_rate_max: float = 1.0  # rad/s, symmetric
    force_max: float = 40.0  # N; force is clamped to 0..force_max
    ax_max: float = 1.0  # m/s^2, rate limit of vx
    ay_max: float = 1.0  # m/s^2, rate limit of vy
    yaw_accel_max: float = 2.0  # rad/s^2, rate limit of yaw_rate
    force_rate_max: float = 100.0  # N/s, rate limit of force
    fcd_timeout_s: float = 0.2  # FCD telemetry older than this -> stop
    loc_timeout_s: float = 0.3  # localization older than this -> stop
    max_dt_s: float = 0.1  # a longer gap between steps counts as this for rate limits

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"SafetyLimits.{f.name} must be finite, got {value!r}")
            if f.name not in ("vx_min", "vx_max") and not value > 0:
                raise ValueError(f"SafetyLimits.{f.name} must be > 0, got {value!r}")
        if not self.vx_min <= 0.0 <= self.vx_max or self.vx_min == self.vx_max:
            raise ValueError(
                f"SafetyLimits needs vx_min <= 0 <= vx_max (not both 0), "
                f"got vx_min={self.vx_min}, vx_max={self.vx_max}"
            )


@dataclass(frozen=True)
class SafeCommand:
    """What to send: body velocity [m/s, rad/s] and FCD force setpoint [N]."""

    vx: float
    vy: float
    yaw_rate: float
    force: float
    stop: bool
    reason: str = ""  # why it stopped; empty while running


_ZERO = (0.0, 0.0, 0.0, 0.0)


class SafetySupervisor:
    """Clamps and rate-limits actions; latches a safe stop on any fault.

    Faults: a non-finite or malformed action, stale or missing (None) FCD
    telemetry or localization, a controller exception (``guarded`` or
    ``fault``), a stop request (``request_stop``, e.g. from a signal).
    """

    def __init__(self, limits: SafetyLimits | None = None, clock: Clock = time.monotonic) -> None:
        self.limits = limits or SafetyLimits()
        self._clock = clock
        self._last_output = _ZERO
        self._last_time: float | None = None
        self._latched: str | None = None
        self._requested: str | None = None  # set from signal handlers: assignment only

    @property
    def stopped(self) -> bool:
        return self._latched is not None or self._requested is not None

    @property
    def reason(self) -> str:
        return self._latched or self._requested or ""

    def filter(
        self, action: Sequence[float] | Any, fcd_age_s: float | None, loc_age_s: float | None
    ) -> SafeCommand:
        """Make ``action`` = (vx, vy, yaw_rate, force) safe to apply now."""
        if self._requested is not None and self._latched is None:
            return self.fault(self._requested)
        if self._latched is not None:
            return self._stop_command()
        values = _as_action(action)
        if isinstance(values, str):
            return self.fault(values)
        for what, age, timeout in (
            ("FCD telemetry", fcd_age_s, self.limits.fcd_timeout_s),
            ("localization", loc_age_s, self.limits.loc_timeout_s),
        ):
            if age is None:
                return self.fault(f"no {what} yet")
            if not age <= timeout:  # also catches NaN
                return self.fault(f"{what} is {age:.3f} s old (timeout {timeout} s)")
        return self._limited(values)

    def guarded(
        self,
        act: Callable[[], Sequence[float]],
        fcd_age_s: float | None,
        loc_age_s: float | None,
    ) -> SafeCommand:
        """Call the controller and filter its action; an exception from it is a fault."""
        if self.stopped:
            return self.filter(_ZERO, fcd_age_s, loc_age_s)
        try:
            action = act()
        except Exception as exc:
            return self.fault(f"controller raised {type(exc).__name__}: {exc}")
        return self.filter(action, fcd_age_s, loc_age_s)

    def fault(self, reason: str) -> SafeCommand:
        """Latch a safe stop (the first reason is kept) and return the stop command."""
        if self._latched is None:
            self._latched = reason
        return self._stop_command()

    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask for a safe stop at the next step. Safe to call from a signal handler."""
        self._requested = reason

    def reset(self) -> None:
        """Clear the latch; velocity and force ramp up from zero again."""
        self._latched = None
        self._requested = None
        self._last_output = _ZERO
        self._last_time = None

    def _stop_command(self) -> SafeCommand:
        self._last_output = _ZERO
        self._last_time = self._clock()
        return SafeCommand(0.0, 0.0, 0.0, 0.0, stop=True, reason=self.reason)

    def _limited(self, values: tuple[float, float, float, float]) -> SafeCommand:
        lim = self.limits
        now = self._clock()
        dt = 0.0 if self._last_time is None else min(max(now - self._last_time, 0.0), lim.max_dt_s)
        bounds = (
            (lim.vx_min, lim.vx_max, lim.ax_max),
            (-lim.vy_max, lim.vy_max, lim.ay_max),
            (-lim.yaw_rate_max, lim.yaw_rate_max, lim.yaw_accel_max),
            (0.0, lim.force_max, lim.force_rate_max),
        )
        out = []
        for value, last, (low, high, rate) in zip(values, self._last_output, bounds, strict=True):
            target = min(max(value, low), high)
            step = rate * dt
            out.append(min(max(target, last - step), last + step))
        self._last_output = (out[0], out[1], out[2], out[3])
        self._last_time = now
        return SafeCommand(*self._last_output, stop=False)


def _as_action(action: Any) -> tuple[float, float, float, float] | str:
    """The action as 4 finite floats, or the reason it is not one."""
    try:
        values = tuple(float(v) for v in action)
    except (TypeError, ValueError):
        return f"action {action!r} is not 4 numbers (vx, vy, yaw_rate, force)"
    if len(values) != 4:
        return f"action has {len(values)} values, expected 4 (vx, vy, yaw_rate, force)"
    bad = [
        f"{name}={v}"
        for name, v in zip(("vx", "vy", "yaw_rate", "force"), values, strict=True)
        if not math.isfinite(v)
    ]
    if bad:
        return f"action is not finite: {', '.join(bad)}"
    return values  # type: ignore[return-value]


def install_signal_handlers(
    on_stop: Callable[[str], None],
    signals: Iterable[signal.Signals] = (signal.SIGINT, signal.SIGTERM),
) -> Callable[[], None]:
    """Turn SIGINT/SIGTERM into ``on_stop("SIGINT")`` etc. instead of killing the loop.

    Pass ``supervisor.request_stop``. Call from the main thread. Returns a
    function that puts the previous handlers back.
    """
    previous: dict[signal.Signals, Any] = {}

    def handler(signum: int, frame: FrameType | None) -> None:
        on_stop(signal.Signals(signum).name)

    for sig in signals:
        previous[sig] = signal.signal(sig, handler)

    def restore() -> None:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)

    return restore
