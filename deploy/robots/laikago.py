"""Laikago over LCM, through the Laikago SDK's high_lcm_server (high level, walk mode 2)."""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

import lcm

from .base import (
    STAND,
    Clock,
    CommandHolder,
    PlanarOdometry,
    Robot,
    RobotError,
    RobotState,
    VelocityCommand,
)
from .laikago_msgs import (
    HIGH_CMD_CHANNEL,
    HIGH_STATE_CHANNEL,
    MODE_FORCED_STAND,
    MODE_WALK,
    HighCmd,
    HighState,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LaikagoConfig:
    """Link and command scaling. Defaults: README, "laikago"."""

    lcm_url: str = ""  # "" = LCM's default provider (LCM_DEFAULT_URL, else udpm ttl=0)
    cmd_channel: str = HIGH_CMD_CHANNEL
    state_channel: str = HIGH_STATE_CHANNEL
    publish_period_s: float = 0.004  # high_lcm_server's own period
    cmd_timeout_s: float = 0.25  # no send_velocity for this long -> stand
    first_state_timeout_s: float = 2.0
    # HighCmd speeds are normalised (-1..1); these map SI commands onto them.
    forward_scale: float = 1.0  # per m/s, vx >= 0
    backward_scale: float = 2.0  # per m/s, vx < 0 (the robot walks back slower)
    side_scale: float = 3.0  # per m/s; a negative value flips the sign convention
    yaw_scale: float = 1.0  # per rad/s; a negative value flips the sign convention
    body_height: float = 0.0  # normalised -1..1, 0 = the SDK's default height
    stand_mode: int = MODE_FORCED_STAND

    def __post_init__(self) -> None:
        for name in ("publish_period_s", "cmd_timeout_s", "first_state_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LaikagoConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("forward_scale", "backward_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LaikagoConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("side_scale", "yaw_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value != 0):
                raise ValueError(f"LaikagoConfig.{name} must be finite and non-zero, got {value!r}")
        if not -1.0 <= self.body_height <= 1.0:
            raise ValueError(
                f"LaikagoConfig.body_height must be in -1..1, got {self.body_height!r}"
            )


def high_cmd_for(command: VelocityCommand, config: LaikagoConfig) -> HighCmd:
    """The HighCmd that asks the Laikago for ``command``."""
    if not command.walking:
        return HighCmd(mode=config.stand_mode, body_height=config.body_height)
    forward = command.vx * (config.forward_scale if command.vx >= 0 else config.backward_scale)
    return HighCmd(
        mode=MODE_WALK,
        forward_speed=_unit(forward),
        side_speed=_unit(command.vy * config.side_scale),
        rotate_speed=_unit(command.yaw_rate * config.yaw_scale),
        body_height=config.body_height,
    )


def _unit(value: float) -> float:
    return min(1.0, max(-1.0, value))


class LaikagoRobot(Robot):
    """Laikago through ``high_lcm_server`` over LCM.

    An I/O thread publishes the latest command every ``publish_period_s`` (the
    server forwards whatever it last received, so silence would keep the robot
    walking) and receives HighState. Pose: dead reckoning from forwardSpeed /
    sideSpeed and IMU yaw, origin at the first state (README, "laikago").
    ``lc`` injects an LCM instance (tests use ``lcm.LCM("memq://")``).
    """

    config_type = LaikagoConfig

    def __init__(
        self,
        config: LaikagoConfig | None = None,
        *,
        lc: lcm.LCM | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.config = config or LaikagoConfig()
        self._clock = clock
        if lc is None:
            lc = lcm.LCM(self.config.lcm_url) if self.config.lcm_url else lcm.LCM()
        self._lc = lc
        self._commands = CommandHolder(self.config.cmd_timeout_s, clock)
        self._odometry = PlanarOdometry()
        self._state_lock = threading.Lock()
        self._state: RobotState | None = None
        self._first_state = threading.Event()
        self._closing = threading.Event()
        self._error: BaseException | None = None
        self.bad_messages = 0
        self._subscription = self._lc.subscribe(self.config.state_channel, self._on_state)
        self._thread = threading.Thread(target=self._run, name="laikago-lcm", daemon=True)
        self._thread.start()

    # Robot interface

    def send_velocity(self, vx: float, vy: float, yaw_rate: float) -> None:
        self._check_alive()
        self._commands.set(vx, vy, yaw_rate)

    def read_state(self) -> RobotState:
        self._first_state.wait(self.config.first_state_timeout_s)
        self._check_alive()
        with self._state_lock:
            state = self._state
        if state is None:
            raise RobotError(
                f"no HighState on {self.config.state_channel!r} within "
                f"{self.config.first_state_timeout_s} s: is high_lcm_server running on this "
                f"PC and is the LCM URL ({self.config.lcm_url or 'default'!r}) the server's?"
            )
        return state

    def stop(self) -> None:
        self._commands.stand()

    def close(self) -> None:
        if self._closing.is_set():
            return
        self._commands.stand()
        self._closing.set()
        self._thread.join(timeout=1.0)
        if self._error is not None:  # the thread died before its last STAND
            try:
                self._publish(STAND)
            except Exception:
                log.exception("could not send STAND to the Laikago")
        self._lc.unsubscribe(self._subscription)

    # I/O thread

    def _run(self) -> None:
        period = self.config.publish_period_s
        try:
            next_publish = time.monotonic()
            while not self._closing.is_set():
                wait_ms = math.ceil(max(0.0, next_publish - time.monotonic()) * 1000.0)
                self._lc.handle_timeout(wait_ms)
                now = time.monotonic()
                if now >= next_publish:
                    self._publish(self._commands.current())
                    next_publish = max(next_publish + period, now)
            self._publish(STAND)  # last word before the link goes quiet
        except Exception as exc:  # the link is dead: make every caller see it
            log.exception("Laikago LCM thread failed")
            self._error = exc
            self._first_state.set()

    def _publish(self, command: VelocityCommand) -> None:
        self._lc.publish(self.config.cmd_channel, high_cmd_for(command, self.config).encode())

    def _on_state(self, channel: str, data: bytes) -> None:
        try:
            msg = HighState.decode(data)
        except ValueError as exc:
            if self.bad_messages == 0:
                log.warning("ignoring %s: %s", channel, exc)
            self.bad_messages += 1
            return
        now = self._clock()
        vx, vy = msg.forward_speed, msg.side_speed
        self._odometry.update(now, math.radians(msg.imu.rpy[2]), vx, vy)
        odo = self._odometry
        state = RobotState(odo.x, odo.y, odo.yaw, vx, vy, math.radians(msg.rotate_speed), now)
        with self._state_lock:
            self._state = state
        self._first_state.set()

    def _check_alive(self) -> None:
        if self._error is not None:
            raise RobotError(f"Laikago LCM link failed: {self._error!r}") from self._error
        if self._closing.is_set():
            raise RobotError("LaikagoRobot is closed")
