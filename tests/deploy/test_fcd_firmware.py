"""The FCD firmware builds: host tests of the C++ core, and the AVR image."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from deploy.fcd.emulator import FIRMWARE_DIR


def _make(target: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["make", "-C", str(FIRMWARE_DIR), target], capture_output=True, text=True)


@pytest.mark.skipif(shutil.which("g++") is None, reason="g++ not installed: cannot build the C++ host tests")
def test_core_host_tests_pass():
    done = _make("test")
    assert done.returncode == 0, done.stdout + done.stderr
    summary = re.search(r"^(\d+) passed, (\d+) failed$", done.stdout, re.MULTILINE)
    assert summary is not None, done.stdout
    assert int(summary.group(1)) > 0 and summary.group(2) == "0"


ARDUINO_CORE = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino")


@pytest.mark.skipif(
    shutil.which("avr-g++") is None or not ARDUINO_CORE.is_dir(),
    reason="AVR toolchain missing: apt-get install gcc-avr avr-libc arduino-core-avr",
)
def test_firmware_builds_for_atmega2560():
    done = _make("firmware")
    assert done.returncode == 0, done.stdout + done.stderr
    hex_file = FIRMWARE_DIR / "build" / "fcd.hex"
    assert hex_file.is_file() and hex_file.read_text().startswith(":")
