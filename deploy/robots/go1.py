"""Unitree Go1 through unitree_legged_sdk v3.8's Python module ``robot_interface``.

UDP high level to the sport-mode controller, HighCmd mode 2 (velocity walking).
``robot_interface`` is a pybind11 module built from the SDK, not a PyPI package:
it is imported only when a Go1Robot is made.
"""

from __future__ import annotations

import importlib
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from guide_env.geometry import wrap_float

from .base import (
    STAND,
    Clock,
    CommandHolder,
    Robot,
    RobotError,
    RobotState,
    VelocityCommand,
)

log = logging.getLogger(__name__)

HIGHLEVEL = 0xEE  # UNITREE_LEGGED_SDK::HIGHLEVEL (v3.x)
MODE_FORCED_STAND = 1
MODE_WALK = 2
GAIT_TROT = 1

SDK_HELP = (
    "the go1 robot needs the Python module 'robot_interface' from Unitree's "
    "unitree_legged_sdk v3.8.x (the Go1 release; it is not on PyPI). Build it in the "
    "SDK checkout with: mkdir build && cd build && cmake -DPYTHON_BUILD=TRUE .. && make "
    "(needs Boost, CMake, g++ and the SDK's bundled pybind11); it lands in "
    "<sdk>/lib/python/amd64 (arm64 on the robot's Jetson). Then pass "
    "make_robot('go1', sdk_path='<sdk>/lib/python/<arch>') or put that folder on PYTHONPATH"
)


class RobotSDKMissing(ImportError):
    """A robot's vendor SDK is not importable; the message says how to build it."""


def load_sdk(sdk_path: str | None = None) -> ModuleType:
    """Import ``robot_interface``, from ``sdk_path`` first when given."""
    if sdk_path is not None and sdk_path not in sys.path:
        sys.path.insert(0, sdk_path)
    try:
        return importlib.import_module("robot_interface")
    except ImportError as exc:
        where = f" (looked in sdk_path={sdk_path!r} and sys.path)" if sdk_path else ""
        raise RobotSDKMissing(f"{SDK_HELP}{where}. Import error: {exc}") from exc


@dataclass(frozen=True)
class Go1Config:
    """UDP link and walking parameters. Defaults: README, "go1"."""

    sdk_path: str | None = None  # folder holding robot_interface*.so
    local_port: int = 8080
    robot_ip: str = "192.168.123.161"  # the sport-mode (high level) controller
    robot_port: int = 8082
    period_s: float = 0.002  # the SDK examples' 500 Hz
    cmd_timeout_s: float = 0.25  # no send_velocity for this long -> stand
    first_state_timeout_s: float = 2.0
    gait_type: int = GAIT_TROT
    stand_mode: int = MODE_FORCED_STAND

    def __post_init__(self) -> None:
        for name in ("period_s", "cmd_timeout_s", "first_state_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Go1Config.{name} must be > 0, got {getattr(self, name)!r}")


class Go1Robot(Robot):
    """Go1 at the UDP high level. An I/O thread sends the latest command every
    ``period_s`` and reads HighState. Pose: the Go1's own odometry
    (HighState.position) and IMU yaw, re-based so the first state is the origin
    with yaw 0. ``sdk`` injects a stand-in for ``robot_interface`` (tests)."""

    config_type = Go1Config

    def __init__(
        self,
        config: Go1Config | None = None,
        *,
        sdk: ModuleType | Any | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.config = config or Go1Config()
        self._sdk = sdk if sdk is not None else load_sdk(self.config.sdk_path)
        self._clock = clock
        self._commands = CommandHolder(self.config.cmd_timeout_s, clock)
        c = self.config
        self._udp = self._sdk.UDP(HIGHLEVEL, c.local_port, c.robot_ip, c.robot_port)
        self._cmd = self._sdk.HighCmd()
        self._raw_state = self._sdk.HighState()
        self._udp.InitCmdData(self._cmd)
        self._origin: tuple[float, float, float] | None = None  # x0, y0, yaw0
        self._state_lock = threading.Lock()
        self._state: RobotState | None = None
        self._first_state = threading.Event()
        self._closing = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="go1-udp", daemon=True)
        self._thread.start()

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
                f"no HighState from {self.config.robot_ip}:{self.config.robot_port} within "
                f"{self.config.first_state_timeout_s} s: is this PC on 192.168.123.x and the "
                "Go1 in sport mode?"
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

    def _run(self) -> None:
        period = self.config.period_s
        try:
            next_tick = time.monotonic()
            while not self._closing.is_set():
                # Recv returns the bytes received (<= 0: nothing new, non-blocking)
                if self._udp.Recv() > 0:
                    self._udp.GetRecv(self._raw_state)
                    self._on_state(self._raw_state)
                self._send(self._commands.current())
                next_tick += period
                time.sleep(max(0.0, next_tick - time.monotonic()))
                next_tick = max(next_tick, time.monotonic() - period)
            self._send(STAND)
        except Exception as exc:
            log.exception("Go1 UDP thread failed")
            self._error = exc
            self._first_state.set()

    def _send(self, command: VelocityCommand) -> None:
        cmd = self._cmd
        cmd.mode = MODE_WALK if command.walking else self.config.stand_mode
        cmd.gaitType = self.config.gait_type if command.walking else 0
        cmd.speedLevel = 0
        cmd.footRaiseHeight = 0.0  # delta from the controller's default
        cmd.bodyHeight = 0.0  # delta from the controller's default
        cmd.euler = [0.0, 0.0, 0.0]
        cmd.velocity = [command.vx, command.vy]
        cmd.yawSpeed = command.yaw_rate
        self._udp.SetSend(cmd)
        self._udp.Send()

    def _on_state(self, raw: Any) -> None:
        px, py = raw.position[0], raw.position[1]
        yaw_measured = raw.imu.rpy[2]
        if self._origin is None:
            self._origin = (px, py, yaw_measured)
        x0, y0, yaw0 = self._origin
        c, s = math.cos(yaw0), math.sin(yaw0)
        dx, dy = px - x0, py - y0
        state = RobotState(
            x=c * dx + s * dy,
            y=-s * dx + c * dy,
            yaw=wrap_float(yaw_measured - yaw0),
            vx=raw.velocity[0],
            vy=raw.velocity[1],
            yaw_rate=raw.yawSpeed,
            stamp=self._clock(),
        )
        with self._state_lock:
            self._state = state
        self._first_state.set()

    def _check_alive(self) -> None:
        if self._error is not None:
            raise RobotError(f"Go1 UDP link failed: {self._error!r}") from self._error
        if self._closing.is_set():
            raise RobotError("Go1Robot is closed")
