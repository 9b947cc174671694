"""The deployment run loop: sensors -> UKF -> controller -> safety supervisor -> robot + FCD.

Each tick (``rates.control_hz``, 20 Hz, scheduled on absolute deadlines of ``time.monotonic``):

1. ``--robot sim``: the simulator advances one control period (HIL: exchanging tension and
   reel length with the emulated FCD at its 80 Hz loop rate);
2. the sensor adapter reads odometry/localization, the human detection, the LiDAR and the FCD
   telemetry; ``ObservationBuilder`` runs the UKF and builds the observation;
3. the controller acts; ``SafetySupervisor`` clamps and rate-limits the command and stops on
   stale FCD telemetry or localization, an FCD fault, a controller exception or a signal;
4. the robot gets the velocity, the FCD the force setpoint; one JSONL line is written.

The run ends on the goal, a collision (sim), the time limit, a safety stop, SIGINT or SIGTERM;
then the robot is stopped, the FCD set to 0 N and disarmed, and a summary line closes the log.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import json
import math
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from agents.registry import make_controller, parse_name
from deploy.fcd import FcdDriver, FcdEmulator
from deploy.hil import DriverFcd, FcdLink, HilRope, SimFcd
from deploy.robots import ROBOTS, Robot, make_robot
from deploy.robots.sim import SimConfig, SimRobot
from deploy.safety import SafeCommand, SafetyLimits, SafetySupervisor, install_signal_handlers
from deploy.sensors import Measurements, MissingPerception, Perception, SensorAdapter, SimPerception
from guide_env.config import EnvConfig, load_env_config
from guide_env.controller import ActionScale, ControllerStepper, ScenarioInfo
from guide_env.geometry import base_from_fixed_point, body_circles
from guide_env.maps import MapError
from guide_env.observation import ObservationBuilder
from guide_env.planning import env_planner_params, episode_reference_path
from guide_env.scenarios import load_scenario

LOG_VERSION = 1
OPERATOR_STOPS = ("SIGINT", "SIGTERM")
MAX_TIME_SCALE = 10.0


def parse_fcd(spec: str) -> tuple[str, str | None]:
    """``emulator``, ``sim`` or ``serial:PORT`` -> (kind, port)."""
    if spec in ("emulator", "sim"):
        return spec, None
    kind, sep, port = spec.partition(":")
    if kind == "serial" and sep:
        if not port:
            raise ValueError("--fcd serial: needs the port, e.g. --fcd serial:/dev/ttyACM0")
        return "serial", port
    raise ValueError(f"--fcd {spec!r} is not one of: emulator, sim, serial:PORT (e.g. serial:/dev/ttyACM0)")


@dataclass(frozen=True)
class RunConfig:
    """One deployment run; see ``deploy.py --help`` for each field."""

    controller: str = "baseline"
    robot: str = "sim"
    fcd: str = "emulator"
    scenario: str = "corridor"
    log: Path = Path("runs/deploy.jsonl")
    seed: int = 0
    time_scale: float = 1.0
    max_time_s: float | None = None  # default: the env's time limit for the route (EpisodeConfig.limit_for)
    env_config: str | None = None
    robot_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        parse_name(self.controller)  # ValueError listing the known controllers
        if self.robot not in ROBOTS:
            raise ValueError(f"unknown robot {self.robot!r}; known: {', '.join(sorted(ROBOTS))}")
        kind, _ = parse_fcd(self.fcd)
        sim = self.robot == "sim"
        if kind == "sim" and not sim:
            raise ValueError("--fcd sim is the simulator's own reel: it needs --robot sim")
        if kind == "serial" and sim:
            raise ValueError("--robot sim owns the rope, so it cannot feed a real FCD: use --fcd emulator or --fcd sim")
        if not (math.isfinite(self.time_scale) and 0.0 < self.time_scale <= MAX_TIME_SCALE):
            raise ValueError(f"--time-scale {self.time_scale} must be in (0, {MAX_TIME_SCALE}]")
        if self.time_scale != 1.0 and not (sim and kind in ("sim", "emulator")):
            raise ValueError("--time-scale other than 1 needs --robot sim (hardware runs in real time)")
        if self.max_time_s is not None and not self.max_time_s > 0:
            raise ValueError(f"--max-time {self.max_time_s} must be > 0 s")
        if self.robot_options and sim:
            raise ValueError("--robot-option is for hardware robots; the sim takes --scenario, --seed, --config")


class LoopClock:
    """The loop's time base: ``time.monotonic`` sped up by the time scale (1 on hardware)."""

    def __init__(self, scale: float) -> None:
        self.scale = scale

    def now(self) -> float:
        return time.monotonic() * self.scale

    def age(self, monotonic_stamp: float) -> float:
        return (time.monotonic() - monotonic_stamp) * self.scale


class JsonlLog:
    """One JSON object per line, flushed per line so a crash loses at most the line in flight."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file: IO[str] = open(path, "w", encoding="utf-8")

    def write(self, record: dict[str, Any]) -> None:
        self._file.write(json.dumps(_jsonable(record), allow_nan=False) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()


def _jsonable(value: Any) -> Any:
    """numpy -> lists and floats; NaN and infinities -> null (strict JSON)."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def safety_limits(cfg: EnvConfig) -> SafetyLimits:
    """The env's robot limits (the sim and the robot see the same); force limits stay the supervisor's."""
    r = cfg.robot
    ax, ay, aw = r.accel_max
    return SafetyLimits(
        vx_min=r.vx_min, vx_max=r.vx_max, vy_max=r.vy_max, yaw_rate_max=r.yaw_rate_max,
        ax_max=ax, ay_max=ay, yaw_accel_max=aw,
    )


def jitter_stats(starts: list[float], period: float) -> dict[str, Any]:
    """Period error (actual minus nominal tick-to-tick time) of the loop, wall-clock seconds."""
    errors = np.abs(np.diff(np.asarray(starts)) - period) if len(starts) > 1 else np.zeros(0)
    if errors.size == 0:
        return {"ticks": len(starts), "period_s": period, "median_s": None, "p99_s": None, "max_s": None}
    return {
        "ticks": len(starts), "period_s": period, "median_s": float(np.median(errors)),
        "p99_s": float(np.percentile(errors, 99)), "max_s": float(errors.max()),
    }


def _sleep_until(deadline: float) -> None:
    while (left := deadline - time.monotonic()) > 0:
        time.sleep(left)


def _fcd_fault(fcd_state: str | None, faults: str) -> str | None:
    if fcd_state is None or fcd_state in ("ARMED", "ACTIVE"):
        return None
    return f"FCD is {fcd_state}" + (f" ({faults})" if faults else "") + ": it must stay ARMED or ACTIVE while running"


def scenario_start(sim: SimConfig) -> tuple[ScenarioInfo, tuple[float, float, float]]:
    """The scenario a controller is told and the robot's start pose, as ``GuideEnv.reset`` sets
    them up on ``sim.seed`` (map, reference path, start), without a PyBullet world."""
    cfg = load_env_config(sim.env_config, **{**sim.overrides, "scenario": sim.scenario})
    scenario = load_scenario(sim.scenario, seed=sim.seed)
    r = cfg.robot
    path = episode_reference_path(scenario.grid, scenario.human_start, scenario.goal, env_planner_params(cfg))
    info = ScenarioInfo(scenario.name, scenario.grid, np.array(scenario.goal), path, cfg, 1.0 / cfg.rates.control_hz)
    if scenario.robot_start is not None:
        return info, tuple(scenario.robot_start)
    for extra in (0.0, -0.2, 0.2, -0.3):  # the env's tries: a rope length ahead of the person on the path
        s = cfg.episode.initial_rope_length + extra
        fx, fy = path.point_at(s)
        ahead = np.array(path.point_at(s + 0.3)) - np.array([fx, fy])
        yaw = math.atan2(ahead[1], ahead[0])
        x, y = base_from_fixed_point(fx, fy, yaw, r.d_cf)
        if (scenario.grid.clearance(body_circles(x, y, yaw, r.body_circle_offset)) >= r.body_circle_radius).all():
            return info, (x, y, yaw)
    raise MapError(f"scenario {scenario.name}: no collision-free robot start ahead of the human; give robot_start")


@dataclass
class _Rig:
    """Everything one run drives; built by ``_build``, torn down by its ExitStack."""

    robot: Robot
    sim: SimRobot | None
    fcd: FcdLink
    sensors: SensorAdapter
    info: ScenarioInfo
    origin: tuple[float, float, float]


def _build(cfg: RunConfig, overrides: dict[str, Any], clock: LoopClock, perception: Perception | None, stack: contextlib.ExitStack) -> _Rig:
    kind, port = parse_fcd(cfg.fcd)
    sim_config = SimConfig(cfg.scenario, cfg.seed, cfg.env_config, overrides)
    sim: SimRobot | None = None
    if cfg.robot == "sim":
        sim = SimRobot(sim_config, clock=clock.now)
        stack.callback(sim.close)
        robot: Robot = sim
        info, origin = sim.info, sim.odometry_origin
        perception = SimPerception(sim)
    else:
        # The robot must be put at the start pose the sim would place it at, facing its yaw.
        info, origin = scenario_start(sim_config)
        if perception is None:
            perception = MissingPerception(cfg.robot)
        robot = make_robot(cfg.robot, clock=clock.now, **cfg.robot_options)
        stack.callback(robot.close)
    env_cfg: EnvConfig = info.config
    if kind == "sim":
        assert sim is not None
        fcd: FcdLink = SimFcd(sim, clock.now)
    else:
        if env_cfg.traction != "fcd":
            raise ValueError(f"controller {cfg.controller!r} runs with traction {env_cfg.traction!r}; a firmware FCD needs traction 'fcd'")
        hil = None
        if kind == "emulator":
            mode = "hil" if sim is not None else "standalone"
            # The child inherits a blocked SIGINT, so a terminal's Ctrl-C (sent to the whole
            # process group) stops only this loop, which then disarms the emulator cleanly.
            blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            try:
                emulator = stack.enter_context(FcdEmulator(mode, seed=cfg.seed, noise_N=env_cfg.sensors.load_cell_sigma))
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
            port = emulator.port
            if sim is not None:
                hil = HilRope(emulator, sim)
        assert port is not None
        driver = FcdDriver(port)
        fcd = DriverFcd(driver, clock.age, hil)
        stack.callback(fcd.close)
    sensors = SensorAdapter(robot, fcd, perception, env_cfg, origin, clock.now)
    return _Rig(robot, sim, fcd, sensors, info, origin)


def run(cfg: RunConfig, perception: Perception | None = None) -> dict[str, Any]:
    """Run one deployment; returns the summary, as the log's last line holds it.

    ``perception`` supplies the human detection and LiDAR on hardware (``deploy.sensors.Perception``).
    """
    controller, overrides = make_controller(cfg.controller)
    clock = LoopClock(cfg.time_scale)
    with contextlib.ExitStack() as stack:
        rig = _build(cfg, overrides, clock, perception, stack)
        env_cfg: EnvConfig = rig.info.config
        supervisor = SafetySupervisor(safety_limits(env_cfg), clock=clock.now)
        stack.callback(install_signal_handlers(supervisor.request_stop))
        log = JsonlLog(cfg.log)
        period = rig.info.dt / cfg.time_scale
        log.write({
            "type": "header", "version": LOG_VERSION, "started": datetime.datetime.now().astimezone().isoformat(),
            "argv": sys.argv, "config": dataclasses.asdict(cfg), "env": dataclasses.asdict(env_cfg),
            "scenario": rig.info.name, "goal": rig.info.goal, "reference_path": rig.info.reference_path.points[:, :2],
            "odometry_origin": rig.origin, "control_hz": 1.0 / rig.info.dt, "period_wall_s": period,
            "time_scale": cfg.time_scale,
        })
        starts: list[float] = []
        end: dict[str, Any] = {"reason": "", "success": False}
        wall0 = time.monotonic()
        try:
            builder = ObservationBuilder(env_cfg, rig.info)
            stepper = ControllerStepper(controller, builder.set_human_params)  # identified (alpha, beta): the UKF's walking model
            # Controllers may build solvers in reset (the MPC's take ~1 s): do it before arming the
            # FCD, whose 200 ms watchdog would otherwise trip.
            stepper.reset(rig.info)
            rig.fcd.start()
            end = _loop(cfg, rig, stepper, builder, supervisor, log, starts, period)
        except Exception as exc:  # noqa: BLE001  (any failure: stop safely, then report it)
            traceback.print_exc()
            end = {"reason": f"exception: {type(exc).__name__}: {exc}", "success": False}
        summary = {
            "type": "summary", **end, **_safe_stop(rig), "ticks": len(starts), "wall_s": time.monotonic() - wall0,
            "jitter": jitter_stats(starts, period),
        }
        if rig.sim is not None:
            summary["metrics"] = rig.sim.metrics or rig.sim.env.episode_metrics(bool(end["success"]))
        summary = _jsonable(summary)  # what the log holds: NaN as None
        log.write(summary)
        log.close()
    return summary


def _loop(
    cfg: RunConfig, rig: _Rig, stepper: ControllerStepper, builder: ObservationBuilder, supervisor: SafetySupervisor,
    log: JsonlLog, starts: list[float], period: float,
) -> dict[str, Any]:
    info = rig.info
    env_cfg: EnvConfig = info.config
    scale = ActionScale.from_config(env_cfg)
    max_time = cfg.max_time_s if cfg.max_time_s is not None else env_cfg.episode.limit_for(info.reference_path.length)
    goal = np.asarray(info.goal, dtype=float)
    applied = np.zeros(4)
    deadline = time.monotonic()
    k = 0
    while True:
        _sleep_until(deadline)
        start = time.monotonic()
        starts.append(start)
        # A stop request needs no more world: the tick that follows only stops.
        if rig.sim is not None and k > 0 and not supervisor.stopped:
            rig.sim.advance()
            rig.fcd.after_step()
        m = rig.sensors.read()
        obs = rig.sensors.observe(builder, m, applied)
        fault = _fcd_fault(m.fcd.state if m.fcd else None, m.fcd.faults if m.fcd else "")
        if fault is not None:
            supervisor.fault(fault)
        acted: dict[str, np.ndarray] = {}

        def act() -> np.ndarray:
            acted["action"] = np.asarray(stepper.act(obs), dtype=float)
            acted["command"] = scale.to_command(acted["action"])
            return acted["command"]

        cmd = supervisor.guarded(act, m.fcd_age_s, m.loc_age_s)
        _apply(rig, cmd)
        applied = np.array([cmd.vx, cmd.vy, cmd.yaw_rate, cmd.force])
        t = k * info.dt
        log.write(_tick_record(k, t, start, deadline, m, obs, builder, acted, cmd, rig))
        if cmd.stop:
            return {"reason": cmd.reason, "success": False, "t": t}
        if rig.sim is not None and rig.sim.done:
            metrics = rig.sim.metrics or {}
            success = bool(metrics.get("success"))
            reason = "goal reached" if success else "time limit" if rig.sim.truncated else "collision"
            return {"reason": reason, "success": success, "t": rig.sim.env.t}
        if rig.sim is None and np.linalg.norm(obs["human_world"] - goal) < env_cfg.episode.goal_tolerance:
            return {"reason": "goal reached (estimated human)", "success": True, "t": t}
        if t >= max_time - 1e-9:
            return {"reason": "time limit", "success": False, "t": t}
        k += 1
        deadline += period
        if time.monotonic() - deadline > period:
            deadline = time.monotonic()  # more than a tick behind: re-anchor, do not burst to catch up


def _apply(rig: _Rig, cmd: SafeCommand) -> None:
    if cmd.stop:
        rig.robot.stop()  # the loop ends now; _safe_stop releases the FCD
    else:
        rig.robot.send_velocity(cmd.vx, cmd.vy, cmd.yaw_rate)
        rig.fcd.set_force(cmd.force)


def _tick_record(
    k: int, t: float, start: float, deadline: float, m: Measurements, obs: dict[str, np.ndarray], builder: ObservationBuilder,
    acted: dict[str, np.ndarray], cmd: SafeCommand, rig: _Rig,
) -> dict[str, Any]:
    _, cov = builder.estimate()
    ukf = builder.ukf
    fcd = m.fcd
    record: dict[str, Any] = {
        "type": "tick", "k": k, "t": t, "wall": start, "late_s": start - deadline,
        "meas": m.to_log(),
        "est": {
            "human": obs["human_world"], "human_velocity": ukf.human_velocity if ukf is not None else None,
            "walking": float(obs["human_walking"][0]), "cov": cov,
        },
        "action": acted.get("action"), "command": acted.get("command"),
        "safe": [cmd.vx, cmd.vy, cmd.yaw_rate, cmd.force], "stop": cmd.stop, "reason": cmd.reason,
        "fcd": None if fcd is None else dataclasses.asdict(fcd),
    }
    if rig.sim is not None:
        record["truth"] = rig.sim.truth()
    return record


def _safe_stop(rig: _Rig) -> dict[str, Any]:
    """Robot to zero velocity, FCD to 0 N and disarmed; each step tried even if one fails."""
    errors: list[str] = []
    robot_stopped = False
    try:
        rig.robot.stop()
        robot_stopped = True
    except Exception as exc:  # noqa: BLE001
        errors.append(f"robot.stop: {type(exc).__name__}: {exc}")
    fcd_state = "unknown"
    try:
        fcd_state = rig.fcd.release()
    except Exception as exc:  # noqa: BLE001
        errors.append(f"fcd.release: {type(exc).__name__}: {exc}")
    out: dict[str, Any] = {"robot_stopped": robot_stopped, "fcd_state": fcd_state, "stop_errors": errors}
    if rig.sim is not None:
        out["robot_command"] = list(rig.sim.command)
    return out
