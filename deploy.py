#!/usr/bin/env python
"""Run a controller on a robot and an FCD (or their simulator and emulator) at the control rate.

Examples:
    python deploy.py --controller baseline --robot sim --fcd emulator --scenario corridor --log runs/x.jsonl
    python deploy.py --robot sim --fcd sim                    # the simulator's own reel, no firmware
    python deploy.py --robot laikago --fcd serial:/dev/ttyACM0 --scenario paper_route
    python deploy.py --robot go1 --fcd emulator --robot-option sdk_path=/opt/unitree/lib/python/amd64

Ctrl-C or SIGTERM stops safely (robot to zero velocity, FCD to 0 N and disarmed) and still
writes the log's summary line. See deploy/README.md for the hardware set-up and the log format.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path
from typing import Any

import yaml

from agents.registry import REGISTRY
from deploy.robots import ROBOTS


def _robot_option(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--robot-option {text!r} is not KEY=VALUE (e.g. lcm_url=udpm://239.255.76.67:7667?ttl=1)")
    return key, yaml.safe_load(value) if value else value


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    controllers = ", ".join(f"{k} ({v.help})" for k, v in REGISTRY.items())
    p.add_argument("--controller", default="baseline", help=f"controller name, NAME:PATH for a learned model; one of: {controllers}. Default: baseline")
    p.add_argument("--robot", default="sim", choices=sorted(ROBOTS),
                   help="sim: the PyBullet GuideEnv (it also simulates the human, the camera, the LiDAR and the rope); "
                        "laikago: Laikago SDK high_lcm_server over LCM; go1: unitree_legged_sdk robot_interface over UDP. Default: sim")
    p.add_argument("--fcd", default="emulator",
                   help="emulator: the FCD firmware on a pty (with --robot sim in hardware-in-the-loop: the sim's rope tension "
                        "is its load cell, its reel is the sim's string); sim: the simulator's own reel loop (--robot sim only); "
                        "serial:PORT: the Arduino, e.g. serial:/dev/ttyACM0. Default: emulator")
    p.add_argument("--scenario", default="corridor", help="built-in (corridor, l_turn, doorway, paper_route, random_office) or a scenario YAML path. Default: corridor")
    p.add_argument("--seed", type=int, default=0, help="episode seed: the sim's human and sensor noise, the emulator's noise. Default: 0")
    p.add_argument("--log", type=Path, default=Path(f"runs/deploy_{stamp}.jsonl"), help="JSONL log: header, one line per tick, summary. Default: runs/deploy_<time>.jsonl")
    p.add_argument("--time-scale", type=float, default=1.0,
                   help="--robot sim only: run the loop this many times faster than real time (the HIL emulator's clock is the sim's). Default: 1")
    p.add_argument("--max-time", type=float, default=None, help="stop after this many seconds of run time. Default: the env's time limit for the route (60 s + 6 s per metre of the reference path)")
    p.add_argument("--config", default=None, help="env config YAML (rates, limits, sensors). Default: configs/env.yaml")
    p.add_argument("--robot-option", type=_robot_option, action="append", default=[], metavar="KEY=VALUE",
                   help="hardware robot setting, repeatable: a field of LaikagoConfig (lcm_url, side_scale, ...) or Go1Config (sdk_path, robot_ip, ...)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from deploy.run import OPERATOR_STOPS, RunConfig, run  # heavy imports after --help

    try:
        cfg = RunConfig(
            controller=args.controller, robot=args.robot, fcd=args.fcd, scenario=args.scenario, log=args.log,
            seed=args.seed, time_scale=args.time_scale, max_time_s=args.max_time, env_config=args.config,
            robot_options=dict(args.robot_option),
        )
    except ValueError as exc:
        print(f"deploy.py: error: {exc}", file=sys.stderr)
        return 2
    try:
        summary = run(cfg)
    except (ValueError, NotImplementedError, ImportError, OSError, RuntimeError) as exc:
        print(f"deploy.py: error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps({k: summary[k] for k in ("reason", "success", "fcd_state", "jitter") if k in summary}))
    return 0 if summary["success"] or summary["reason"] in OPERATOR_STOPS else 1


if __name__ == "__main__":
    sys.exit(main())
