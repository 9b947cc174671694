"""The Python FCD codec: framing, CRC, telemetry layout, input checks."""

import math

import numpy as np
import pytest

from deploy.fcd.protocol import (
    CmdResult,
    Fault,
    Flag,
    FrameDecoder,
    MsgType,
    State,
    Telemetry,
    crc16,
    encode_frame,
    pack_telemetry,
    parse_telemetry,
    seq_at_or_after,
    set_force_payload,
)


def test_crc16_is_ccitt_false():
    assert crc16(b"123456789") == 0x29B1


def test_frame_roundtrip_keeps_zero_bytes_and_delimits():
    payload = bytes([0, 1, 0, 0, 255, 0])
    frame = encode_frame(MsgType.SET_FORCE, 0x1200, payload)
    assert frame.endswith(b"\x00") and b"\x00" not in frame[:-1]
    dec = FrameDecoder()
    (packet,) = dec.feed(frame)
    assert (packet.type, packet.seq, packet.payload) == (MsgType.SET_FORCE, 0x1200, payload)
    assert dec.errors == 0


def test_decoder_drops_corrupt_truncated_and_garbage_then_recovers():
    good = encode_frame(MsgType.ARM, 5)
    corrupt = bytearray(good)
    corrupt[2] ^= 0x40
    dec = FrameDecoder()
    assert dec.feed(bytes(corrupt)) == []
    assert dec.feed(good[:3] + b"\x00") == []
    rng = np.random.default_rng(0)
    dec.feed(rng.integers(1, 256, 500, dtype=np.uint8).tobytes())  # no delimiter at all
    assert dec.errors >= 3
    packets = dec.feed(b"\x00" + good)
    assert [p.seq for p in packets] == [5]


def test_decoder_survives_random_bytes():
    rng = np.random.default_rng(42)
    dec = FrameDecoder()
    for _ in range(10):
        dec.feed(rng.integers(0, 256, 10_000, dtype=np.uint8).tobytes())
    assert dec.errors > 0
    assert [p.seq for p in dec.feed(b"\x00" + encode_frame(MsgType.PING, 9))] == [9]


def test_telemetry_layout_roundtrip():
    t = Telemetry(
        tx_seq=3, t_us=123456, force_N=12.5, setpoint_N=15.0, reel_m=0.42, reel_speed_mps=-0.1,
        duty=0.25, state=State.ACTIVE, faults=Fault.WATCHDOG | Fault.ESTOP, flags=Flag.TARED,
        cmd_result=CmdResult.BAD_VALUE, last_seq=77, cmd_seq=70, rx_errors=4, t_device_s=0.123456,
    )
    payload = pack_telemetry(t)
    assert len(payload) == 34
    (packet,) = FrameDecoder().feed(encode_frame(MsgType.TELEMETRY, 3, payload))
    back = parse_telemetry(packet)
    assert back.state is State.ACTIVE and back.faults == Fault.WATCHDOG | Fault.ESTOP
    assert back.cmd_result is CmdResult.BAD_VALUE and back.last_seq == 77 and back.cmd_seq == 70
    assert math.isclose(back.reel_m, 0.42, rel_tol=1e-6) and math.isclose(back.t_device_s, 0.123456)
    with pytest.raises(ValueError, match="not a telemetry"):
        parse_telemetry(FrameDecoder().feed(encode_frame(MsgType.PING, 1))[0])


@pytest.mark.parametrize("bad", [-1.0, 60.5, float("nan"), float("inf")])
def test_set_force_payload_rejects_bad_setpoints(bad):
    with pytest.raises(ValueError, match="force setpoint"):
        set_force_payload(bad)


def test_sequence_comparison_wraps():
    assert seq_at_or_after(5, 5) and seq_at_or_after(2, 65530) and not seq_at_or_after(65530, 2)
