"""Learning curves of a PPO run from its TensorBoard logs: comfort metrics and success against
env steps, with the MPC demonstrations' level as a dashed line.

    python -m agents.curves runs/ppo_guidedog   # writes runs/ppo_guidedog/ppo_learning_curves.png
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np

from guide_env.fileio import atomic_write

PANELS = ("F_dot_rms", "theta_dot_rms", "t_over_Fmax", "n_state_changes", "success")
MAX_SUCCESS_LINES = 6  # per-scenario success lines a panel's legend can still name; beyond, the overall rate


def read_scalars(tb_dir: Path, name: str = "ppo") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """tag -> (steps, values) over the event files of TensorBoard runs ``NAME_<n>`` under tb_dir
    (a run resumed into a new folder is joined, in step order)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, list[tuple[int, float]]] = {}
    for folder in sorted({p.parent for p in tb_dir.glob(f"{name}_[0-9]*/events.out.tfevents.*")}):
        acc = EventAccumulator(str(folder), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.step, e.value) for e in acc.Scalars(tag))
    series = {}
    for tag, points in out.items():
        points.sort()
        steps, values = zip(*points)
        series[tag] = (np.asarray(steps), np.asarray(values, dtype=float))
    return series


def _smooth(v: np.ndarray, window: int = 9) -> np.ndarray:
    if len(v) < window:
        return v
    kernel = np.ones(window) / window
    padded = np.pad(v, (window // 2, window - 1 - window // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def _success_tags(series: dict[str, tuple[np.ndarray, np.ndarray]]) -> list[str]:
    """Success per training scenario, or over all of them when there are too many to tell apart."""
    per_scenario = [t for t in series if t.startswith("episode/success_")]
    return per_scenario if len(per_scenario) <= MAX_SUCCESS_LINES else ["episode/success"]


def plot_learning_curves(run_dir: str | Path, out: str | Path | None = None, name: str = "ppo") -> Path:
    """Draw the curves of PPO run ``name`` (ppo or ppo_scratch) into ``out`` (default
    RUN/NAME_learning_curves.png); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    series = read_scalars(run_dir / "tb", name)
    if not any(t.startswith("episode/") for t in series):
        raise ValueError(f"{run_dir / 'tb'}: no finished {name} episodes logged yet (run train.py --stage ppo first)")
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4 * len(PANELS), 3.6))
    for ax, key in zip(axes, PANELS):
        tags = _success_tags(series) if key == "success" else [f"episode/{key}"]
        for tag in tags:
            if tag in series:
                steps, v = series[tag]
                label = tag.split("_", 1)[1] if tag.startswith("episode/success_") else "ppo"
                ax.plot(steps, _smooth(v), lw=1.2, label=label)
        if not any(tag in series for tag in tags):  # comfort is logged for finished episodes only
            ax.text(0.5, 0.6, "no successful episode", ha="center", transform=ax.transAxes, color="0.4")
        ref = series.get(f"ref/mpc_{key}")
        if ref is not None and np.isfinite(ref[1]).any():
            ax.axhline(float(np.nanmean(ref[1])), color="k", ls="--", lw=1, label="mpc (demos)")
        ax.set_title(key)
        ax.set_xlabel("env steps")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(out) if out is not None else run_dir / f"{name}_learning_curves.png"
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    atomic_write(out, lambda f: f.write(buf.getvalue()))
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Plot a PPO run's comfort metrics and success against env steps, "
                                            "with the MPC demonstrations' level as a dashed line.")
    p.add_argument("run", help="a train.py --out folder (it reads RUN/tb/NAME_<n>/)")
    p.add_argument("--name", default="ppo", choices=("ppo", "ppo_scratch"), help="which PPO run of the folder")
    p.add_argument("--out", help="PNG path (default RUN/NAME_learning_curves.png)")
    args = p.parse_args(argv)
    try:
        print(plot_learning_curves(args.run, args.out, args.name))
    except ValueError as e:
        raise SystemExit(str(e)) from None


if __name__ == "__main__":
    main()
