"""Open-loop solve times of the two MPC stages on synthetic warm-started problems.

The human and the robot move along an S-shaped corridor (walls every 0.05 m),
each plan applied perfectly so the next solve is warm-started from the shifted
previous one. Prints JSON: median / p99 / max solve ms per stage (the first,
cold solve reported apart), IPOPT iterations and failures.

    .venv/bin/python bench/mpc_timing_core.py [--steps 100] [--sweep]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform

import numpy as np

from mpc_baseline.human_planner import HumanMotionPlanner
from mpc_baseline.params import HumanPlannerParams, RobotMPCParams, default_mpc_config
from mpc_baseline.robot_mpc import RobotMPC

ALPHA, BETA = 0.0278, 0.0444  # the paper's second subject


def centre(x: np.ndarray) -> np.ndarray:
    return 0.4 * np.sin(0.4 * x)


def corridor(half_width: float) -> np.ndarray:
    xs = np.arange(-3.0, 60.0, 0.05)
    return np.vstack([np.column_stack([xs, centre(xs) + s * half_width]) for s in (1, -1)])


def stats(times_s: list[float], iters: list[int], failures: int) -> dict:
    t = np.asarray(times_s[1:]) * 1e3  # warm solves only
    return {
        "cold_first_ms": round(times_s[0] * 1e3, 2),
        "median_ms": round(float(np.median(t)), 2),
        "p99_ms": round(float(np.percentile(t, 99)), 2),
        "max_ms": round(float(t.max()), 2),
        "mean_iterations": round(float(np.mean(iters[1:])), 1),
        "solves": len(times_s),
        "failures": failures,
    }


def bench_human(steps: int, params: HumanPlannerParams) -> dict:
    planner = HumanMotionPlanner(params)
    walls = corridor(1.0)
    N, T = params.N, params.T
    xh, xd, th, F, q = np.array([0.0, 0.0]), np.array([1.35, centre(1.0)]), 0.0, 0.0, 0
    times, iters, fails = [], [], 0
    for _ in range(steps):
        xs = xh[0] + 0.1 + 0.5 * T * np.arange(N + 1)
        plan = planner.plan(xh, xd, th, F, q, np.column_stack([xs, centre(xs)]), walls, ALPHA, BETA)
        times.append(plan.solve_time_s)
        iters.append(plan.iterations)
        if not plan.success:
            fails += 1
            xh = xh + np.array([0.1, 0.0])  # keep moving along; the next call starts cold
            planner.reset()
            continue
        xh, xd, th, F, q = plan.xh[1], plan.xd[1], plan.theta[1], float(np.linalg.norm(plan.F[1])), int(plan.q[1])
    return stats(times, iters, fails)


def bench_robot(steps: int, params: RobotMPCParams) -> dict:
    mpc = RobotMPC(params)
    walls = corridor(0.75)  # body circles need 0.325 m: the walls are active on the bends
    M, T = params.M, params.T
    x, u = np.array([0.0, 0.0, 0.0]), np.zeros(3)
    times, iters, fails = [], [], 0
    for i in range(steps):
        xs = 0.6 * T * (i + np.arange(M + 1))
        ys = centre(xs)
        yaw = np.arctan(0.16 * np.cos(0.4 * xs))
        plan = mpc.solve(x, np.column_stack([xs, ys, yaw]), walls, walking=True, u_prev=u)
        times.append(plan.solve_time_s)
        iters.append(plan.iterations)
        fails += not plan.success
        x, u = plan.x[1], plan.u[0]
    return stats(times, iters, fails)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--sweep", action="store_true", help="also time a few IPOPT option variants")
    args = parser.parse_args()
    hp, rp = default_mpc_config().human, default_mpc_config().robot
    out = {
        "machine": platform.processor() or platform.machine(),
        "human_planner": bench_human(args.steps, hp),
        "robot_mpc": bench_robot(args.steps * 4, rp),
    }
    if args.sweep:
        variants = {
            "warm_mu_init=1e-2": {"warm_mu_init": 1e-2},
            "no_warm_start_init_point": {"warm_start": False},
            "tol=1e-4": {"tol": 1e-4},
            "limited-memory": {"hessian_approximation": "limited-memory"},
        }
        out["sweep"] = {
            name: {
                "human_planner": bench_human(args.steps, dataclasses.replace(hp, ipopt=dataclasses.replace(hp.ipopt, **kw))),
                "robot_mpc": bench_robot(args.steps * 4, dataclasses.replace(rp, ipopt=dataclasses.replace(rp.ipopt, **kw))),
            }
            for name, kw in variants.items()
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
