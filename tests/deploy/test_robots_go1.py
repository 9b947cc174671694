"""Go1 adapter: the missing-SDK error, and the command/state mapping on a stand-in SDK."""

from __future__ import annotations

import math
import sys
import threading
from types import SimpleNamespace

import pytest

from deploy.robots import make_robot
from deploy.robots.go1 import HIGHLEVEL, MODE_FORCED_STAND, MODE_WALK, Go1Robot, RobotSDKMissing

WAIT_S = 5.0


def test_missing_sdk_says_how_to_build_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "robot_interface", None)  # makes the import fail
    monkeypatch.setattr(sys, "path", list(sys.path))  # load_sdk prepends sdk_path
    with pytest.raises(RobotSDKMissing) as info:
        make_robot("go1", sdk_path="/nonexistent/lib/python/amd64")
    message = str(info.value)
    assert "unitree_legged_sdk v3.8" in message
    assert "cmake -DPYTHON_BUILD=TRUE" in message
    assert "sdk_path='/nonexistent/lib/python/amd64'" in message
    assert isinstance(info.value, ImportError)


class FakeSdk:
    """Just enough of robot_interface: UDP, HighCmd, HighState."""

    def __init__(self) -> None:
        self.sent: list[dict] = []
        self.udp_args: tuple = ()
        self.cond = threading.Condition()
        self.state = SimpleNamespace(
            position=[0.0, 0.0, 0.0],
            velocity=[0.0, 0.0, 0.0],
            yawSpeed=0.0,
            imu=SimpleNamespace(rpy=[0.0, 0.0, 0.0]),
        )
        sdk = self

        class UDP:
            def __init__(self, *args: object) -> None:
                sdk.udp_args = args

            def InitCmdData(self, cmd: object) -> None:
                cmd.levelFlag = HIGHLEVEL  # type: ignore[attr-defined]

            def Recv(self) -> int:
                return 100

            def GetRecv(self, state: SimpleNamespace) -> None:
                with sdk.cond:
                    state.__dict__.update(vars(sdk.state))

            def SetSend(self, cmd: SimpleNamespace) -> None:
                with sdk.cond:
                    sdk.sent.append(dict(vars(cmd)))
                    sdk.cond.notify_all()

            def Send(self) -> int:
                return 0

        self.UDP = UDP
        self.HighCmd = SimpleNamespace
        self.HighState = SimpleNamespace

    def wait_sends(self, count: int) -> None:
        with self.cond:
            target = len(self.sent) + count
            assert self.cond.wait_for(lambda: len(self.sent) >= target, WAIT_S)

    def wait_for(self, predicate) -> dict:  # type: ignore[no-untyped-def]
        with self.cond:
            ok = self.cond.wait_for(lambda: self.sent and predicate(self.sent[-1]), WAIT_S)
            assert ok, f"no matching HighCmd; last: {self.sent[-1:]}"
            return self.sent[-1]


def test_velocity_walking_and_state() -> None:
    sdk = FakeSdk()
    sdk.state.position = [2.0, 1.0, 0.0]
    sdk.state.imu.rpy = [0.0, 0.0, math.pi / 2]
    with make_robot("go1", sdk=sdk) as robot:
        assert sdk.udp_args == (HIGHLEVEL, 8080, "192.168.123.161", 8082)
        robot.send_velocity(0.5, -0.2, 0.3)
        cmd = sdk.wait_for(lambda c: c["mode"] == MODE_WALK)
        assert cmd["levelFlag"] == HIGHLEVEL and cmd["gaitType"] == 1
        assert cmd["velocity"] == [0.5, -0.2] and cmd["yawSpeed"] == 0.3
        assert cmd["euler"] == [0.0, 0.0, 0.0] and cmd["bodyHeight"] == 0.0

        state = robot.read_state()
        assert (state.x, state.y, state.yaw) == (0.0, 0.0, 0.0)  # first state is the origin
        with sdk.cond:  # robot walks 1 m along its own heading (+y of the odometry frame)
            sdk.state.position = [2.0, 2.0, 0.0]
            sdk.state.velocity = [0.4, 0.1, 0.0]
            sdk.state.yawSpeed = -0.2
        sdk.wait_sends(2)  # a full loop after the change
        state = robot.read_state()
        assert (state.x, state.y, state.yaw) == pytest.approx((1.0, 0.0, 0.0))
        assert (state.vx, state.vy, state.yaw_rate) == pytest.approx((0.4, 0.1, -0.2))

        robot.stop()
        cmd = sdk.wait_for(lambda c: c["mode"] == MODE_FORCED_STAND)
        assert cmd["velocity"] == [0.0, 0.0] and cmd["yawSpeed"] == 0.0
    assert sdk.sent[-1]["mode"] == MODE_FORCED_STAND


def test_non_finite_velocity_is_refused() -> None:
    with Go1Robot(sdk=FakeSdk()) as robot:
        with pytest.raises(ValueError, match="yaw_rate=inf"):
            robot.send_velocity(0.0, 0.0, math.inf)
