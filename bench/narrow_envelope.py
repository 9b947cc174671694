"""The MPC's envelope in narrow spaces: 90-degree bends and doors off the side of a corridor.

For each width pair (bends: corridor in x corridor out; doors: corridor x door), and for the rest
of the narrow suite, it runs the MPC (or each of ``--controllers``) on population humans and
prints, as JSON and as tables (the two grids per controller, one suite table), the success rate, the mean time to goal over the successes, the state changes and the
stops (planned and safe) per episode; the suite's table adds F_dot_rms over the planned stops'
manoeuvres beside the rest of the route's.
``--certify`` adds the fewest stops the robot-checked A* finds for the route (none where the
env's own search passes; else its stop edges at a prohibitive cost, so it stops only where it
must) and whether the route needs gentle pulls, for the MPC's stops to be compared against.

Run: ``.venv/bin/python bench/narrow_envelope.py [--seeds 4] [--workers 2] [--certify] [--controllers mpc,ppo]``.
Episodes are appended to ``OUT/episodes.jsonl`` as they finish; a second run resumes (``--fresh``
starts over, as it must after a change to the code). OUT/summary.json and OUT/summary.md hold the result.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from guide_env.fileio import atomic_write_text  # noqa: E402
from guide_env.narrow import NARROW_SUITE  # noqa: E402

BEND_WIDTHS = (0.9, 1.0, 1.2, 1.5)  # m, corridor in (rows) x corridor out (columns)
DOOR_CORRIDORS = (1.0, 1.2, 1.5)  # m (rows)
DOOR_WIDTHS = (0.85, 1.0, 1.1, 1.3)  # m (columns)
SUITE = ("bend_1.1_1.1", "side_door_0.9_1.0", "side_door_0.9_1.2", "u_turn", "pillar_0.9")  # the narrow suite's others
CERTIFY_STOP_COST = 1000.0  # m: a stop only where no walk exists
RESTART_S = 3.0  # s after a planned stop that still belong to its manoeuvre: the pull resumes


def cases() -> list[str]:
    bends = [f"bend_{a}_{b}" for a in BEND_WIDTHS for b in BEND_WIDTHS]
    doors = [f"side_door_{d}_{c}" for c in DOOR_CORRIDORS for d in DOOR_WIDTHS]
    return bends + doors + list(SUITE)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=4, help="population-human episodes per case, seeds 0.. (default 4)")
    ap.add_argument("--workers", type=int, default=2, help="parallel episodes (default 2)")
    ap.add_argument("--cases", default=None, help="comma-separated subset of the cases (default: all 33)")
    ap.add_argument("--controllers", default="mpc",
                    help="comma-separated controllers of agents/registry.py; NAME:PATH loads a model (default mpc)")
    ap.add_argument("--certify", action="store_true", help="also the fewest stops the A* finds per case")
    ap.add_argument("--out", type=Path, default=Path("results/narrow_envelope"), help="output folder")
    ap.add_argument("--fresh", action="store_true", help="discard the episodes already in --out")
    args = ap.parse_args(argv)
    all_cases = cases()
    args.case_list = all_cases if args.cases is None else [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = [c for c in args.case_list if c not in all_cases]
    if unknown:
        ap.error(f"unknown case(s) {unknown}; the cases are {', '.join(all_cases)}")
    args.controller_list = [c.strip() for c in args.controllers.split(",") if c.strip()]
    from agents.registry import REGISTRY

    bad = [c for c in args.controller_list if c.partition(":")[0] not in REGISTRY]
    if bad or not args.controller_list:
        ap.error(f"unknown controller(s) {bad}; name some of {', '.join(REGISTRY)}")
    if args.seeds < 1 or args.workers < 1:
        ap.error("--seeds and --workers must be >= 1")
    if args.out.exists() and not args.out.is_dir():
        ap.error(f"--out {args.out} is a file; name a folder")
    return args


def run_case(job: tuple[str, str, int]) -> dict:
    """One episode of a controller; its outcome as a JSON-ready dict."""
    from agents.evaluation import run_episode

    from guide_env.config import load_env_config

    controller, case, seed = job
    r = run_episode(controller, seed, {"scenario": case})
    m, stats = r.metrics, r.controller_stats or {}
    dt = 1.0 / load_env_config().rates.control_hz
    stopped = r.series.get("planned_stop", np.zeros(len(r.series["force"]) - 1))  # only the MPC plans stops
    manoeuvre, rest = force_rate_split(r.series["force"], stopped, dt)
    return {"controller": controller, "case": case, "seed": seed, "success": bool(m["success"]), "time_to_goal": float(m["time_to_goal"]),
            "n_state_changes": float(m["n_state_changes"]), "stops": float(stats.get("safe_stops", 0) + stats.get("planned_stops", 0)),
            "planned_stops": float(stats.get("planned_stops", 0)),
            "human_collisions": float(m["human_collisions"]), "rope_contacts": float(m["rope_contacts"]),
            "F_dot_rms": float(m["F_dot_rms"]), "F_dot_rms_manoeuvre": manoeuvre, "F_dot_rms_rest": rest}


def force_rate_split(force: np.ndarray, stopped: np.ndarray, dt: float) -> tuple[float, float]:
    """F_dot_rms (N/s) over the planned stops' manoeuvres (each stop and the RESTART_S after it,
    the pull resuming) and over the rest of the episode; NaN where there is none. ``force`` has
    a sample more than ``stopped``: the control step k takes the force from sample k to k + 1."""
    rate = np.diff(np.linalg.norm(np.asarray(force, dtype=float).reshape(len(force), -1), axis=1)) / dt
    mask = np.asarray(stopped, dtype=float)[: len(rate)] > 0.5
    for end in np.flatnonzero(np.diff(mask.astype(int)) == -1):
        mask[end + 1: end + 1 + int(round(RESTART_S / dt))] = True
    rms = (lambda x: float(np.sqrt(np.mean(x ** 2))) if len(x) else math.nan)
    return rms(rate[mask]), rms(rate[~mask])


def fewest_stops(case: str) -> tuple[int, bool] | None:
    """The fewest stops of a route the robot and rope can follow (A*) and whether it needs
    gentle pulls (the robot across the rope), None if it finds none: 0 where the env's own
    search finds a route without stops (gentle or not, as the MPC then follows it), else the
    stops of the A* with stop edges (the paper's yaw first, then gentle pulls)."""
    import dataclasses

    from guide_env.config import load_env_config
    from guide_env.narrow import narrow_scenario
    from guide_env.planning import PlanningError, env_planner_params, plan_reference_path

    sc = narrow_scenario(case)
    params = env_planner_params(load_env_config())
    try:
        path = plan_reference_path(sc.grid, sc.human_start, sc.goal, params)
    except PlanningError:
        pass
    else:
        return 0, path.gentle
    try:
        path = plan_reference_path(sc.grid, sc.human_start, sc.goal,
                                   dataclasses.replace(params, stop_cost=CERTIFY_STOP_COST))
        return len(path.stops), path.gentle
    except PlanningError:
        return None


def load_done(path: Path) -> dict[tuple[str, str, int], dict]:
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                d = json.loads(line)
                d.setdefault("controller", "mpc")  # logs written before --controllers
                done[(d["controller"], d["case"], int(d["seed"]))] = d
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                continue  # a torn last line: that episode runs again
    return done


def summarise(rows: list[dict], case_list: list[str], certified: dict[str, tuple[int, bool] | None]) -> dict[str, dict]:
    out = {}
    for case in case_list:
        mine = [r for r in rows if r["case"] == case]
        wins = [r for r in mine if r["success"]]
        mean = (lambda key, rs: sum(r[key] for r in rs) / len(rs) if rs else math.nan)
        finite = (lambda key: [r for r in mine if not math.isnan(r.get(key, math.nan))])
        out[case] = {"n": len(mine), "success": mean("success", mine), "time_to_goal": mean("time_to_goal", wins),
                     "n_state_changes": mean("n_state_changes", mine), "stops": mean("stops", mine),
                     "planned_stops": mean("planned_stops", finite("planned_stops")),
                     "F_dot_rms_manoeuvre": mean("F_dot_rms_manoeuvre", finite("F_dot_rms_manoeuvre")),
                     "F_dot_rms_rest": mean("F_dot_rms_rest", finite("F_dot_rms_rest")),
                     "human_collisions": sum(r["human_collisions"] > 0 for r in mine),
                     "rope_contacts": sum(r["rope_contacts"] > 0 for r in mine)}
        if case in certified:
            found = certified[case]
            out[case]["fewest_stops"] = None if found is None else found[0]
            out[case]["gentle"] = None if found is None else found[1]
    return out


def _cell(s: dict | None, seeds: int) -> str:
    if s is None or not s["n"]:
        return "-"
    t = "-" if math.isnan(s["time_to_goal"]) else f"{s['time_to_goal']:.0f} s"
    stops = f", {s['n_state_changes']:.1f} changes, {s['stops']:.1f} stops" + _certified(s)
    hurt = "".join(f", {s[key]} with {what}" for key, what in (("human_collisions", "a collision"),
                                                                ("rope_contacts", "a rope contact")) if s[key])
    short = f" (n = {s['n']})" if s["n"] != seeds else ""  # an interrupted run
    return f"{s['success']:.2f} / {t}{stops}{hurt}{short}"


def _certified(s: dict) -> str:
    if "fewest_stops" not in s:
        return ""
    if s["fewest_stops"] is None:
        return " (A*: none)"
    return f" (A*: {s['fewest_stops']}{', gentle' if s.get('gentle') else ''})"


def _suite_row(case: str, controller: str, s: dict | None) -> str:
    if s is None or not s["n"]:
        return f"| {case} | {controller} | - | - | - | - | - | - | - |"
    t = "-" if math.isnan(s["time_to_goal"]) else f"{s['time_to_goal']:.0f} s"
    rate = (lambda v: "-" if math.isnan(v) else f"{v:.1f}")
    return (f"| {case} | {controller} | {s['success']:.2f} / {t} | {s['human_collisions']} / {s['rope_contacts']} | "
            f"{s['n_state_changes']:.1f} | {rate(s['planned_stops'])} planned, {s['stops']:.1f} in all{_certified(s)} | "
            f"{rate(s['F_dot_rms_manoeuvre'])} | {rate(s['F_dot_rms_rest'])} | {s['n']} |")


def tables(summaries: dict[str, dict[str, dict]], seeds: int) -> str:
    """The two grids of each controller's summary, then the narrow suite's table of them all."""
    lines: list[str] = []
    for controller, summary in summaries.items():
        lines += _grids(controller, summary, seeds)
    lines += ["", f"The narrow suite (paper_route_v2: evaluate.py). F_dot_rms (N/s) over the planned stops' manoeuvres "
              f"(each stop and the {RESTART_S:.0f} s of pull after it) and over the rest of the route.", "",
              "| scenario | controller | success / time | episodes with a collision / rope contact | state changes | stops | "
              "F_dot_rms manoeuvre | F_dot_rms rest | n |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    lines += [_suite_row(case, controller, summary.get(case)) for case in NARROW_SUITE if case != "paper_route_v2"
              for controller, summary in summaries.items()]
    return "\n".join(lines) + "\n"


def _grids(controller: str, summary: dict[str, dict], seeds: int) -> list[str]:
    lines = [f"{controller}: success rate / mean time to goal (successes), state changes and stops (planned and safe) per "
             f"episode (A*: the fewest stops a route the robot and rope can follow needs, gentle: only with "
             f"gentle pulls, the robot across the rope; none: it finds none), "
             f"episodes with a human collision or rope contact; {seeds} population seeds from 0 (n = {seeds} per "
             "cell unless it says otherwise).", "",
             "| 90-degree bend, in -> out | " + " | ".join(f"{w}" for w in BEND_WIDTHS) + " |",
             "| --- |" + " --- |" * len(BEND_WIDTHS)]
    for a in BEND_WIDTHS:
        lines.append(f"| from {a} | " + " | ".join(_cell(summary.get(f"bend_{a}_{b}"), seeds) for b in BEND_WIDTHS) + " |")
    lines += ["", "| side door: corridor \\ door | " + " | ".join(f"{d} m door" for d in DOOR_WIDTHS) + " |",
              "| --- |" + " --- |" * len(DOOR_WIDTHS)]
    for c in DOOR_CORRIDORS:
        lines.append(f"| {c} m corridor | " + " | ".join(_cell(summary.get(f"side_door_{d}_{c}"), seeds) for d in DOOR_WIDTHS) + " |")
    return lines + [""]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    log = args.out / "episodes.jsonl"
    args.out.mkdir(parents=True, exist_ok=True)
    if args.fresh and log.exists():
        log.unlink()
    done = load_done(log)
    # seed-major: an interrupted run has every case at its first seeds
    jobs = [(k, c, s) for s in range(args.seeds) for k in args.controller_list for c in args.case_list
            if (k, c, s) not in done]
    rows = [d for (k, c, s), d in done.items() if k in args.controller_list and c in args.case_list and s < args.seeds]
    try:
        with mp.get_context("spawn").Pool(args.workers) as pool, open(log, "a") as f:
            for row in tqdm(pool.imap_unordered(run_case, jobs), total=len(jobs), desc="episodes", unit="ep"):
                f.write(json.dumps(row) + "\n")
                f.flush()
                os.fsync(f.fileno())
                rows.append(row)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished episodes are saved in {log}; run again to resume", file=sys.stderr)
        return 130
    certified = {c: fewest_stops(c) for c in args.case_list} if args.certify else {}
    summary = {k: summarise([r for r in rows if r["controller"] == k], args.case_list, certified)
               for k in args.controller_list}
    atomic_write_text(args.out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(args.out / "summary.md", tables(summary, args.seeds))
    print(json.dumps(summary))
    print(tables(summary, args.seeds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
