"""FCD wire protocol, the Python twin of firmware/fcd/src/fcd_protocol.h.

A frame is ``COBS(type u8 | seq u16 | payload | crc16 u16) 0x00``, little-endian,
floats IEEE-754 binary32, CRC-16/CCITT-FALSE over type, seq and payload.
"""

from __future__ import annotations

import binascii
import enum
import math
import struct
from dataclasses import dataclass

from cobs import cobs

FORCE_SET_MAX_N = 60.0  # firmware Config::force_set_max
MAX_PAYLOAD = 40
_MAX_ENCODED = 3 + MAX_PAYLOAD + 2 + 1  # one COBS overhead byte, delimiter excluded


class MsgType(enum.IntEnum):
    PING = 0x01
    ARM = 0x02
    DISARM = 0x03
    SET_FORCE = 0x04
    TARE = 0x05
    HOLD = 0x06
    TELEMETRY = 0x81


class State(enum.IntEnum):
    IDLE = 0
    ARMED = 1
    ACTIVE = 2
    FAULT = 3


class Fault(enum.IntFlag):
    ESTOP = 1
    WATCHDOG = 2
    OVERFORCE = 4
    SENSOR = 8


class Flag(enum.IntFlag):
    HOLD = 1
    ESTOP_IN = 2
    AT_LIMIT = 4
    RELEASED = 8
    TARED = 16


class CmdResult(enum.IntEnum):
    OK = 0
    BAD_STATE = 1
    BAD_VALUE = 2
    ESTOP = 3
    UNKNOWN = 4
    BAD_LENGTH = 5
    NO_SENSOR = 6


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF)."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """One delimited frame ready for the wire."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = struct.pack("<BH", msg_type, seq & 0xFFFF) + payload
    return cobs.encode(body + struct.pack("<H", crc16(body))) + b"\x00"


@dataclass(frozen=True)
class Packet:
    type: int
    seq: int
    payload: bytes


class FrameDecoder:
    """Splits a byte stream at 0x00 and keeps packets whose CRC checks out."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.errors = 0  # frames dropped: bad COBS, bad CRC, too short or too long

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        *frames, rest = self._buf.split(b"\x00")
        self._buf = bytearray(rest)
        if len(self._buf) > _MAX_ENCODED:  # no delimiter in sight: garbage
            self._buf.clear()
            self.errors += 1
        packets = []
        for frame in frames:
            if frame:
                packet = self._decode(bytes(frame))
                if packet is None:
                    self.errors += 1
                else:
                    packets.append(packet)
        return packets

    @staticmethod
    def _decode(frame: bytes) -> Packet | None:
        if len(frame) > _MAX_ENCODED:
            return None
        try:
            raw = cobs.decode(frame)
        except cobs.DecodeError:
            return None
        if len(raw) < 5 or crc16(raw[:-2]) != struct.unpack_from("<H", raw, len(raw) - 2)[0]:
            return None
        msg_type, seq = struct.unpack_from("<BH", raw)
        return Packet(msg_type, seq, raw[3:-2])


_TELEMETRY = struct.Struct("<IfffffBBBBHHH")  # 34 bytes, see README.md


@dataclass(frozen=True)
class Telemetry:
    """One device report. Duty +1 is full retract; reel speed + is paying out."""

    tx_seq: int
    t_us: int  # device clock, wraps every 2**32 us
    force_N: float
    setpoint_N: float
    reel_m: float
    reel_speed_mps: float
    duty: float
    state: State
    faults: Fault
    flags: Flag
    cmd_result: CmdResult | int
    last_seq: int  # last host frame accepted (any type)
    cmd_seq: int  # last non-ping command, whose outcome is cmd_result
    rx_errors: int  # frames the device rejected since boot (mod 2**16)
    t_device_s: float  # device clock unwrapped by the driver
    t_host_s: float = 0.0  # host time.monotonic() at reception


def parse_telemetry(packet: Packet, t_device_s: float | None = None, t_host_s: float = 0.0) -> Telemetry:
    """Telemetry from a TELEMETRY packet; ValueError if it is anything else."""
    if packet.type != MsgType.TELEMETRY or len(packet.payload) != _TELEMETRY.size:
        raise ValueError(f"not a telemetry packet: type {packet.type:#x}, {len(packet.payload)} bytes")
    t_us, force, setpoint, reel, speed, duty, state, faults, flags, result, last, cmd, errs = (
        _TELEMETRY.unpack(packet.payload)
    )
    try:
        cmd_result: CmdResult | int = CmdResult(result)
    except ValueError:
        cmd_result = result
    return Telemetry(
        tx_seq=packet.seq,
        t_us=t_us,
        force_N=force,
        setpoint_N=setpoint,
        reel_m=reel,
        reel_speed_mps=speed,
        duty=duty,
        state=State(state),
        faults=Fault(faults),
        flags=Flag(flags),
        cmd_result=cmd_result,
        last_seq=last,
        cmd_seq=cmd,
        rx_errors=errs,
        t_device_s=t_us * 1e-6 if t_device_s is None else t_device_s,
        t_host_s=t_host_s,
    )


def pack_telemetry(t: Telemetry) -> bytes:
    """Payload bytes of t (for tests and tools)."""
    return _TELEMETRY.pack(
        t.t_us, t.force_N, t.setpoint_N, t.reel_m, t.reel_speed_mps, t.duty,
        t.state, t.faults, t.flags, int(t.cmd_result), t.last_seq, t.cmd_seq, t.rx_errors,
    )


def set_force_payload(newtons: float) -> bytes:
    """SET_FORCE payload; ValueError unless 0 <= newtons <= FORCE_SET_MAX_N."""
    if not math.isfinite(newtons) or not 0.0 <= newtons <= FORCE_SET_MAX_N:
        raise ValueError(f"force setpoint {newtons!r} N is outside 0..{FORCE_SET_MAX_N} N")
    return struct.pack("<f", newtons)


def seq_at_or_after(a: int, b: int) -> bool:
    """True if sequence number a is b or up to half the range after it (mod 2**16)."""
    return ((a - b) & 0xFFFF) < 0x8000
