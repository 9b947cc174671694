#!/usr/bin/env python
"""Cost of one BatchedHumanRobotUKF predict+update for N envs. Prints JSON.

The scenario of bench/ukf_timing.py per env (a robot driving S-turns at 0.4 m/s, each env with
its own heading and phase, a human on the rope behind it, the detection missing 10% of steps
per env), stepped for every env at once: median ms per predict+update of the whole batch and
us per env, so N = 1 (the single env's and the robot's filter) against larger N is the gain of
batching. The single filter HumanRobotUKF is test code now (tests/env/ukf_reference.py, the
reference the kernels are checked against), so it is not timed here.

Measured on 2 CPU cores shared with other work, where medians vary about 1.5x from run to run:
N = 1, 1024, 4096 take 0.035-0.075, 1.7-3.0 and 7.1-11.8 ms (the numba kernels of
guide_env/ukf_kernels.py; the NumPy version before them took 0.48, 15 and 48-100 ms), and
the NumPy single filter took 0.23-0.47 ms.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from guide_env.batched_ukf import BatchedHumanRobotUKF  # noqa: E402
from guide_env.estimation import EstimatorParams  # noqa: E402
from guide_env.geometry import wrap_angle  # noqa: E402

SIZES = (1, 64, 1024, 4096)


def scenario(n: int, p: EstimatorParams, seed: int
             ) -> tuple[np.ndarray, Iterator[tuple[np.ndarray, ...]]]:
    """x0 (n, 5) and per step (u (n, 3), force (n,), range_bearing (n, 2), detected (n,), pose (n, 3))."""
    rng = np.random.default_rng(seed)
    heading, phase = rng.uniform(-np.pi, np.pi, n), rng.uniform(0.0, 2.0 * np.pi, n)
    xd = np.column_stack([np.zeros((n, 2)), heading])
    xh = -1.4 * np.column_stack([np.cos(heading), np.sin(heading)])
    x0 = np.column_stack([xh, xd])

    def steps() -> Iterator[tuple[np.ndarray, ...]]:
        nonlocal xd, xh
        for k in range(10**9):
            u = np.column_stack([np.full(n, 0.4), np.zeros(n),
                                 0.35 * np.cos(2.0 * np.pi * k * p.dt / 16.0 + phase)])
            c, s = np.cos(xd[:, 2]), np.sin(xd[:, 2])
            xd = xd + np.column_stack([c * u[:, 0], s * u[:, 0], u[:, 2]]) * p.dt
            xd[:, 2] = wrap_angle(xd[:, 2])
            rope = xd[:, :2] - p.d_cf * np.column_stack([c, s]) - xh
            dist = np.hypot(rope[:, 0], rope[:, 1])
            force = 200.0 * np.maximum(0.0, dist - 1.0)
            xh = xh + ((p.alpha * force + p.beta) / dist)[:, None] * rope * p.dt
            rel = xh - xd[:, :2]
            rb = np.column_stack([np.hypot(rel[:, 0], rel[:, 1]) + rng.normal(0.0, p.sigma_l, n),
                                  wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - xd[:, 2]
                                             + rng.normal(0.0, p.sigma_phi, n))])
            pose = xd + rng.normal(0.0, [p.sigma_pos, p.sigma_pos, p.sigma_yaw], (n, 3))
            yield u, force + rng.normal(0.0, 0.3, n), rb, rng.random(n) >= 0.1, pose

    return x0, steps()


def time_batched(n: int, steps: int, p: EstimatorParams, seed: int) -> float:
    """Median s per predict+update of a batch of n; the first (warm-up) step is not timed."""
    x0, inputs = scenario(n, p, seed)
    ukf = BatchedHumanRobotUKF(p, x0)
    times = np.empty(steps + 1)
    for k in range(steps + 1):
        u, force, rb, detected, pose = next(inputs)
        t0 = time.perf_counter()
        ukf.predict(u, force)
        ukf.update(rb, pose, detected=detected)
        times[k] = time.perf_counter() - t0
    return float(np.median(times[1:]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=400,
                    help="steps timed for N <= 64; larger N get steps * 64 / N, at least 20")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    p = EstimatorParams()
    batched = {}
    for n in SIZES:
        ms = 1e3 * time_batched(n, max(20, args.steps * 64 // max(n, 64)), p, args.seed)
        batched[str(n)] = {"ms": round(ms, 4), "us_per_env": round(1e3 * ms / n, 3)}
    print(json.dumps({"batched": batched}))


if __name__ == "__main__":
    main()
