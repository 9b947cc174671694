#!/usr/bin/env python
"""Cost of one predict+update of the production UKF at the control rate. Prints JSON.

The production filter is BatchedHumanRobotUKF with a batch of one, as guide_env/observation.py
runs it in the single env and on the robot: predict with u (1, 3) and force (1,), update with
the detection row (1, 2), its detected mask (1,) and the pose (1, 3). A robot driving S-turns
at 0.4 m/s with a human on the rope behind it, the detection missing 10% of steps; each
predict+update pair is timed on its own (inputs built before the clock starts, as the
observation holds them as arrays); the first pair, which loads the numba kernels, is not timed.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from guide_env.batched_ukf import BatchedHumanRobotUKF
from guide_env.estimation import EstimatorParams
from guide_env.geometry import wrap_angle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000, help="predict+update pairs to time")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    p = EstimatorParams()
    xd = np.zeros(3)
    xh = np.array([-1.4, 0.0])
    ukf = BatchedHumanRobotUKF(p, np.concatenate([xh, xd])[None])
    times = np.empty(args.steps + 1)
    for k in range(args.steps + 1):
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
        detected = np.array([rng.random() >= 0.1])
        rb = np.array([[float(np.hypot(*rel)) + rng.normal(0.0, p.sigma_l),
                        float(wrap_angle(np.arctan2(rel[1], rel[0]) - xd[2]
                                         + rng.normal(0.0, p.sigma_phi)))]])
        pose = (xd + rng.normal(0.0, [p.sigma_pos, p.sigma_pos, p.sigma_yaw]))[None]
        f_meas = np.array([force + rng.normal(0.0, 0.3)])
        u = u[None]
        t0 = time.perf_counter()
        ukf.predict(u, f_meas)
        ukf.update(rb, pose, detected=detected)
        times[k] = time.perf_counter() - t0
    times = times[1:]
    ms = 1e3 * times
    print(json.dumps({"predict_update_ms_median": round(float(np.median(ms)), 4),
                      "predict_update_ms_p99": round(float(np.percentile(ms, 99)), 4)}))


if __name__ == "__main__":
    main()
