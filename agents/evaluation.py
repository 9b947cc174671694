"""Seeded evaluation episodes, their on-disk results, the summary and the plots.

On disk, under an output folder:
    episodes.jsonl          one line per finished episode: controller, seed, metrics
    series/NAME__SEED.npz   its ground-truth series at the control rate (what the plots read)
    summary.json, summary.md, plots/*.png
The npz is written atomically before its JSONL line, so a line always has its series, and a
crash mid-line loses only that line (it is skipped on resume).
"""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import guide_env  # noqa: F401  (registers GuideDog-v0)
from guide_env import metrics as M
from guide_env.fileio import atomic_write, atomic_write_json, atomic_write_text

METRIC_KEYS = ("F_dot_rms", "theta_dot_rms", "t_over_Fmax", "n_state_changes")
COUNT_KEYS = ("human_collisions", "robot_collisions", "rope_contacts", "solver_failures")


@dataclass
class EpisodeResult:
    controller: str
    seed: int
    metrics: dict[str, float]
    planned: dict[str, float] | None = None
    # identification phase (up to the controller's stats["identification_end_t"]) and guidance
    # (from it) apart; `metrics` stays whole-episode: the manoeuvre is part of the method
    metrics_identification: dict[str, float] | None = None
    metrics_guidance: dict[str, float] | None = None
    controller_stats: dict[str, float] | None = None
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)


def run_episode(name: str, seed: int, env_kwargs: dict[str, Any], config: str | None = None) -> EpisodeResult:
    """One episode of controller ``name`` on ``seed``; never raises for a controller failure."""
    from agents.registry import make_controller

    controller, overrides = make_controller(name)
    env = gym.make("GuideDog-v0", config=config, **{**env_kwargs, **overrides})
    try:
        obs, info = env.reset(seed=seed)
        controller.reset(info["scenario"])
        human_params = None  # the controller's identified (alpha, beta), forwarded to the UKF on change
        while True:
            action = controller.act(obs)
            env.unwrapped.set_fcd_hold(getattr(controller, "fcd_hold", False) or env.unwrapped.cfg.fcd.hold)
            if getattr(controller, "human_params", None) not in (None, human_params):
                human_params = controller.human_params
                env.unwrapped.set_estimator_human_params(*human_params)
            obs, _, terminated, truncated, step_info = env.step(action)
            if terminated or truncated:
                break
        metrics = dict(step_info["metrics"])
        stats = getattr(controller, "stats", {}) or {}
        metrics["solver_failures"] = float(stats.get("solver_failures", 0))
        series = env.unwrapped.episode_log
        planned = None
        planned_series = getattr(controller, "planned_series", None)
        if callable(planned_series):
            ps = planned_series()
            if ps is not None:
                series.update({f"planned_{k}": np.asarray(v) for k, v in ps.items()})
                planned = planned_metrics(ps, env.unwrapped.dt, env.unwrapped.cfg.reward.f_max)
        t_id = float(stats.get("identification_end_t", 0.0) or 0.0)
        u = env.unwrapped
        phases = split_metrics(series, t_id, u.dt, u.cfg.reward.f_max, u.human.steps_per_decision) if t_id > 0 else (None, None)
        scalars = {k: float(v) for k, v in stats.items() if isinstance(v, (int, float, bool))}
        return EpisodeResult(name, seed, metrics, planned, *phases, scalars, series=series)
    finally:
        env.close()


def planned_metrics(ps: dict[str, np.ndarray], dt: float, f_max: float) -> dict[str, float]:
    """The paper's `planned` row: the plan's force series interpolated to the control rate
    before differencing. The planned human walks along the planned force, so its heading is
    the planned force direction (held while standing), one step per plan."""
    t = np.asarray(ps["t"], dtype=float)
    force = M.planned_force_series(t, ps["force"], dt)
    step = float(np.median(np.diff(t))) if len(t) > 1 else dt
    q = np.asarray(ps["q"]).round()
    # Unit steps along the planned direction: heading_series then reads that direction.
    direction = np.asarray(ps["direction"], dtype=float)
    walk = np.cumsum(np.stack([np.cos(direction), np.sin(direction)], axis=1) * q[:, None], axis=0)
    return M.EpisodeMetrics(
        F_dot_rms=M.f_dot_rms(force, dt),
        theta_dot_rms=M.theta_dot_rms(np.vstack([[0.0, 0.0], walk])[1:], step, q, 0.5),
        t_over_Fmax=M.t_over_fmax(force, dt, f_max),
        n_state_changes=M.n_state_changes(q),
        success=True, human_collisions=0, robot_collisions=0, rope_contacts=0,
        time_to_goal=float(t[-1] - t[0]),
    ).as_dict()


def split_metrics(series: dict[str, np.ndarray], t_split: float, dt: float, f_max: float,
                  steps_per_decision: int) -> tuple[dict, dict]:
    """The four comfort metrics of the log before and after t_split (both keep the sample at
    t_split), computed as GuideEnv.episode_metrics does (the heading once per human step)."""
    from guide_env.env import MIN_HUMAN_STEP

    t, n = series["t"], steps_per_decision
    out = []
    for keep in (t <= t_split + 1e-9, t >= t_split - 1e-9):
        force, track, q = series["force"][keep], series["track"][keep], series["q"][keep]
        out.append({
            "F_dot_rms": M.f_dot_rms(force, dt),
            "theta_dot_rms": M.theta_dot_rms(track[::n], n * dt, q[::n], MIN_HUMAN_STEP),
            "t_over_Fmax": M.t_over_fmax(force, dt, f_max),
            "n_state_changes": float(M.n_state_changes(q)),
        })
    return out[0], out[1]


def _series_path(out: Path, controller: str, seed: int) -> Path:
    safe = controller.replace("/", "_").replace(":", "-")
    return out / "series" / f"{safe}__{seed}.npz"


def save_result(out: Path, r: EpisodeResult) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **r.series)
    atomic_write(_series_path(out, r.controller, r.seed), lambda f: f.write(buf.getvalue()))
    line = json.dumps({"controller": r.controller, "seed": r.seed, "metrics": r.metrics, "planned": r.planned,
                       "metrics_identification": r.metrics_identification, "metrics_guidance": r.metrics_guidance,
                       "controller_stats": r.controller_stats})
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "episodes.jsonl", "a") as f:
        f.write(line + "\n")
        f.flush()
        os.fsync(f.fileno())


def load_results(out: Path) -> dict[tuple[str, int], EpisodeResult]:
    """Finished episodes in ``out`` (a torn last line from a crash is skipped)."""
    results: dict[tuple[str, int], EpisodeResult] = {}
    path = out / "episodes.jsonl"
    if not path.exists():
        return results
    for line in path.read_text().splitlines():
        try:
            d = json.loads(line)
            r = EpisodeResult(d["controller"], int(d["seed"]), d["metrics"], d.get("planned"),
                              d.get("metrics_identification"), d.get("metrics_guidance"), d.get("controller_stats"))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            continue
        if _series_path(out, r.controller, r.seed).exists():
            results[(r.controller, r.seed)] = r
    return results


def load_series(out: Path, controller: str, seed: int) -> dict[str, np.ndarray]:
    with np.load(_series_path(out, controller, seed)) as z:
        return {k: z[k] for k in z.files}


def _stats(values: list[float]) -> dict[str, float]:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if len(v) == 0:
        return {"mean": float("nan"), "std": float("nan")}
    return {"mean": float(v.mean()), "std": float(v.std())}


def summarise(results: dict[tuple[str, int], EpisodeResult], controllers: list[str]) -> dict[str, Any]:
    """Per controller: metric means/std over the seeds every compared controller succeeded on,
    success rate, counts, time to goal, and the fair-comparison RCI."""
    by_ctrl = {c: {s: r for (cc, s), r in results.items() if cc == c} for c in controllers}
    seeds_all = [set(v) for v in by_ctrl.values() if v]
    common = set.intersection(*seeds_all) if seeds_all else set()
    paired = sorted(s for s in common if all(by_ctrl[c][s].metrics["success"] for c in controllers))
    summary: dict[str, Any] = {}
    rows: dict[str, np.ndarray] = {}
    for c in controllers:
        eps = by_ctrl[c]
        ok = [eps[s] for s in paired]
        entry: dict[str, Any] = {
            "episodes": len(eps),
            "success_rate": float(np.mean([r.metrics["success"] for r in eps.values()])) if eps else float("nan"),
            "paired_seeds": len(paired),
            "time_to_goal": _stats([r.metrics["time_to_goal"] for r in eps.values() if r.metrics["success"]]),
        }
        for k in METRIC_KEYS:
            entry[k] = _stats([r.metrics[k] for r in ok])
        for k in COUNT_KEYS:
            entry[k] = float(sum(r.metrics.get(k, 0.0) for r in eps.values()))
        for phase in ("identification", "guidance"):
            split = [getattr(r, f"metrics_{phase}") for r in ok if getattr(r, f"metrics_{phase}")]
            if split:
                entry[f"{phase}_only"] = {k: _stats([m[k] for m in split]) for k in METRIC_KEYS}
        summary[c] = entry
        rows[c] = np.array([entry[k]["mean"] for k in METRIC_KEYS])
        planned = [eps[s].planned for s in paired if eps[s].planned]
        if planned and "planned" not in summary:
            summary["planned"] = {k: _stats([p[k] for p in planned]) for k in METRIC_KEYS}
            summary["planned"]["source"] = c
            rows["planned"] = np.array([summary["planned"][k]["mean"] for k in METRIC_KEYS])
    references = {k: rows[k] for k in M.REFERENCE_METHODS if k in rows and np.all(np.isfinite(rows[k]))}
    for name, row in rows.items():
        # fair_rci needs all four reference rows; a run without them reports no RCI
        if np.all(np.isfinite(row)) and len(references) == len(M.REFERENCE_METHODS):
            summary[name]["rci"] = M.fair_rci(references, name, row)
            summary[name]["rci_references"] = sorted(set(references) | {name})
    mpc = summary.get("mpc", {})
    for name, entry in summary.items():
        if name in M.REFERENCE_METHODS or "rci" not in entry or "rci" not in mpc:
            continue
        stats = lambda e: {"success_rate": e["success_rate"], "time_to_goal": e["time_to_goal"]["mean"], "rci": e["rci"]}  # noqa: E731
        verdict = M.comparison_verdict(stats(entry), stats(mpc))
        entry["verdict"] = {"comparable": verdict.comparable, "more_comfortable": verdict.more_comfortable, "reason": verdict.reason}
    return summary


def write_summary(out: Path, summary: dict[str, Any], args: Any) -> None:
    meta = {"scenario": args.scenario, "episodes": args.episodes, "seed": args.seed, "human": args.human}
    atomic_write_json(out / "summary.json", {"meta": meta, "controllers": summary})
    atomic_write_text(out / "summary.md", summary_table(summary, meta))


def _fmt(x: Any, nd: int = 3) -> str:
    if isinstance(x, dict):
        x = x.get("mean")
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}"


def summary_table(summary: dict[str, Any], meta: dict[str, Any]) -> str:
    """Table I's shape; where a row matches a paper method its value is given beside, in brackets."""
    lines = [
        f"Scenario `{meta['scenario']}`, {meta['episodes']} episodes from seed {meta['seed']}, {meta['human']} humans.",
        "Comfort metrics: means over the seeds on which every listed controller succeeded; "
        "[brackets]: the paper's Table I (real robot, one route).",
        "",
        "| method | F_dot_rms (N/s) | theta_dot_rms (rad/s) | t_over_Fmax (s) | n_state_changes | RCI | success | time to goal (s) | collisions h/r | rope contacts | solver failures |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, e in summary.items():
        paper = M.PAPER_TABLE_I.get(name, {})

        def cell(key: str, nd: int, paper_key: str | None = None) -> str:
            ref = paper.get(paper_key or key)
            return _fmt(e.get(key), nd) + (f" [{ref}]" if ref is not None else "")

        lines.append(
            f"| {name} | {cell('F_dot_rms', 3)} | {cell('theta_dot_rms', 3)} | {cell('t_over_Fmax', 3)} | "
            f"{cell('n_state_changes', 1)} | {cell('rci', 4, 'RCI')} | {_fmt(e.get('success_rate'), 2)} | "
            f"{_fmt(e.get('time_to_goal'), 1)} | {_fmt(e.get('human_collisions'), 0)}/{_fmt(e.get('robot_collisions'), 0)} | "
            f"{_fmt(e.get('rope_contacts'), 0)} | {_fmt(e.get('solver_failures'), 0)} |"
        )
    if not any("rci" in e for e in summary.values()):
        lines += ["", "RCI needs the reference rows: add mpc, elastic and inelastic to --controllers "
                  "(mpc also gives the planned row)."]
    for name, e in summary.items():
        if "verdict" in e:
            v = e["verdict"]
            word = "more comfortable than mpc" if v["more_comfortable"] else "not more comfortable than mpc"
            lines.append(f"- {name}: {word if v['comparable'] else 'not comparable with mpc'} ({v['reason']}).")
    return "\n".join(lines) + "\n"


def write_plots(out: Path, results: dict[tuple[str, int], EpisodeResult], controllers: list[str], scenario: str) -> None:
    """Per controller, its first seed: trajectories on the map with UKF ellipses, and force plots."""
    from guide_env.render import plot_episode, plot_forces
    from guide_env.scenarios import load_scenario

    for c in controllers:
        seeds = sorted(s for (cc, s) in results if cc == c)
        if not seeds:
            continue
        seed = seeds[0]
        series = load_series(out, c, seed)
        safe = c.replace("/", "_").replace(":", "-")
        title = f"{c}, {scenario}, seed {seed}"
        plot_forces(series, out / "plots" / f"force_{safe}.png", title=title)
        sc = load_scenario(scenario, seed=seed)
        plot_episode(sc.grid, series, series.get("path"), sc.goal, out / "plots" / f"trajectory_{safe}.png",
                     title=title, ellipses_every=2.0)
