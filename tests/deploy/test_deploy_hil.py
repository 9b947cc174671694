"""deploy.py end to end as a subprocess: the simulator with the FCD emulator in the loop.

Time bounds are read from the log (sim time, tick counts); the wall-clock timeouts only stop
a hung run.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
HANG_S = 300.0

pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="g++ not installed: cannot build the FCD emulator")


def deploy(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, str(ROOT / "deploy.py"), *args], cwd=ROOT, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )


def read_log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def check_complete(lines: list[dict]) -> tuple[dict, list[dict], dict]:
    header, *ticks, summary = lines
    assert header["type"] == "header" and summary["type"] == "summary"
    assert ticks and all(t["type"] == "tick" for t in ticks)
    assert [t["k"] for t in ticks] == list(range(len(ticks)))
    for key in ("median_s", "p99_s", "max_s"):
        assert summary["jitter"][key] is not None and summary["jitter"][key] >= 0.0
    return header, ticks, summary


@pytest.mark.slow
def test_hil_corridor_reaches_the_goal_and_exits_0(tmp_path):
    log = tmp_path / "hil.jsonl"
    proc = deploy("--controller", "baseline", "--robot", "sim", "--fcd", "emulator", "--scenario", "corridor",
                  "--time-scale", "1", "--log", str(log))
    out, err = proc.communicate(timeout=HANG_S)
    # real time (at twice the speed, CI runs on a loaded machine missed the 0.2 s telemetry
    # timeout); a machine too loaded to keep the 20 Hz loop still fails here
    assert proc.returncode == 0, f"{out[-2000:]}\n{err[-2000:]}"
    header, ticks, summary = check_complete(read_log(log))
    print(f"HIL corridor: {summary['t']:.2f} s sim, jitter {summary['jitter']}")
    assert header["config"]["fcd"] == "emulator" and header["reference_path"]
    assert summary["success"] and summary["reason"] == "goal reached"
    episode, path = header["env"]["episode"], np.asarray(header["reference_path"], dtype=float)[:, :2]
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert summary["t"] < episode["time_limit"] + episode["time_per_metre"] * length
    assert summary["fcd_state"] == "IDLE" and summary["robot_command"] == [0.0, 0.0, 0.0]
    # The firmware's force loop held the rope: measured load cell near the 18 N setpoint once walking.
    forces = [t["meas"]["force"] for t in ticks if t["t"] > 5.0]
    assert 15.0 < sum(forces) / len(forces) < 21.0
    # The emulator's reel is the sim's string, and the sim's tension its load cell.
    late = ticks[-1]
    assert late["fcd"]["state"] == "ACTIVE"
    assert abs(late["fcd"]["string_length"] - late["truth"]["string_length"]) < 1e-4
    assert abs(late["meas"]["force"] - late["truth"]["tension"]) < 3.0
    assert json.loads(out.strip().splitlines()[-1])["success"] is True


def test_sigterm_mid_run_is_a_safe_stop_with_a_complete_log(tmp_path):
    log = tmp_path / "term.jsonl"
    proc = deploy("--robot", "sim", "--fcd", "emulator", "--time-scale", "1", "--log", str(log))
    end = time.monotonic() + HANG_S
    while not (log.exists() and log.read_text().count('"type": "tick"') >= 60):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < end, "no ticks logged"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG_S)
    assert proc.returncode == 0, err
    _, ticks, summary = check_complete(read_log(log))
    assert summary["reason"] == "SIGTERM" and not summary["success"]
    assert summary["fcd_state"] == "IDLE" and summary["stop_errors"] == []
    assert summary["robot_stopped"] and summary["robot_command"] == [0.0, 0.0, 0.0]
    last = ticks[-1]
    assert last["stop"] and last["reason"] == "SIGTERM" and last["safe"] == [0.0, 0.0, 0.0, 0.0]
    assert not any(t["stop"] for t in ticks[:-1])



def test_hardware_path_with_a_stand_in_robot_and_the_standalone_emulator(tmp_path, monkeypatch):
    """What --robot laikago/go1 runs: odometry placed at the start pose, firmware FCD, a Perception."""
    import numpy as np

    import deploy.run as run_mod
    from deploy.robots import Robot, RobotState
    from deploy.run import RunConfig, run

    class Odometry(Robot):  # integrates its commands: a robot on a treadmill-free floor
        def __init__(self, clock) -> None:
            self.clock, self.v, self.pose, self.t = clock, (0.0, 0.0, 0.0), [0.0, 0.0, 0.0], clock()

        def send_velocity(self, vx, vy, yaw_rate) -> None:
            self.v = (vx, vy, yaw_rate)

        def read_state(self) -> RobotState:
            now = self.clock()
            dt, self.t = now - self.t, now
            self.pose = [self.pose[0] + self.v[0] * dt, self.pose[1] + self.v[1] * dt, self.pose[2] + self.v[2] * dt]
            return RobotState(*self.pose, *self.v, stamp=now)

        def stop(self) -> None:
            self.v = (0.0, 0.0, 0.0)

        def close(self) -> None:
            self.stop()

    class Blind:  # no camera: the UKF predicts the human from the rope alone
        def human_detection(self):
            return None

        def lidar_scan(self):
            return None

    robots: list[Odometry] = []
    monkeypatch.setattr(run_mod, "make_robot", lambda name, clock, **kw: robots.append(Odometry(clock)) or robots[-1])
    log = tmp_path / "hw.jsonl"
    summary = run(RunConfig(robot="laikago", fcd="emulator", max_time_s=1.0, log=log), perception=Blind())
    header, *ticks, _ = read_log(log)
    assert summary["reason"] == "time limit" and summary["fcd_state"] == "IDLE" and summary["stop_errors"] == []
    assert robots[0].v == (0.0, 0.0, 0.0)
    assert ticks[0]["meas"]["pose"] == header["odometry_origin"]  # odometry (0, 0, 0) is the scenario start
    assert ticks[-1]["fcd"]["state"] == "ACTIVE" and "truth" not in ticks[-1]
    assert np.isfinite(ticks[-1]["est"]["human"]).all()
