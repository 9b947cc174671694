"""Laikago adapter against a stand-in high_lcm_server on LCM's in-process memq provider."""

from __future__ import annotations

import ctypes
import math
import threading
import time

import lcm
import pytest

from deploy.robots import RobotError, make_robot
from deploy.robots.base import STAND, PlanarOdometry, VelocityCommand
from deploy.robots.laikago import LaikagoConfig, LaikagoRobot, high_cmd_for
from deploy.robots.laikago_msgs import (
    HIGH_CMD_CHANNEL,
    HIGH_CMD_SIZE,
    HIGH_STATE_CHANNEL,
    HIGH_STATE_SIZE,
    HIGHLEVEL,
    MODE_FORCED_STAND,
    MODE_WALK,
    HighCmd,
    HighState,
    Imu,
)

WAIT_S = 5.0  # generous: the machine is shared; nothing asserts on time


# ctypes lays structs out by the platform C ABI: a mirror of comm.hpp's field
# order (natural alignment, no #pragma pack) checks our explicit struct formats.
class _Cartesian(ctypes.Structure):
    _fields_ = [("x", ctypes.c_float), ("y", ctypes.c_float), ("z", ctypes.c_float)]


class _Imu(ctypes.Structure):
    _fields_ = [
        ("quaternion", ctypes.c_float * 4),
        ("gyroscope", ctypes.c_float * 3),
        ("acceleration", ctypes.c_float * 3),
        ("rpy", ctypes.c_float * 3),
        ("temp", ctypes.c_float),
    ]


class _Led(ctypes.Structure):
    _fields_ = [("r", ctypes.c_uint8), ("g", ctypes.c_uint8), ("b", ctypes.c_uint8)]


class _HighState(ctypes.Structure):
    _fields_ = [
        ("levelFlag", ctypes.c_uint8),
        ("mode", ctypes.c_uint8),
        ("imu", _Imu),
        ("forwardSpeed", ctypes.c_float),
        ("sideSpeed", ctypes.c_float),
        ("rotateSpeed", ctypes.c_float),
        ("bodyHeight", ctypes.c_float),
        ("updownSpeed", ctypes.c_float),
        ("forwardPosition", _Cartesian),
        ("sidePosition", _Cartesian),
        ("footPosition2Body", _Cartesian * 4),
        ("footSpeed2Body", _Cartesian * 4),
        ("footForce", ctypes.c_float * 4),
        ("tick", ctypes.c_uint32),
        ("wirelessRemote", ctypes.c_uint8 * 40),
        ("crc", ctypes.c_uint32),
    ]


class _HighCmd(ctypes.Structure):
    _fields_ = [
        ("levelFlag", ctypes.c_uint8),
        ("mode", ctypes.c_uint8),
        ("forwardSpeed", ctypes.c_float),
        ("sideSpeed", ctypes.c_float),
        ("rotateSpeed", ctypes.c_float),
        ("bodyHeight", ctypes.c_float),
        ("footRaiseHeight", ctypes.c_float),
        ("yaw", ctypes.c_float),
        ("pitch", ctypes.c_float),
        ("roll", ctypes.c_float),
        ("led", _Led * 4),
        ("wirelessRemote", ctypes.c_uint8 * 40),
        ("crc", ctypes.c_uint32),
    ]


def test_layout_matches_the_c_struct_abi() -> None:
    assert HIGH_CMD_SIZE == ctypes.sizeof(_HighCmd) == 92
    assert HIGH_STATE_SIZE == ctypes.sizeof(_HighState) == 264


def test_high_cmd_bytes_match_the_c_struct() -> None:
    cmd = HighCmd(mode=MODE_WALK, forward_speed=0.25, side_speed=-0.5, rotate_speed=0.75, crc=7)
    c = _HighCmd.from_buffer_copy(cmd.encode())
    assert (c.levelFlag, c.mode) == (HIGHLEVEL, MODE_WALK)
    assert (c.forwardSpeed, c.sideSpeed, c.rotateSpeed) == (0.25, -0.5, 0.75)
    assert c.crc == 7
    assert HighCmd.decode(cmd.encode()) == cmd


def test_high_state_decodes_what_a_c_server_sends() -> None:
    c = _HighState()
    c.mode = MODE_WALK
    c.imu.rpy[2] = 90.0
    c.forwardSpeed, c.sideSpeed, c.rotateSpeed = 0.5, -0.125, 30.0
    c.footSpeed2Body[3].z = 2.5
    c.footForce[1] = 12.0
    c.tick = 123456
    c.wirelessRemote[39] = 9
    c.crc = 0xDEADBEEF
    state = HighState.decode(bytes(c))
    assert state.mode == MODE_WALK and state.imu.rpy[2] == 90.0
    assert (state.forward_speed, state.side_speed, state.rotate_speed) == (0.5, -0.125, 30.0)
    assert state.foot_speed_to_body[3] == (0.0, 0.0, 2.5)
    assert state.foot_force[1] == 12.0
    assert state.tick == 123456 and state.wireless_remote[39] == 9 and state.crc == 0xDEADBEEF
    assert HighState.decode(state.encode()) == state


@pytest.mark.parametrize("cls, size", [(HighCmd, HIGH_CMD_SIZE), (HighState, HIGH_STATE_SIZE)])
def test_wrong_size_is_a_clear_error(cls: type, size: int) -> None:
    with pytest.raises(ValueError, match=f"{cls.__name__} message is {size - 4} bytes"):
        cls.decode(bytes(size - 4))


def test_command_mapping_scales_and_clips() -> None:
    config = LaikagoConfig()
    walk = high_cmd_for(VelocityCommand(0.4, -0.1, 0.5, walking=True), config)
    assert walk.mode == MODE_WALK and walk.level_flag == HIGHLEVEL
    assert walk.forward_speed == pytest.approx(0.4)
    assert walk.side_speed == pytest.approx(-0.3)  # side_scale 3
    assert walk.rotate_speed == pytest.approx(0.5)
    back = high_cmd_for(VelocityCommand(-0.3, 0.5, -2.0, walking=True), config)
    assert back.forward_speed == pytest.approx(-0.6)  # backward_scale 2
    assert back.side_speed == 1.0 and back.rotate_speed == -1.0  # clipped to the SDK's -1..1
    stand = high_cmd_for(STAND, config)
    assert stand.mode == MODE_FORCED_STAND
    assert (stand.forward_speed, stand.side_speed, stand.rotate_speed) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "field, value", [("side_scale", 0.0), ("backward_scale", -1.0), ("body_height", 2.0)]
)
def test_bad_config_names_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        LaikagoConfig(**{field: value})


def test_odometry_integrates_in_the_start_frame() -> None:
    odo = PlanarOdometry()
    odo.update(0.0, math.radians(30.0), 1.0, 0.0)  # first sample defines yaw 0
    odo.update(0.05, math.radians(30.0), 1.0, 0.0)
    assert (odo.x, odo.y, odo.yaw) == pytest.approx((0.05, 0.0, 0.0))
    odo.update(0.1, math.radians(120.0), 1.0, 0.0)  # a jump to +90 deg: midpoint heading
    assert odo.yaw == pytest.approx(math.pi / 2)
    assert odo.x == pytest.approx(0.05 + 0.05 * math.cos(math.pi / 4))
    assert odo.y == pytest.approx(0.05 * math.sin(math.pi / 4))
    odo.update(5.0, math.radians(120.0), 1.0, 0.0)  # a gap is not integrated across
    assert odo.x == pytest.approx(0.05 + 0.05 * math.cos(math.pi / 4))


class FakeHighServer:
    """Plays high_lcm_server: takes every HighCmd, answers with a HighState."""

    def __init__(self, lc: lcm.LCM, state: HighState) -> None:
        self.lc = lc
        self.state = state
        self.commands: list[HighCmd] = []
        self.raw_sizes: set[int] = set()
        self._cond = threading.Condition()
        lc.subscribe(HIGH_CMD_CHANNEL, self._on_cmd)

    def _on_cmd(self, channel: str, data: bytes) -> None:
        with self._cond:
            self.raw_sizes.add(len(data))
            self.commands.append(HighCmd.decode(data))
            self._cond.notify_all()
        self.lc.publish(HIGH_STATE_CHANNEL, self.state.encode())

    def wait_for(self, predicate) -> HighCmd:  # type: ignore[no-untyped-def]
        with self._cond:
            ok = self._cond.wait_for(lambda: self.commands and predicate(self.commands[-1]), WAIT_S)
            assert ok, f"no matching HighCmd; last: {self.commands[-1:]}"
            return self.commands[-1]


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def lc() -> lcm.LCM:
    return lcm.LCM("memq://")  # in-process only: never multicast in tests


def _walking_state() -> HighState:
    return HighState(
        mode=MODE_WALK,
        imu=Imu(rpy=(0.0, 0.0, 45.0)),
        forward_speed=0.3,
        side_speed=-0.05,
        rotate_speed=-20.0,
    )


def test_exchange_with_the_server(lc: lcm.LCM) -> None:
    server = FakeHighServer(lc, _walking_state())
    clock = FakeClock()
    with make_robot("laikago", lc=lc, clock=clock) as robot:
        first = server.wait_for(lambda c: True)
        assert first.mode == MODE_FORCED_STAND  # stands until told to walk

        state = robot.read_state()
        assert state.vx == pytest.approx(0.3) and state.vy == pytest.approx(-0.05)
        assert state.yaw_rate == pytest.approx(math.radians(-20.0))
        assert state.yaw == 0.0 and state.stamp == clock.t  # odometry starts at the origin

        robot.send_velocity(0.4, 0.1, -0.5)
        cmd = server.wait_for(lambda c: c.mode == MODE_WALK)
        assert cmd.level_flag == HIGHLEVEL
        assert cmd.forward_speed == pytest.approx(0.4)
        assert cmd.side_speed == pytest.approx(0.3)
        assert cmd.rotate_speed == pytest.approx(-0.5)
        assert (cmd.yaw, cmd.pitch, cmd.roll, cmd.body_height) == (0.0, 0.0, 0.0, 0.0)

        robot.stop()
        cmd = server.wait_for(lambda c: c.mode == MODE_FORCED_STAND)
        assert (cmd.forward_speed, cmd.side_speed, cmd.rotate_speed) == (0.0, 0.0, 0.0)

        robot.send_velocity(0.2, 0.0, 0.0)
        server.wait_for(lambda c: c.mode == MODE_WALK)
    # leaving the block stops and closes: the last word on the wire is stand
    # (memq delivers only when someone handles; the robot's thread has ended)
    while lc.handle_timeout(0) > 0:
        pass
    assert server.commands[-1].mode == MODE_FORCED_STAND
    assert server.raw_sizes == {HIGH_CMD_SIZE}
    with pytest.raises(RobotError, match="closed"):
        robot.send_velocity(0.1, 0.0, 0.0)


def test_stale_command_falls_back_to_stand(lc: lcm.LCM) -> None:
    server = FakeHighServer(lc, _walking_state())
    clock = FakeClock()
    with LaikagoRobot(LaikagoConfig(cmd_timeout_s=0.25), lc=lc, clock=clock) as robot:
        robot.send_velocity(0.5, 0.0, 0.0)
        server.wait_for(lambda c: c.mode == MODE_WALK)
        clock.t += 0.3  # the controller went quiet
        cmd = server.wait_for(lambda c: c.mode == MODE_FORCED_STAND)
        assert cmd.forward_speed == 0.0


def test_non_finite_velocity_is_refused(lc: lcm.LCM) -> None:
    FakeHighServer(lc, _walking_state())
    with LaikagoRobot(lc=lc) as robot:
        with pytest.raises(ValueError, match="vy=nan"):
            robot.send_velocity(0.1, math.nan, 0.0)


def test_no_server_is_a_clear_error(lc: lcm.LCM) -> None:
    with LaikagoRobot(LaikagoConfig(first_state_timeout_s=0.05), lc=lc) as robot:
        with pytest.raises(RobotError, match="is high_lcm_server running"):
            robot.read_state()


def test_foreign_state_messages_are_ignored(lc: lcm.LCM) -> None:
    with LaikagoRobot(LaikagoConfig(first_state_timeout_s=0.05), lc=lc) as robot:
        lc.publish(HIGH_STATE_CHANNEL, bytes(100))  # e.g. a v3.x server's HighState
        deadline = time.monotonic() + WAIT_S
        while robot.bad_messages == 0 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert robot.bad_messages == 1
        with pytest.raises(RobotError):
            robot.read_state()


def test_make_robot_builds_the_config_and_rejects_unknown_names(lc: lcm.LCM) -> None:
    with make_robot("laikago", lc=lc, side_scale=-3.0) as robot:
        assert isinstance(robot, LaikagoRobot) and robot.config.side_scale == -3.0
    with pytest.raises(ValueError, match="unknown robot 'spot'; known: go1, laikago"):
        make_robot("spot")


class BrokenLcm:
    """An LCM whose receive fails, as when the network interface goes away."""

    def __init__(self) -> None:
        self.published: list[tuple[str, bytes]] = []

    def subscribe(self, channel: str, handler: object) -> object:
        return object()

    def unsubscribe(self, subscription: object) -> None:
        pass

    def handle_timeout(self, timeout_ms: int) -> int:
        raise OSError("lcm_handle() failed")

    def publish(self, channel: str, data: bytes) -> None:
        self.published.append((channel, data))


def test_a_failed_link_is_reported_and_stand_is_still_tried() -> None:
    broken = BrokenLcm()
    robot = LaikagoRobot(lc=broken)  # type: ignore[arg-type]
    with pytest.raises(RobotError, match="link failed: OSError"):
        robot.read_state()
    with pytest.raises(RobotError, match="link failed"):
        robot.send_velocity(0.1, 0.0, 0.0)
    robot.close()
    channel, data = broken.published[-1]
    assert channel == HIGH_CMD_CHANNEL and HighCmd.decode(data).mode == MODE_FORCED_STAND
