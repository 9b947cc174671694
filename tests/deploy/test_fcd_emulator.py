"""FcdDriver against the FCD emulator over a real pty.

Every time bound is read in the emulator's device clock (telemetry), never on
the wall clock; wall-clock timeouts below only stop a hung test.
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest
import serial

from deploy.fcd import CmdResult, Fault, FcdDriver, Flag, FcdEmulator, FcdRejected, State, Telemetry
from deploy.fcd.protocol import FrameDecoder, MsgType, encode_frame, parse_telemetry, set_force_payload

pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="g++ not installed: cannot build the FCD emulator")

WALL_LIMIT_S = 20.0


def wait_until(drv: FcdDriver, pred: Callable[[Telemetry], bool], wall_s: float = WALL_LIMIT_S) -> Telemetry:
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        t = drv.wait_telemetry(timeout=2.0)
        if pred(t):
            return t
    raise AssertionError("condition not reached")


def run_for(drv: FcdDriver, seconds: float) -> Telemetry:
    """Wait for `seconds` of device time."""
    t_end = drv.wait_telemetry().t_device_s + seconds
    return wait_until(drv, lambda t: t.t_device_s >= t_end)


def wait_wall(cond: Callable[[], bool], wall_s: float = WALL_LIMIT_S) -> None:
    end = time.monotonic() + wall_s
    while not cond():
        assert time.monotonic() < end, "condition not reached"
        time.sleep(0.02)


def test_force_step_10_to_30_meets_spec():
    with FcdEmulator(seed=1) as emu, FcdDriver(emu.port) as drv:
        drv.arm()
        drv.set_force(10.0)
        before = run_for(drv, 1.5)
        assert abs(before.force_N - 10.0) < 1.5
        drv.set_force(30.0)
        run_for(drv, 1.0)
        log = [t for t in drv.history() if t.t_device_s >= before.t_device_s]
        # The step happened after the last report of the old setpoint.
        t0 = max(t.t_device_s for t in log if t.setpoint_N == 10.0)
        after = [t for t in log if t.t_device_s > t0]
        t90 = next(t.t_device_s for t in after if t.force_N >= 28.0) - t0
        overshoot = (max(t.force_N for t in after) - 30.0) / 20.0
        settled = np.mean([t.force_N for t in after if t.t_device_s > t0 + 0.6])
        print(f"step 10->30 N: t90 {t90:.3f} s, overshoot {overshoot * 100:.1f} %, final {settled:.2f} N")
        assert t90 <= 0.3
        assert overshoot <= 0.10
        assert abs(settled - 30.0) < 0.5


def test_bad_frames_and_random_bytes_are_rejected_and_link_recovers():
    with FcdEmulator(seed=2) as emu, FcdDriver(emu.port) as drv:
        drv.arm()
        drv.set_force(15.0)
        t = run_for(drv, 0.5)
        errors0 = t.rx_errors
        ahead = (t.last_seq + 1000) & 0xFFFF  # would be accepted if intact
        disarm = encode_frame(MsgType.DISARM, ahead)
        corrupt = bytearray(disarm)
        corrupt[3] ^= 0x01
        injected = [
            bytes(corrupt),
            disarm[:4] + b"\x00",  # truncated
            encode_frame(MsgType.DISARM, t.last_seq),  # duplicate of an accepted seq
            encode_frame(MsgType.DISARM, (t.last_seq - 50) & 0xFFFF),  # stale replay
        ]
        junk = np.random.default_rng(1234).integers(0, 256, 100_000, dtype=np.uint8).tobytes()
        with serial.Serial(emu.port, 115200, write_timeout=10) as raw:  # a second, write-only handle
            for frame in injected:
                raw.write(frame)
            raw.write(junk + b"\x00")
            raw.flush()
        t = run_for(drv, 0.3)
        assert t.state is State.ACTIVE and t.faults == Fault(0)
        assert t.setpoint_N == 15.0
        assert (t.rx_errors - errors0) & 0xFFFF >= len(injected) + 100
        drv.set_force(20.0)
        t = run_for(drv, 1.0)
        assert t.state is State.ACTIVE and abs(t.force_N - 20.0) < 1.5


class RawHost:
    """A bare protocol host without the driver, to stop heartbeats at will."""

    def __init__(self, port: str) -> None:
        self.ser = serial.Serial(port, 115200, timeout=0.005)
        self.dec = FrameDecoder()
        self.log: list[Telemetry] = []
        self.seq: int | None = None

    def poll(self) -> None:
        for p in self.dec.feed(self.ser.read(max(1, self.ser.in_waiting))):
            if p.type == MsgType.TELEMETRY:
                t = parse_telemetry(p)
                self.log.append(t)
                if self.seq is None:
                    self.seq = (t.last_seq + 1) & 0xFFFF

    def send(self, msg_type: MsgType, payload: bytes = b"") -> int:
        assert self.seq is not None
        seq, self.seq = self.seq, (self.seq + 1) & 0xFFFF
        self.ser.write(encode_frame(msg_type, seq, payload))
        return seq

    def run_until(self, t_device_s: float, ping_every_s: float | None) -> None:
        end, next_ping = time.monotonic() + WALL_LIMIT_S, 0.0
        while not self.log or self.log[-1].t_device_s < t_device_s:
            assert time.monotonic() < end, "emulator stopped reporting"
            self.poll()
            if ping_every_s is not None and time.monotonic() >= next_ping:
                next_ping = time.monotonic() + ping_every_s
                self.send(MsgType.PING)


def test_watchdog_releases_tension_when_host_goes_quiet():
    with FcdEmulator(seed=3) as emu:
        host = RawHost(emu.port)
        while not (host.log and host.log[-1].flags & Flag.TARED):  # load cell has reported
            host.poll()
        host.send(MsgType.ARM)
        host.send(MsgType.SET_FORCE, set_force_payload(20.0))
        host.run_until(host.log[-1].t_device_s + 1.5, ping_every_s=0.04)
        final = host.send(MsgType.PING)
        n_before = len(host.log)
        host.run_until(host.log[-1].t_device_s + 1.2, ping_every_s=None)
        host.ser.close()
    log = host.log
    assert log[n_before - 1].state is State.ACTIVE and abs(log[n_before - 1].force_N - 20.0) < 1.5
    i_seen = next(i for i in range(n_before, len(log)) if log[i].last_seq == final)
    t_sent_after = log[i_seen - 1].t_device_s  # the last ping arrived after this report
    fault = next(t for t in log if t.state is State.FAULT)
    assert fault.faults & Fault.WATCHDOG
    assert 0.2 <= fault.t_device_s - t_sent_after <= 0.25
    assert fault.duty < 0.0  # backing the reel off
    released = next(t for t in log if t.state is State.FAULT and t.force_N < 1.0)
    print(f"watchdog: fault after {fault.t_device_s - t_sent_after:.3f} s, "
          f"force < 1 N after {released.t_device_s - t_sent_after:.3f} s")
    assert released.t_device_s - t_sent_after <= 0.6


def test_driver_reconnects_when_the_port_comes_back(tmp_path):
    link = tmp_path / "fcd_tty"
    first = FcdEmulator(link=link, seed=4).start()
    drv = FcdDriver(str(link))
    try:
        drv.connect()
        drv.arm()
        first.stop()
        wait_wall(lambda: not drv.connected)
        with FcdEmulator(link=link, seed=5):
            wait_wall(lambda: drv.connected)
            assert drv.reconnects == 1
            t = drv.wait_telemetry()
            assert t.state is State.IDLE  # a rebooted device is never re-armed for you
            drv.arm()
            drv.set_force(10.0)
            t = run_for(drv, 1.0)
            assert t.state is State.ACTIVE and abs(t.force_N - 10.0) < 1.5
            drv.disarm()
    finally:
        drv.close()
        first.stop()


def test_estop_drives_to_fault_and_zero_force():
    with FcdEmulator(seed=6) as emu, FcdDriver(emu.port) as drv:
        drv.arm()
        drv.set_force(25.0)
        run_for(drv, 1.0)
        emu.estop(True)
        t_fault = wait_until(drv, lambda t: t.state is State.FAULT)
        assert t_fault.faults & Fault.ESTOP
        zero = wait_until(drv, lambda t: t.force_N < 1.0 or t.t_device_s > t_fault.t_device_s + 2.0)
        assert zero.force_N < 1.0 and zero.t_device_s - t_fault.t_device_s <= 0.5
        with pytest.raises(FcdRejected) as refused:
            drv.disarm()
        assert refused.value.result is CmdResult.ESTOP
        with pytest.raises(FcdRejected, match="BAD_STATE"):
            drv.arm()
        emu.estop(False)
        wait_until(drv, lambda t: not t.flags & Flag.ESTOP_IN)
        drv.disarm()
        assert drv.wait_telemetry().state is State.IDLE


def test_hil_exchange_closes_the_loop_through_an_external_rope():
    K, L0, d = 200.0, 0.8, 1.3
    with FcdEmulator("hil", noise_N=0.0) as emu:
        stop = threading.Event()
        reel = [emu.exchange(0.0, 0.0)]

        def simulator() -> None:  # the external simulator's rope, stepped at 200 Hz
            while not stop.is_set():
                tension = K * max(0.0, d - reel[0] - L0)
                reel[0] = emu.exchange(tension, 0.005)
                time.sleep(0.005)

        sim = threading.Thread(target=simulator, daemon=True)
        sim.start()
        try:
            with FcdDriver(emu.port) as drv:
                drv.arm()
                drv.set_force(20.0)
                t = run_for(drv, 1.5)
        finally:
            stop.set()
            sim.join()
    assert t.state is State.ACTIVE and abs(t.force_N - 20.0) < 0.5
    assert abs(reel[0] - (d - L0 - 20.0 / K)) < 5e-3
