"""The FCD side of a run: one small interface over the serial driver and the sim's own reel.

``DriverFcd`` drives the firmware through ``FcdDriver`` (a real board, the standalone emulator,
or the emulator in hardware-in-the-loop); ``SimFcd`` sets the simulator's own reel loop.
``HilRope`` closes the HIL loop: the simulator's true tension becomes the emulator's load-cell
reading and the emulator's reel position becomes the simulator's string length, exchanged at
the FCD loop rate through ``env.traction.external`` (guide_env/world.py). In HIL the device clock moves only with those
exchanges, so while the sim is not stepping (connect, arm, release) ``HilRope.pumping()``
advances it in real time with the world frozen.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Protocol

from deploy.fcd import EmulatorError, FcdDriver, FcdEmulator, State, Telemetry
from deploy.fcd.protocol import FORCE_SET_MAX_N
from deploy.robots.sim import SimRobot
from deploy.sensors import FcdReading
from guide_env.world import rope_tension

log = logging.getLogger(__name__)

Ages = Callable[[float], float]  # host time.monotonic() stamp -> age on the run loop's clock


class FcdLink(Protocol):
    def start(self) -> None: ...  # connect and arm; the reel holds until the first set_force

    def set_force(self, newtons: float) -> None: ...

    def reading(self) -> FcdReading | None: ...

    def after_step(self) -> None: ...  # the sim has advanced one tick

    def release(self) -> str: ...  # force 0 and disarm; returns the final state name

    def close(self) -> None: ...


class HilRope:
    """The sim's rope through the emulated FCD (``FcdEmulator("hil")``)."""

    def __init__(self, emulator: FcdEmulator, robot: SimRobot) -> None:
        self.emulator, self.robot = emulator, robot
        self.device_time = 0.0  # s; the emulator's clock starts at 0 and moves only here
        self._lock = threading.Lock()
        traction = robot.env.traction
        if traction.mode != "fcd":
            raise ValueError(f"HIL needs the env's traction 'fcd', got {traction.mode!r}")
        traction.external = self.exchange
        traction.string_length = self.exchange(0.0, 0.0)

    def exchange(self, tension: float, dt: float) -> float:
        with self._lock:
            reel = self.emulator.exchange(max(0.0, tension), dt)
            self.device_time += round(dt * 1e6) * 1e-6
        return reel

    def _frozen_tension(self) -> float:
        t, rope = self.robot.env.traction, self.robot.env.cfg.rope
        return rope_tension(self.robot.rope_distance(), 0.0, t.string_length, t.K, rope.L0, t.damping)

    @contextlib.contextmanager
    def pumping(self, period_s: float = 0.01) -> Iterator[None]:
        """Advance the device in real time with the world frozen, while the sim does not step."""
        stop = threading.Event()

        def pump() -> None:
            chain = self.robot.env.traction
            while not stop.wait(period_s):
                try:
                    chain.string_length = self.exchange(self._frozen_tension(), period_s)
                except (EmulatorError, OSError) as exc:  # the driver's timeouts then say what failed
                    log.warning("HIL pump stopped: %s", exc)
                    return

        thread = threading.Thread(target=pump, name="hil-pump", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()

    def wait_telemetry(self, driver: FcdDriver, timeout_s: float = 0.05) -> None:
        """Wait (briefly) for the report the device sent at the end of the last sim step."""
        due = self.device_time - 0.0105  # telemetry every 10 ms of device time
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            t = driver.telemetry
            if t is not None and t.t_device_s >= due:
                return
            time.sleep(0.0005)


def _reading(t: Telemetry | None, age: Ages) -> FcdReading | None:
    if t is None:
        return None
    faults = "|".join(f.name for f in type(t.faults) if f & t.faults) if t.faults else ""
    return FcdReading(t.force_N, t.reel_m, t.setpoint_N, t.state.name, faults, age(t.t_host_s), t.t_device_s)


class DriverFcd:
    """The firmware over ``FcdDriver``. Setpoints go unconfirmed (``wait=False``) each tick:
    the next telemetry's state and faults are checked by the run loop instead of blocking it."""

    def __init__(self, driver: FcdDriver, age: Ages, hil: HilRope | None = None) -> None:
        self.driver, self.age, self.hil = driver, age, hil

    def _device_running(self) -> contextlib.AbstractContextManager[None]:
        return self.hil.pumping() if self.hil is not None else contextlib.nullcontext()

    def start(self) -> None:
        with self._device_running():
            self.driver.connect()
            self.driver.arm()

    def set_force(self, newtons: float) -> None:
        self.driver.set_force(min(max(newtons, 0.0), FORCE_SET_MAX_N), wait=False)

    def reading(self) -> FcdReading | None:
        return _reading(self.driver.telemetry, self.age)

    def after_step(self) -> None:
        if self.hil is not None:
            self.hil.wait_telemetry(self.driver)

    def release(self) -> str:
        with self._device_running():
            self.driver.set_force(0.0, wait=False)
            self.driver.disarm()  # confirmed: the latest telemetry is the one after DISARM
        t = self.driver.telemetry
        return "unknown" if t is None else t.state.name

    def close(self) -> None:
        self.driver.close()


class SimFcd:
    """The simulator's own reel (``--fcd sim``): no firmware, the env's PI force loop."""

    def __init__(self, robot: SimRobot, clock: Callable[[], float]) -> None:
        self.robot, self.clock = robot, clock
        self.state = State.IDLE

    def start(self) -> None:
        self.state = State.ARMED

    def set_force(self, newtons: float) -> None:
        if not math.isfinite(newtons):
            raise ValueError(f"force setpoint {newtons!r} N is not finite")
        self.robot.force_command = min(max(newtons, 0.0), FORCE_SET_MAX_N)
        self.state = State.ACTIVE

    def reading(self) -> FcdReading | None:
        st = self.robot.env.traction
        age = self.clock() - self.robot.read_state().stamp  # the reel is read with the rest of the sim
        return FcdReading(st.measured, st.string_length, self.robot.force_command, self.state.name, "", age, self.robot.env.t)

    def after_step(self) -> None:
        pass

    def release(self) -> str:
        self.robot.force_command = 0.0
        self.state = State.IDLE
        return self.state.name

    def close(self) -> None:
        pass
