#!/usr/bin/env python
"""Cost of one HumanRobotUKF predict+update at the control rate. Prints JSON.

A robot driving S-turns at 0.4 m/s with a human on the rope behind it, the
detection missing 10% of steps; each predict+update pair is timed on its own.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from guide_env.estimation import EstimatorParams, HumanRobotUKF, wrap_angle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000, help="predict+update pairs to time")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    p = EstimatorParams()
    xd = np.zeros(3)
    xh = np.array([-1.4, 0.0])
    ukf = HumanRobotUKF(p, np.concatenate([xh, xd]))
    times = np.empty(args.steps)
    for k in range(args.steps):
        t = k * p.dt
        u = np.array([0.4, 0.0, 0.35 * np.cos(2.0 * np.pi * t / 16.0)])
        c, s = np.cos(xd[2]), np.sin(xd[2])
        xd = xd + np.array([c * u[0], s * u[0], u[2]]) * p.dt
        xd[2] = wrap_angle(xd[2])
        rope = xd[:2] - p.d_cf * np.array([c, s]) - xh
        dist = float(np.hypot(*rope))
        force = 200.0 * max(0.0, dist - 1.0)
        xh = xh + (p.alpha * force + p.beta) * rope / dist * p.dt
        rel = xh - xd[:2]
        rb = None
        if rng.random() >= 0.1:
            rb = (float(np.hypot(*rel)) + rng.normal(0.0, p.sigma_l),
                  float(wrap_angle(np.arctan2(rel[1], rel[0]) - xd[2] + rng.normal(0.0, p.sigma_phi))))
        pose = tuple(xd + rng.normal(0.0, [p.sigma_pos, p.sigma_pos, p.sigma_yaw]))
        f_meas = force + rng.normal(0.0, 0.3)
        t0 = time.perf_counter()
        ukf.predict(u, f_meas)
        ukf.update(rb, pose)
        times[k] = time.perf_counter() - t0
    ms = 1e3 * times
    print(json.dumps({"predict_update_ms_median": round(float(np.median(ms)), 4),
                      "predict_update_ms_p99": round(float(np.percentile(ms, 99)), 4)}))


if __name__ == "__main__":
    main()
