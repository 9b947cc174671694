"""Safety supervisor: limits, rate limits, faults, latching, signals."""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest

from deploy.safety import SafeCommand, SafetyLimits, SafetySupervisor, install_signal_handlers

FRESH = 0.01  # telemetry age that is well within every timeout


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def settled(action: tuple[float, ...], limits: SafetyLimits | None = None) -> SafeCommand:
    """The output after the rate limits have had time to reach the target."""
    clock = FakeClock()
    sup = SafetySupervisor(limits, clock)
    cmd = sup.filter(action, FRESH, FRESH)
    for _ in range(200):
        clock.t += 0.05
        cmd = sup.filter(action, FRESH, FRESH)
    return cmd


def assert_stopped(cmd: SafeCommand, reason: str) -> None:
    assert cmd.stop and (cmd.vx, cmd.vy, cmd.yaw_rate, cmd.force) == (0.0, 0.0, 0.0, 0.0)
    assert reason in cmd.reason


@pytest.mark.parametrize(
    "action, expected",
    [
        ((2.0, 1.0, 5.0, 100.0), (0.8, 0.3, 1.0, 40.0)),
        ((-2.0, -1.0, -5.0, -3.0), (-0.5, -0.3, -1.0, 0.0)),
        ((0.3, -0.1, 0.2, 12.0), (0.3, -0.1, 0.2, 12.0)),
    ],
)
def test_clamps_to_limits(action: tuple[float, ...], expected: tuple[float, ...]) -> None:
    cmd = settled(action)
    assert not cmd.stop and cmd.reason == ""
    assert (cmd.vx, cmd.vy, cmd.yaw_rate, cmd.force) == pytest.approx(expected)


def test_rate_limits_each_channel() -> None:
    limits = SafetyLimits(ax_max=1.0, ay_max=0.5, yaw_accel_max=2.0, force_rate_max=100.0)
    clock = FakeClock()
    sup = SafetySupervisor(limits, clock)
    action = (0.8, 0.3, 1.0, 40.0)
    first = sup.filter(action, FRESH, FRESH)
    assert (first.vx, first.vy, first.yaw_rate, first.force) == (0.0, 0.0, 0.0, 0.0)
    clock.t = 0.1
    cmd = sup.filter(action, FRESH, FRESH)
    assert (cmd.vx, cmd.vy, cmd.yaw_rate, cmd.force) == pytest.approx((0.1, 0.05, 0.2, 10.0))
    clock.t = 10.0  # a long stall may not become a big jump
    cmd = sup.filter(action, FRESH, FRESH)
    assert (cmd.vx, cmd.vy, cmd.yaw_rate, cmd.force) == pytest.approx((0.2, 0.1, 0.4, 20.0))
    clock.t = 10.1  # and down again at the same rate
    cmd = sup.filter((0.0, 0.0, 0.0, 0.0), FRESH, FRESH)
    assert (cmd.vx, cmd.vy, cmd.yaw_rate, cmd.force) == pytest.approx((0.1, 0.05, 0.2, 10.0))


@pytest.mark.parametrize(
    "action, reason",
    [
        ((math.nan, 0.0, 0.0, 5.0), "vx=nan"),
        ((0.0, 0.0, math.inf, 5.0), "yaw_rate=inf"),
        (np.array([0.1, 0.0, 0.0, -np.inf]), "force=-inf"),
        ((0.1, 0.0, 0.0), "3 values"),
        (None, "not 4 numbers"),
        (np.zeros((1, 4)), "not 4 numbers"),
    ],
)
def test_bad_action_is_a_latched_stop(action: object, reason: str) -> None:
    clock = FakeClock()
    sup = SafetySupervisor(clock=clock)
    sup.filter((0.5, 0.0, 0.0, 10.0), FRESH, FRESH)
    clock.t = 0.1
    assert not sup.filter((0.5, 0.0, 0.0, 10.0), FRESH, FRESH).stop
    assert_stopped(sup.filter(action, FRESH, FRESH), reason)
    # latched: a good action does not release it
    assert_stopped(sup.filter((0.5, 0.0, 0.0, 10.0), FRESH, FRESH), reason)
    assert sup.stopped and reason in sup.reason


@pytest.mark.parametrize(
    "fcd_age, loc_age, reason",
    [
        (0.25, FRESH, "FCD telemetry is 0.250 s old (timeout 0.2 s)"),
        (FRESH, 0.31, "localization is 0.310 s old (timeout 0.3 s)"),
        (None, FRESH, "no FCD telemetry yet"),
        (FRESH, None, "no localization yet"),
        (math.nan, FRESH, "FCD telemetry is nan s old"),
    ],
)
def test_stale_telemetry_stops(fcd_age: float | None, loc_age: float | None, reason: str) -> None:
    sup = SafetySupervisor(clock=FakeClock())
    assert_stopped(sup.filter((0.2, 0.0, 0.0, 5.0), fcd_age, loc_age), reason)


def test_ages_at_the_timeout_still_run() -> None:
    sup = SafetySupervisor(clock=FakeClock())
    assert not sup.filter((0.2, 0.0, 0.0, 5.0), 0.2, 0.3).stop


def test_reset_releases_the_latch_and_ramps_from_zero() -> None:
    clock = FakeClock()
    sup = SafetySupervisor(clock=clock)
    sup.filter((0.5, 0.0, 0.0, 10.0), FRESH, FRESH)
    assert_stopped(sup.filter((0.5, 0.0, 0.0, 10.0), 1.0, FRESH), "FCD telemetry")
    # the first reason is kept even if later faults pile up
    assert_stopped(sup.fault("something else"), "FCD telemetry")
    sup.reset()
    assert not sup.stopped and sup.reason == ""
    clock.t = 0.05
    cmd = sup.filter((0.5, 0.0, 0.0, 10.0), FRESH, FRESH)
    assert not cmd.stop and (cmd.vx, cmd.force) == (0.0, 0.0)  # no jump to the old output
    clock.t = 0.1
    cmd = sup.filter((0.5, 0.0, 0.0, 10.0), FRESH, FRESH)
    assert (cmd.vx, cmd.force) == pytest.approx((0.05, 5.0))


def test_controller_exception_stops() -> None:
    sup = SafetySupervisor(clock=FakeClock())
    calls = []

    def broken() -> tuple[float, ...]:
        calls.append(1)
        raise ZeroDivisionError("division by zero")

    assert_stopped(sup.guarded(broken, FRESH, FRESH), "controller raised ZeroDivisionError")
    assert_stopped(sup.guarded(broken, FRESH, FRESH), "ZeroDivisionError")
    assert len(calls) == 1  # a latched supervisor does not call the controller again
    sup.reset()
    assert not sup.guarded(lambda: (0.1, 0.0, 0.0, 1.0), FRESH, FRESH).stop


def test_stop_request_latches_at_the_next_step() -> None:
    sup = SafetySupervisor(clock=FakeClock())
    sup.request_stop("operator pressed stop")
    assert sup.stopped
    assert_stopped(sup.filter((0.1, 0.0, 0.0, 1.0), FRESH, FRESH), "operator pressed stop")


@pytest.mark.parametrize(
    "field, value", [("vy_max", 0.0), ("force_max", -1.0), ("vx_min", 0.1), ("ax_max", math.nan)]
)
def test_bad_limits_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        SafetyLimits(**{field: value})


def test_sigterm_becomes_a_stop_request() -> None:
    sup = SafetySupervisor(clock=FakeClock())
    before = signal.getsignal(signal.SIGTERM)
    restore = install_signal_handlers(sup.request_stop)
    try:
        assert signal.getsignal(signal.SIGTERM) is not before
        os.kill(os.getpid(), signal.SIGTERM)
        deadline = time.monotonic() + 5.0
        while not sup.stopped and time.monotonic() < deadline:
            time.sleep(0.001)  # Python runs the handler between bytecodes of this thread
        assert_stopped(sup.filter((0.1, 0.0, 0.0, 1.0), FRESH, FRESH), "SIGTERM")
    finally:
        restore()
    assert signal.getsignal(signal.SIGTERM) is before
