"""The run loop in-process with the simulator's own reel (``--fcd sim``), its safety paths,
the sensor adapter and the command line's argument errors."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

import deploy.run as run_mod
from deploy.hil import SimFcd
from deploy.robots import RobotState, make_robot
from deploy.robots.sim import SimConfig, SimRobot
from deploy.run import RunConfig, jitter_stats, parse_fcd, run
from deploy.sensors import FcdReading, MissingPerception, SensorAdapter, SimPerception

ROOT = Path(__file__).resolve().parents[2]


def read_log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_fcd_sim_quick_run_logs_every_tick(tmp_path):
    """At twice real time: at ten times, the 0.3 s localization timeout is 30 ms of wall clock,
    which a controller step on a loaded machine overran once (the run ended on the timeout)."""
    log = tmp_path / "sim.jsonl"
    summary = run(RunConfig(robot="sim", fcd="sim", time_scale=2.0, max_time_s=3.0, log=log))
    header, *ticks, last = read_log(log)
    assert last == json.loads(json.dumps(summary))
    assert header["type"] == "header" and header["config"]["fcd"] == "sim"
    assert summary["reason"] == "time limit" and not summary["success"]
    assert len(ticks) == 61 and ticks[-1]["t"] == pytest.approx(3.0)
    assert summary["fcd_state"] == "IDLE" and summary["robot_command"] == [0.0, 0.0, 0.0]
    # Plots read these per tick.
    tick = ticks[-1]
    for key in ("pose", "velocity", "force", "string_length"):
        assert key in tick["meas"]
    assert len(tick["est"]["human"]) == 2 and len(tick["truth"]["robot"]) == 3
    assert tick["fcd"]["state"] == "ACTIVE" and tick["safe"][3] > 0.0
    # The robot walked off toward the goal under the controller.
    assert tick["truth"]["robot"][0] > ticks[0]["truth"]["robot"][0] + 0.3


def test_stale_fcd_telemetry_stops_the_robot_and_releases(tmp_path, monkeypatch):
    class StaleAfterTen(SimFcd):
        calls = 0

        def reading(self) -> FcdReading | None:
            r = super().reading()
            StaleAfterTen.calls += 1
            return r if StaleAfterTen.calls <= 10 else FcdReading(**{**r.__dict__, "age_s": 0.5})

    monkeypatch.setattr(run_mod, "SimFcd", StaleAfterTen)
    summary = run(RunConfig(robot="sim", fcd="sim", time_scale=10.0, log=tmp_path / "stale.jsonl"))
    assert "FCD telemetry is 0.500 s old" in summary["reason"] and summary["ticks"] == 11
    assert summary["fcd_state"] == "IDLE" and summary["robot_command"] == [0.0, 0.0, 0.0]


def test_controller_exception_is_a_safe_stop(tmp_path, monkeypatch):
    class Broken:
        name = "broken"

        def reset(self, info) -> None:
            self.k = 0

        def act(self, obs):
            self.k += 1
            if self.k > 5:
                raise RuntimeError("solver diverged")
            return np.array([0.5, 0.0, 0.0, 0.0])

    monkeypatch.setattr(run_mod, "make_controller", lambda name: (Broken(), {"traction": "fcd"}))
    summary = run(RunConfig(robot="sim", fcd="sim", time_scale=10.0, log=tmp_path / "broken.jsonl"))
    assert summary["reason"] == "controller raised RuntimeError: solver diverged"
    ticks = read_log(tmp_path / "broken.jsonl")[1:-1]
    assert ticks[-1]["stop"] and ticks[-1]["safe"] == [0.0, 0.0, 0.0, 0.0]


def test_sensor_adapter_places_odometry_on_the_map_and_reads_the_fcd():
    robot = make_robot("sim")
    try:
        cfg = robot.env.cfg
        state = RobotState(1.0, 0.0, math.pi / 2, 0.5, 0.0, 0.1, stamp=0.0)
        robot.read_state = lambda: state  # a known odometry reading, 0.25 s old
        fcd = SimFcd(robot, clock=lambda: 0.0)
        origin = (2.0, 1.0, math.pi / 2)
        m = SensorAdapter(robot, fcd, SimPerception(robot), cfg, origin, clock=lambda: 0.25).read()
        x, y, yaw = m.pose
        assert (x, y) == pytest.approx((2.0, 2.0)) and abs(math.cos(yaw) + 1.0) < 1e-12  # 1 m along +y, facing -x
        assert m.velocity_world == pytest.approx((-0.5, 0.0, 0.1), abs=1e-12)
        assert m.loc_age_s == pytest.approx(0.25)
        assert m.fcd_age_s == 0.0
        assert m.string_length == robot.env.traction.string_length
        assert len(m.lidar) == cfg.sensors.lidar_beams
    finally:
        robot.close()


@pytest.mark.parametrize("scenario", ["corridor", "l_turn"])
def test_hardware_gets_the_sims_scenario_and_start_without_a_simulator(scenario, monkeypatch):
    sim_config = SimConfig(scenario, seed=3, overrides={"traction": "fcd"})
    sim = SimRobot(sim_config)
    try:
        expected, pose = sim.info, sim.env.robot.pose()
    finally:
        sim.close()
    info, start = run_mod.scenario_start(sim_config)
    assert info.name == expected.name and info.dt == expected.dt and info.config == expected.config
    np.testing.assert_array_equal(info.goal, expected.goal)
    np.testing.assert_array_equal(info.reference_path.points, expected.reference_path.points)
    assert start == pytest.approx(pose, abs=1e-9)

    class Built(Exception):
        pass

    def no_sim(*args, **kwargs):
        raise AssertionError("a SimRobot was started")

    def robot(*args, **kwargs):
        raise Built  # the scenario is read by now

    monkeypatch.setattr(run_mod, "SimRobot", no_sim)
    monkeypatch.setattr(run_mod, "make_robot", robot)
    with pytest.raises(Built), contextlib.ExitStack() as stack:
        cfg = RunConfig(robot="laikago", fcd="serial:/dev/null", scenario=scenario, seed=3)
        run_mod._build(cfg, {"traction": "fcd"}, run_mod.LoopClock(1.0), object(), stack)


def test_hardware_without_perception_says_what_to_provide():
    with pytest.raises(NotImplementedError, match="deploy.sensors.Perception"):
        MissingPerception("laikago")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fcd": "serial:"}, "serial:/dev/ttyACM0"),
        ({"fcd": "usb"}, "emulator, sim, serial:PORT"),
        ({"robot": "spot"}, "unknown robot 'spot'"),
        ({"robot": "laikago", "fcd": "sim"}, "needs --robot sim"),
        ({"robot": "sim", "fcd": "serial:/dev/ttyACM0"}, "cannot feed a real FCD"),
        ({"robot": "go1", "time_scale": 2.0}, "hardware runs in real time"),
        ({"time_scale": 0.0}, "--time-scale"),
        ({"controller": "nope"}, "unknown controller 'nope'"),
        ({"max_time_s": -1.0}, "--max-time"),
    ],
)
def test_bad_configs_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        RunConfig(**kwargs)


def test_cli_errors_exit_2_with_the_reason(capsys):
    spec = importlib.util.spec_from_file_location("deploy_cli", ROOT / "deploy.py")
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    assert cli.main(["--fcd", "serial:"]) == 2
    assert "--fcd serial: needs the port" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["--robot", "spot"])
    assert exc.value.code == 2 and "invalid choice: 'spot'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert "serial:PORT" in capsys.readouterr().out


def test_parse_fcd_and_jitter_stats():
    assert parse_fcd("serial:/dev/ttyACM0") == ("serial", "/dev/ttyACM0")
    assert parse_fcd("emulator") == ("emulator", None)
    stats = jitter_stats([0.0, 0.05, 0.101, 0.15], 0.05)
    assert stats["max_s"] == pytest.approx(0.001) and stats["median_s"] == pytest.approx(0.001)
