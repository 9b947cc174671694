"""Serial driver for the FCD (force control device) firmware.

One background thread reads telemetry and sends heartbeats; commands are
written from the caller's thread and, by default, confirmed through the
``cmd_seq``/``cmd_result`` fields of the telemetry that follows them.
If the port disappears the thread keeps trying to reopen it; a reopened
device is never re-armed automatically.
"""

from __future__ import annotations

import collections
import logging
import struct
import threading
import time
from types import TracebackType

import serial

from deploy.fcd.protocol import (
    CmdResult,
    Flag,
    FrameDecoder,
    MsgType,
    Packet,
    State,
    Telemetry,
    encode_frame,
    parse_telemetry,
    seq_at_or_after,
    set_force_payload,
)

log = logging.getLogger(__name__)

_HINTS = {
    CmdResult.BAD_STATE: "not allowed in this state (arm first; disarm() clears a FAULT)",
    CmdResult.BAD_VALUE: "value out of range",
    CmdResult.ESTOP: "the e-stop is active: release it, then disarm() to clear the fault",
    CmdResult.NO_SENSOR: "no load-cell reading yet: check the HX711 wiring",
}


class FcdError(Exception):
    """Base class of every driver error."""


class FcdTimeout(FcdError, TimeoutError):
    """The device did not answer in time."""


class FcdDisconnected(FcdError, ConnectionError):
    """The serial port is not open (unplugged, or not connected yet)."""


class FcdRejected(FcdError):
    """The device refused a command; ``result`` says why."""

    def __init__(self, command: MsgType, result: CmdResult | int, telemetry: Telemetry) -> None:
        self.command = command
        self.result = result
        self.telemetry = telemetry
        name = result.name if isinstance(result, CmdResult) else f"code {result}"
        hint = _HINTS.get(result, "") if isinstance(result, CmdResult) else ""
        super().__init__(
            f"FCD rejected {command.name}: {name}"
            + (f" ({hint})" if hint else "")
            + f"; device state {telemetry.state.name}, faults {telemetry.faults!r}"
        )


class FcdDriver:
    """FCD over a serial port. Use as a context manager: it disarms on exit."""

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        *,
        heartbeat_hz: float = 25.0,
        timeout_s: float = 1.0,
        connect_timeout_s: float = 3.0,
        reconnect: bool = True,
        history: int = 4096,
    ) -> None:
        if heartbeat_hz < 20.0:
            raise ValueError(f"heartbeat_hz={heartbeat_hz} is below 20 Hz: the FCD watchdog trips at 200 ms")
        if timeout_s <= 0 or connect_timeout_s <= 0:
            raise ValueError("timeout_s and connect_timeout_s must be > 0")
        self.port_name = port
        self.baudrate = baudrate
        self.timeout_s = timeout_s
        self.connect_timeout_s = connect_timeout_s
        self.reconnect = reconnect
        self.reconnects = 0  # successful reopenings after a lost port
        self._period = 1.0 / heartbeat_hz
        self._serial: serial.Serial | None = None
        self._tx_lock = threading.Lock()
        # One command in flight at a time: telemetry reports only the latest
        # command's result, so a later command would mask an earlier one.
        self._cmd_lock = threading.Lock()
        self._cond = threading.Condition()
        self._history: collections.deque[Telemetry] = collections.deque(maxlen=history)
        self._latest: Telemetry | None = None
        self._count = 0  # telemetry frames received
        self._decoder = FrameDecoder()
        self._seq: int | None = None  # next sequence number; None until synced
        self._clock: tuple[int, float] | None = None  # last raw us, unwrapped s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- lifecycle ---------------------------------------------------------
    def connect(self) -> None:
        """Open the port, wait for telemetry and for the load cell's first reading."""
        if self._thread is not None:
            raise FcdError("already connected; close() first")
        self._open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"fcd-{self.port_name}", daemon=True)
        self._thread.start()
        try:
            self._wait_synced(self.connect_timeout_s)
        except FcdTimeout:
            self.close()
            raise FcdTimeout(
                f"no telemetry from {self.port_name} within {self.connect_timeout_s} s: "
                "is it an FCD, at the right baud rate?"
            ) from None
        with self._cond:
            # Just after boot the load cell has not reported yet and ARM would be refused.
            if not self._cond.wait_for(self._sensor_ready, self.connect_timeout_s):
                log.warning("FCD on %s reports no load-cell reading yet; arm() will be refused", self.port_name)

    def _sensor_ready(self) -> bool:
        t = self._latest
        return t is not None and bool(t.flags & Flag.TARED)

    def close(self) -> None:
        """Stop the I/O thread and close the port (without disarming)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._drop_port()

    def __enter__(self) -> FcdDriver:
        self.connect()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if self.connected:
                self.disarm()
        except FcdError as e:
            log.warning("could not disarm the FCD on exit: %s", e)
        finally:
            self.close()

    @property
    def connected(self) -> bool:
        """Port open and sequence numbers synced with the device."""
        return self._serial is not None and self._seq is not None

    # -- commands ----------------------------------------------------------
    def arm(self, wait: bool = True) -> None:
        """IDLE -> ARMED: motor on, reel locked until the first set_force()."""
        self._command(MsgType.ARM, b"", wait)

    def disarm(self, wait: bool = True) -> None:
        """-> IDLE, motor off; clears a FAULT once its cause is gone."""
        self._command(MsgType.DISARM, b"", wait)

    def set_force(self, newtons: float, wait: bool = True) -> None:
        """Force setpoint [N], 0..FORCE_SET_MAX_N; ARMED -> ACTIVE."""
        self._command(MsgType.SET_FORCE, set_force_payload(newtons), wait)

    def hold(self, on: bool = True, wait: bool = True) -> None:
        """Lock the reel where it is (True) or resume the force loop (False)."""
        self._command(MsgType.HOLD, struct.pack("<B", 1 if on else 0), wait)

    def tare(self, wait: bool = True) -> None:
        """Zero the load cell; IDLE only, with the rope slack."""
        self._command(MsgType.TARE, b"", wait)

    # -- telemetry ---------------------------------------------------------
    @property
    def telemetry(self) -> Telemetry | None:
        """The latest telemetry, or None before the first."""
        return self._latest

    def wait_telemetry(self, timeout: float | None = None) -> Telemetry:
        """Block until a telemetry frame newer than the call arrives."""
        timeout = self.timeout_s if timeout is None else timeout
        with self._cond:
            start = self._count
            if not self._cond.wait_for(lambda: self._count > start, timeout):
                raise FcdTimeout(f"no telemetry from {self.port_name} within {timeout} s")
            assert self._latest is not None
            return self._latest

    def history(self) -> list[Telemetry]:
        """Recent telemetry, oldest first (bounded by the history size)."""
        with self._cond:
            return list(self._history)

    @property
    def rx_errors(self) -> int:
        """Frames from the device this driver dropped (bad CRC, framing)."""
        return self._decoder.errors

    # -- internals ---------------------------------------------------------
    def _command(self, msg_type: MsgType, payload: bytes, wait: bool) -> None:
        with self._cmd_lock:
            link = self.reconnects
            seq = self._send(msg_type, payload)
            if wait:
                self._confirm(msg_type, seq, link)

    def _confirm(self, msg_type: MsgType, seq: int, link: int) -> None:
        deadline = time.monotonic() + self.timeout_s
        with self._cond:
            while True:
                if self.reconnects != link or self._serial is None:
                    raise FcdDisconnected(f"{self.port_name} dropped before {msg_type.name} was confirmed")
                t = self._latest
                if t is not None and seq_at_or_after(t.last_seq, seq):
                    if t.cmd_seq != seq:
                        raise FcdError(f"{msg_type.name} (seq {seq}) was lost on the link; send it again")
                    if t.cmd_result != CmdResult.OK:
                        raise FcdRejected(msg_type, t.cmd_result, t)
                    return
                left = deadline - time.monotonic()
                if left <= 0:
                    raise FcdTimeout(f"{msg_type.name} not confirmed within {self.timeout_s} s")
                self._cond.wait(left)

    def _send(self, msg_type: MsgType, payload: bytes = b"") -> int:
        with self._tx_lock:
            port, seq = self._serial, self._seq
            if port is None or seq is None:
                raise FcdDisconnected(f"{self.port_name} is not connected")
            try:
                port.write(encode_frame(msg_type, seq, payload))
            except (serial.SerialException, OSError) as e:
                raise FcdDisconnected(f"write to {self.port_name} failed: {e}") from e
            self._seq = (seq + 1) & 0xFFFF
            return seq

    def _open(self) -> None:
        try:
            port = serial.Serial(self.port_name, self.baudrate, timeout=self._period / 2)
        except (serial.SerialException, OSError) as e:
            raise FcdDisconnected(f"cannot open {self.port_name}: {e}") from e
        port.reset_input_buffer()  # stale telemetry from before we opened
        self._decoder = FrameDecoder()
        self._clock = None
        self._serial = port

    def _drop_port(self) -> None:
        with self._tx_lock:
            port, self._serial, self._seq = self._serial, None, None
        with self._cond:
            self._latest = None  # telemetry of a lost link is no longer news
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    def _wait_synced(self, timeout: float) -> None:
        with self._cond:
            if not self._cond.wait_for(lambda: self._seq is not None, timeout):
                raise FcdTimeout(f"no telemetry from {self.port_name} within {timeout} s")

    def _run(self) -> None:
        next_ping = 0.0
        while not self._stop.is_set():
            port = self._serial
            if port is None:
                self._try_reopen()
                continue
            try:
                data = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError) as e:
                log.warning("lost %s: %s", self.port_name, e)
                self._drop_port()
                with self._cond:
                    self._cond.notify_all()
                continue
            if data:
                self._on_bytes(data)
            now = time.monotonic()
            if self._seq is not None and now >= next_ping:
                next_ping = now + self._period
                try:
                    self._send(MsgType.PING)
                except FcdDisconnected:
                    pass  # the read side notices and reconnects

    def _try_reopen(self) -> None:
        if not self.reconnect:
            self._stop.wait(self._period)
            return
        try:
            self._open()
        except FcdDisconnected:
            self._stop.wait(0.1)
            return
        self.reconnects += 1
        log.info("reopened %s", self.port_name)

    def _on_bytes(self, data: bytes) -> None:
        now = time.monotonic()
        for packet in self._decoder.feed(data):
            if packet.type != MsgType.TELEMETRY:
                continue
            try:
                t = parse_telemetry(packet, self._unwrap(packet), now)
            except ValueError:
                self._decoder.errors += 1
                continue
            with self._cond:
                if self._seq is None:
                    with self._tx_lock:
                        self._seq = (t.last_seq + 1) & 0xFFFF
                self._latest = t
                self._history.append(t)
                self._count += 1
                self._cond.notify_all()

    def _unwrap(self, packet: Packet) -> float | None:
        if len(packet.payload) < 4:
            return None
        raw = struct.unpack_from("<I", packet.payload)[0]
        if self._clock is not None:
            step = (raw - self._clock[0]) & 0xFFFFFFFF
            if step < 1 << 31:
                self._clock = (raw, self._clock[1] + step * 1e-6)
                return self._clock[1]
        self._clock = (raw, raw * 1e-6)  # first frame, or the device rebooted
        return self._clock[1]


__all__ = ["FcdDriver", "FcdError", "FcdTimeout", "FcdDisconnected", "FcdRejected", "State", "Telemetry"]
