"""A* reference-path timings on the built-in scenarios and on the Willow Garage SLAM map.

Prints JSON: per route, the first plan on a fresh grid (lattice tables and the goal's
Dijkstra included), the median of warm replans from the same start, the path length, and the
status. Run: ``.venv/bin/python bench/astar_timing.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from guide_env.config import CONFIG_DIR
from guide_env.maps import load_map
from guide_env.planning import PlannerParams, PlanningError, plan_reference_path
from guide_env.scenarios import BUILTINS, load_scenario

WILLOW = CONFIG_DIR / "maps" / "willow" / "willow-2010-02-18-0.10.yaml"
# Start (x, y, heading) and goal (x, y) in wide free space of the Willow map.
WILLOW_ROUTES = {
    "willow_short": ((27.45, 15.85, 0.0), (19.45, 23.45)),
    "willow_detour": ((30.75, 23.15, 0.0), (24.95, 19.35)),
    "willow_long": ((19.25, 16.55, 0.0), (34.95, 33.15)),
    "willow_across": ((27.95, 2.85, 0.0), (20.85, 19.85)),
}


def _time(grid, start, goal, params: PlannerParams, repeats: int) -> dict:
    t0 = time.perf_counter()
    try:
        path = plan_reference_path(grid, start, goal, params)
    except PlanningError as e:
        return {"status": "error", "error": str(e), "first_s": round(time.perf_counter() - t0, 4)}
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan_reference_path(grid, start, goal, params)
        warm.append(time.perf_counter() - t0)
    return {"status": "ok", "first_s": round(first, 4), "warm_median_s": round(statistics.median(warm), 4),
            "length_m": round(path.length, 2), "points": len(path.points)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    params = PlannerParams()
    out: dict[str, dict] = {}
    for name in BUILTINS:
        sc = load_scenario(name)
        out[name] = {"cells": list(sc.grid.shape), "resolution": sc.grid.resolution,
                     **_time(sc.grid, sc.human_start, sc.goal, params, args.repeats)}
    willow = load_map(WILLOW)
    for name, (start, goal) in WILLOW_ROUTES.items():
        out[name] = {"cells": list(willow.shape), "resolution": willow.resolution,
                     **_time(willow, start, goal, params, args.repeats)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
