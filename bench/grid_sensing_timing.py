#!/usr/bin/env python
"""Batched grid LiDAR (guide_env/grid_sensing.py) against PyBullet's per-env scan, in one run. Prints JSON.

grid_scan_ms[N]: one ``lidar_ranges`` call for N envs (72 beams, the person included), poses
spread over five maps with the robot clear of walls. grid_contacts_ms[N]: the four contact tests
of a step for the same envs. pybullet_scan_ms: one ``Lidar.scan`` (one rayTestBatch) on the same
maps. speedup_4096: 4096 PyBullet scans over one batched scan of 4096 envs. Single-threaded.

Run: ``.venv/bin/python bench/grid_sensing_timing.py [--sizes 1,64,1024,4096] [--seconds 1]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
import pybullet as pb

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from guide_env import grid_sensing as G  # noqa: E402
from guide_env.config import load_env_config  # noqa: E402
from guide_env.scenarios import load_scenario  # noqa: E402
from guide_env.sensors import Lidar  # noqa: E402
from guide_env.walls import build_walls  # noqa: E402

NAMES = ("corridor", "paper_route", "bend_1.2_1.0", "side_door_0.9_1.0", "random_office")


def timed(call, seconds: float, min_calls: int = 5) -> float:
    """Median seconds per call over at least ``min_calls`` calls and ``seconds`` of calls."""
    times: list[float] = []
    while len(times) < min_calls or sum(times) < seconds:
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def bullet_scans(lidar: Lidar, poses: np.ndarray, rng: np.random.Generator) -> None:
    for x, y, yaw in poses:
        lidar.scan(x, y, yaw, rng)


def robot_poses(grid, n: int, rng: np.random.Generator, cfg) -> np.ndarray:
    """Poses whose body circles are clear of walls, as the env's robot keeps them."""
    iy, ix = np.nonzero(grid.clearance_field >= cfg.robot.body_circle_offset + cfg.robot.body_circle_radius)
    pick = rng.integers(len(ix), size=n)
    return np.column_stack([grid.cell_centers(ix[pick], iy[pick]), rng.uniform(-math.pi, math.pi, n)])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="1,64,1024,4096", help="comma-separated batch sizes N")
    p.add_argument("--seconds", type=float, default=1.0, help="least time spent timing each figure")
    args = p.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    cfg = load_env_config()
    s = cfg.sensors
    scenarios = [load_scenario(name, seed=3) for name in NAMES]
    worlds = G.GridWorlds.from_grids([sc.grid for sc in scenarios])
    angles = np.linspace(-math.pi, math.pi, s.lidar_beams, endpoint=False)
    rng = np.random.default_rng(0)
    n_max = max(sizes)
    which = rng.integers(len(scenarios), size=n_max)
    poses = np.empty((n_max, 3))
    for k, sc in enumerate(scenarios):
        poses[which == k] = robot_poses(sc.grid, int((which == k).sum()), rng, cfg)
    # the person on the rope behind the robot, the rope from the fixed point d_cf behind the base
    heading = np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=1)
    anchor = poses[:, :2] - cfg.robot.d_cf * heading
    human = anchor - cfg.episode.initial_rope_length * heading

    def scan(n: int) -> None:
        G.lidar_ranges(worlds, which[:n], poses[:n], angles, s.lidar_range, human_xy=human[:n], human_radius=cfg.human.radius)

    def contacts(n: int) -> None:
        m, pose, h = which[:n], poses[:n], human[:n]
        G.robot_wall_contact(worlds, m, pose, cfg.robot)
        G.human_wall_contact(worlds, m, h, cfg.human.radius)
        G.robot_human_contact(pose, h, cfg.robot, cfg.human.radius)
        G.rope_contact(worlds, m, anchor[:n], h)

    scan(1)  # compiles, or loads numba's cache
    contacts(1)
    scan_ms = {n: 1e3 * timed(partial(scan, n), args.seconds) for n in sizes}
    contact_ms = {n: 1e3 * timed(partial(contacts, n), args.seconds) for n in sizes}
    bullet = []
    for k, sc in enumerate(scenarios):
        client = pb.connect(pb.DIRECT)
        build_walls(client, sc.grid)
        mine = poses[which == k][:200]
        bullet.append(timed(partial(bullet_scans, Lidar(client, s), mine, rng), args.seconds / 5) / len(mine))
        pb.disconnect(client)
    bullet_ms = 1e3 * float(np.mean(bullet))
    out = {
        "beams": s.lidar_beams,
        "maps": list(NAMES),
        "grid_scan_ms": {str(n): round(v, 4) for n, v in scan_ms.items()},
        "grid_scan_us_per_env": {str(n): round(1e3 * v / n, 3) for n, v in scan_ms.items()},
        "grid_contacts_ms": {str(n): round(v, 4) for n, v in contact_ms.items()},
        "pybullet_scan_ms": round(bullet_ms, 4),
    }
    if 4096 in scan_ms:
        out["speedup_4096"] = round(4096 * bullet_ms / scan_ms[4096], 1)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
