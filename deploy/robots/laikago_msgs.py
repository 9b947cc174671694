"""Byte layouts of the Laikago SDK's HighCmd / HighState as high_lcm_server relays them.

The Laikago SDK (laikago_sdk v1.x, namespace ``laikago``) publishes the raw bytes
of its C structs on LCM: no LCM type hash, no fingerprint, just ``sizeof(T)``
bytes. Its ``comm.hpp`` declares the structs without ``#pragma pack``, so the
compiler's natural alignment applies (x86-64 and aarch64 alike: 4-byte floats
and uint32 aligned to 4). The two padding bytes after ``levelFlag, mode`` are
written out explicitly below ("2x"); the standard-size little-endian format
("<") adds no padding of its own, so the layout here is the same on every host.
See deploy/robots/README.md for the sources and what is assumed.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

HIGH_CMD_CHANNEL = "LCM_High_Cmd"
HIGH_STATE_CHANNEL = "LCM_High_State"

HIGHLEVEL = 0x00  # laikago::HIGHLEVEL (the later unitree_legged_sdk uses 0xee)

MODE_IDLE = 0
MODE_FORCED_STAND = 1
MODE_WALK = 2

# levelFlag, mode, 2 pad | forwardSpeed sideSpeed rotateSpeed bodyHeight
# footRaiseHeight yaw pitch roll | LED[4] (r,g,b) | wirelessRemote[40] | crc
_HIGH_CMD = struct.Struct("<BB2x8f12B40sI")

# levelFlag, mode, 2 pad | IMU: quaternion[4] gyroscope[3] acceleration[3] rpy[3]
# temp | forwardSpeed sideSpeed rotateSpeed bodyHeight updownSpeed |
# forwardPosition (x,y,z) sidePosition (x,y,z) | footPosition2Body[4] (x,y,z) |
# footSpeed2Body[4] (x,y,z) | footForce[4] | tick | wirelessRemote[40] | crc
_HIGH_STATE = struct.Struct("<BB2x14f5f6f12f12f4fI40sI")

HIGH_CMD_SIZE = _HIGH_CMD.size  # 92
HIGH_STATE_SIZE = _HIGH_STATE.size  # 264

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class HighCmd:
    """laikago::HighCmd. Speeds and attitude are normalised to -1..1 by the SDK."""

    level_flag: int = HIGHLEVEL
    mode: int = MODE_IDLE
    forward_speed: float = 0.0
    side_speed: float = 0.0
    rotate_speed: float = 0.0
    body_height: float = 0.0
    foot_raise_height: float = 0.0
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    led: tuple[int, ...] = (0,) * 12  # 4 x (r, g, b)
    wireless_remote: bytes = bytes(40)
    crc: int = 0

    def encode(self) -> bytes:
        if len(self.led) != 12:
            raise ValueError(f"HighCmd.led needs 12 values (4 x rgb), got {len(self.led)}")
        if len(self.wireless_remote) != 40:
            raise ValueError(
                f"HighCmd.wireless_remote needs 40 bytes, got {len(self.wireless_remote)}"
            )
        return _HIGH_CMD.pack(
            self.level_flag,
            self.mode,
            self.forward_speed,
            self.side_speed,
            self.rotate_speed,
            self.body_height,
            self.foot_raise_height,
            self.yaw,
            self.pitch,
            self.roll,
            *self.led,
            self.wireless_remote,
            self.crc,
        )

    @classmethod
    def decode(cls, data: bytes) -> HighCmd:
        _check_size("HighCmd", data, HIGH_CMD_SIZE)
        v = _HIGH_CMD.unpack(data)
        return cls(v[0], v[1], *v[2:10], led=tuple(v[10:22]), wireless_remote=v[22], crc=v[23])


@dataclass(frozen=True)
class Imu:
    """laikago::IMU. Units as comm.hpp states them: gyroscope deg/s, rpy deg."""

    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    gyroscope: Vec3 = (0.0, 0.0, 0.0)
    acceleration: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    temp: float = 0.0


@dataclass(frozen=True)
class HighState:
    """laikago::HighState. forwardSpeed/sideSpeed m/s, rotateSpeed deg/s (see README)."""

    level_flag: int = HIGHLEVEL
    mode: int = MODE_IDLE
    imu: Imu = field(default_factory=Imu)
    forward_speed: float = 0.0
    side_speed: float = 0.0
    rotate_speed: float = 0.0
    body_height: float = 0.0
    updown_speed: float = 0.0
    forward_position: Vec3 = (0.0, 0.0, 0.0)
    side_position: Vec3 = (0.0, 0.0, 0.0)
    foot_position_to_body: tuple[Vec3, ...] = ((0.0, 0.0, 0.0),) * 4
    foot_speed_to_body: tuple[Vec3, ...] = ((0.0, 0.0, 0.0),) * 4
    foot_force: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    tick: int = 0
    wireless_remote: bytes = bytes(40)
    crc: int = 0

    def encode(self) -> bytes:
        imu = self.imu
        return _HIGH_STATE.pack(
            self.level_flag,
            self.mode,
            *imu.quaternion,
            *imu.gyroscope,
            *imu.acceleration,
            *imu.rpy,
            imu.temp,
            self.forward_speed,
            self.side_speed,
            self.rotate_speed,
            self.body_height,
            self.updown_speed,
            *self.forward_position,
            *self.side_position,
            *(c for p in self.foot_position_to_body for c in p),
            *(c for p in self.foot_speed_to_body for c in p),
            *self.foot_force,
            self.tick,
            self.wireless_remote,
            self.crc,
        )

    @classmethod
    def decode(cls, data: bytes) -> HighState:
        _check_size("HighState", data, HIGH_STATE_SIZE)
        v = _HIGH_STATE.unpack(data)
        imu = Imu(
            quaternion=v[2:6], gyroscope=v[6:9], acceleration=v[9:12], rpy=v[12:15], temp=v[15]
        )
        return cls(
            level_flag=v[0],
            mode=v[1],
            imu=imu,
            forward_speed=v[16],
            side_speed=v[17],
            rotate_speed=v[18],
            body_height=v[19],
            updown_speed=v[20],
            forward_position=v[21:24],
            side_position=v[24:27],
            foot_position_to_body=_triples(v[27:39]),
            foot_speed_to_body=_triples(v[39:51]),
            foot_force=v[51:55],
            tick=v[55],
            wireless_remote=v[56],
            crc=v[57],
        )


def _triples(values: tuple[float, ...]) -> tuple[Vec3, ...]:
    return tuple(tuple(values[i : i + 3]) for i in range(0, len(values), 3))  # type: ignore[misc]


def _check_size(name: str, data: bytes, expected: int) -> None:
    if len(data) != expected:
        raise ValueError(
            f"{name} message is {len(data)} bytes, expected {expected}: the server was "
            "built from another SDK version than laikago_sdk v1.x (see deploy/robots/README.md)"
        )
