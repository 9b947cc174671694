"""Launch the FCD emulator (firmware core + plant model on a pseudo-terminal).

``FcdEmulator`` builds ``firmware/fcd/build/fcd_emulator`` with make when needed,
starts it and talks to its control socket. ``.port`` is the serial device to
give ``FcdDriver``. In ``"hil"`` mode an external simulator owns the rope and the
device clock: each ``exchange(tension_N, dt)`` advances the emulator by dt at
that tension and returns the reel (string) length.
"""

from __future__ import annotations

import math
import os
import selectors
import shutil
import socket
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Literal

FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware" / "fcd"
BINARY_ENV = "GUIDEDOG_FCD_EMULATOR"  # path of a prebuilt emulator binary


class EmulatorError(RuntimeError):
    """The emulator could not be built, started or talked to."""


@dataclass(frozen=True)
class PlantState:
    """Ground truth of the standalone plant (HIL: tension as last supplied)."""

    t_device_s: float
    tension_N: float
    reel_m: float
    distance_m: float


def build_emulator() -> Path:
    """Run ``make emulator`` in firmware/fcd; return the binary's path."""
    if not (FIRMWARE_DIR / "Makefile").is_file():
        raise EmulatorError(f"{FIRMWARE_DIR} not found: set {BINARY_ENV} to a built fcd_emulator")
    if shutil.which("make") is None or shutil.which(os.environ.get("CXX", "g++")) is None:
        raise EmulatorError("building the FCD emulator needs make and g++ (apt-get install build-essential)")
    done = subprocess.run(["make", "-C", str(FIRMWARE_DIR), "emulator"], capture_output=True, text=True)
    if done.returncode != 0:
        raise EmulatorError(f"make emulator failed:\n{done.stdout}\n{done.stderr}")
    return FIRMWARE_DIR / "build" / "fcd_emulator"


class FcdEmulator:
    """The emulator as a context manager; see the module docstring."""

    def __init__(
        self,
        mode: Literal["standalone", "hil"] = "standalone",
        *,
        link: str | os.PathLike[str] | None = None,
        seed: int = 0,
        noise_N: float = 0.3,
        distance_m: float = 1.35,
        dist_amp_m: float = 0.0,
        dist_period_s: float = 8.0,
        speed: float = 1.0,
        binary: str | os.PathLike[str] | None = None,
        start_timeout_s: float = 10.0,
    ) -> None:
        if mode not in ("standalone", "hil"):
            raise ValueError(f"mode={mode!r}: use 'standalone' or 'hil'")
        if not noise_N >= 0.0:
            raise ValueError(f"noise_N={noise_N} must be >= 0")
        if not speed > 0.0:
            raise ValueError(f"speed={speed} must be > 0")
        if mode == "hil" and speed != 1.0:
            raise ValueError("speed applies to standalone mode; in HIL the simulator sets the pace")
        self.mode = mode
        self.link = None if link is None else str(link)
        self._args = [
            "--seed", str(seed), "--noise", repr(noise_N), "--distance", repr(distance_m),
            "--dist-amp", repr(dist_amp_m), "--dist-period", repr(dist_period_s), "--speed", repr(speed),
        ]
        self._binary = binary
        self._start_timeout_s = start_timeout_s
        self._proc: subprocess.Popen[bytes] | None = None
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._sock: socket.socket | None = None
        self._sock_file = None
        self.pty: str | None = None

    # -- lifecycle ---------------------------------------------------------
    def start(self) -> FcdEmulator:
        if self._proc is not None:
            raise EmulatorError("emulator already running")
        binary = self._binary or os.environ.get(BINARY_ENV) or build_emulator()
        self._tmp = tempfile.TemporaryDirectory(prefix="fcd_emu_")
        ctl = os.path.join(self._tmp.name, "ctl.sock")
        cmd = [str(binary), "--ctl", ctl, *self._args]
        if self.mode == "hil":
            cmd.append("--hil")
        if self.link is not None:
            cmd += ["--link", self.link]
        self._proc = subprocess.Popen(cmd, stdout=subprocess.PIPE)
        try:
            self._read_banner()
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self._sock.connect(ctl)
            self._sock_file = self._sock.makefile("r")
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Terminate the emulator; its pty and --link disappear."""
        if self._sock is not None:
            self._sock_file.close()
            self._sock.close()
            self._sock = self._sock_file = None
        if self._proc is not None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            self._proc.stdout.close()
            self._proc = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> FcdEmulator:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    @property
    def port(self) -> str:
        """Serial device for the driver: the --link path if given, else the pty."""
        if self.pty is None:
            raise EmulatorError("emulator not started")
        return self.link or self.pty

    # -- side channel ------------------------------------------------------
    def exchange(self, tension_N: float, dt: float) -> float:
        """HIL: advance dt seconds at this rope tension; return the reel length [m]."""
        if self.mode != "hil":
            raise EmulatorError("exchange() needs mode='hil'")
        if not (math.isfinite(tension_N) and tension_N >= 0.0):
            raise ValueError(f"tension_N={tension_N} must be finite and >= 0")
        if not 0.0 <= dt <= 1.0:
            raise ValueError(f"dt={dt} must be within 0..1 s")
        reel, _ = self._ask(f"x {tension_N:.6f} {dt:.6f}").split()
        return float(reel)

    def estop(self, pressed: bool = True) -> None:
        """Press (True) or release (False) the emulated e-stop button."""
        self._ask(f"estop {1 if pressed else 0}")

    def plant(self) -> PlantState:
        """The plant's ground truth now."""
        t_us, tension, reel, dist = self._ask("plant").split()
        return PlantState(int(t_us) * 1e-6, float(tension), float(reel), float(dist))

    def _ask(self, line: str) -> str:
        if self._sock is None:
            raise EmulatorError("emulator not started")
        self._sock.sendall(line.encode() + b"\n")
        reply = self._sock_file.readline().strip()
        if not reply or reply.startswith("err"):
            raise EmulatorError(f"emulator answered {reply!r} to {line!r}")
        return reply

    def _read_banner(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        fd = self._proc.stdout.fileno()
        banner = b""
        with selectors.DefaultSelector() as sel:
            sel.register(fd, selectors.EVENT_READ)
            while b"ready\n" not in banner:
                if not sel.select(self._start_timeout_s):
                    raise EmulatorError(f"emulator did not start within {self._start_timeout_s} s")
                chunk = os.read(fd, 4096)
                if not chunk:
                    raise EmulatorError(f"emulator exited with code {self._proc.wait()}")
                banner += chunk
        for line in banner.decode().splitlines():
            key, _, value = line.partition(" ")
            if key == "pty":
                self.pty = value
