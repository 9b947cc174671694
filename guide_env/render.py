"""Top-down pictures of an episode: the map, the reference path, the tracks and the rope."""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from guide_env.fileio import atomic_write  # noqa: E402
from guide_env.maps import OccupancyGrid  # noqa: E402


def draw_map(ax, grid: OccupancyGrid) -> None:
    img = np.where(grid.free, 1.0, 0.55)
    if grid.occupied is not None:
        img = np.where(grid.occupied & ~grid.free, 0.1, img)
    x0, x1, y0, y1 = grid.extent
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")


def plot_episode(
    grid: OccupancyGrid,
    log: dict[str, np.ndarray],
    path_xy: np.ndarray | None,
    goal: tuple[float, float],
    out: str | Path,
    title: str = "",
    d_cf: float = 0.35,
    rope_every: float = 2.0,
    ellipses_every: float = 0.0,
) -> None:
    """Write a PNG of one episode: map, reference path, human and robot tracks, rope snapshots.

    ``ellipses_every`` > 0 draws the UKF's 95% human-position ellipses at that period (s).
    """
    human, robot, t = np.asarray(log["human"]), np.asarray(log["robot"]), np.asarray(log["t"])
    fig, ax = plt.subplots(figsize=(8, 7))
    draw_map(ax, grid)
    if path_xy is not None:
        ax.plot(path_xy[:, 0], path_xy[:, 1], "--", color="tab:green", lw=1.2, label="reference path")
    ax.plot(human[:, 0], human[:, 1], color="tab:orange", lw=2, label="human")
    ax.plot(robot[:, 0], robot[:, 1], color="tab:blue", lw=2, label="robot")
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    every = max(1, int(round(rope_every / dt)))
    for i in range(0, len(t), every):
        x, y, yaw = robot[i]
        fx, fy = x - d_cf * math.cos(yaw), y - d_cf * math.sin(yaw)
        ax.plot([fx, human[i, 0]], [fy, human[i, 1]], color="tab:red", lw=0.8, alpha=0.7)
        ax.plot([x, fx], [y, fy], color="tab:blue", lw=4, alpha=0.5, solid_capstyle="round")
    if ellipses_every > 0 and "est_mean" in log:
        from scipy.stats import chi2

        k = math.sqrt(chi2.ppf(0.95, 2))
        for i in range(0, len(t), max(1, int(round(ellipses_every / dt)))):
            cov = log["est_cov"][i]
            if not np.all(np.isfinite(cov)):
                continue
            vals, vecs = np.linalg.eigh(cov)
            angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
            ax.add_patch(Ellipse(log["est_mean"][i], 2 * k * math.sqrt(max(vals[1], 0)), 2 * k * math.sqrt(max(vals[0], 0)),
                                 angle=angle, fill=False, color="0.3", lw=0.6))
    ax.plot(*human[0], "o", color="tab:orange", ms=8)
    ax.plot(*goal, "*", color="gold", mec="k", ms=16, label="goal")
    pad = 1.5
    pts = np.concatenate([human, robot[:, :2], np.atleast_2d(goal)])
    ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
    ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    save_figure(fig, out)


def save_figure(fig, out: str | Path) -> None:
    """Render to PNG in memory, then write atomically."""
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(out, lambda f: f.write(buf.getvalue()))


def plot_forces(series: dict[str, np.ndarray], out: str | Path, title: str = "", d_cf: float = 0.35) -> None:
    """Force magnitude and direction over time, actual against planned where a plan exists (paper, Fig. 7c)."""
    t, robot, human = series["t"], series["robot"], series["human"]
    fx = robot[:, 0] - d_cf * np.cos(robot[:, 2])
    fy = robot[:, 1] - d_cf * np.sin(robot[:, 2])
    direction = np.unwrap(np.arctan2(fy - human[:, 1], fx - human[:, 0]))
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    a1.plot(t, series["force"], color="tab:red", lw=1.2, label="actual")
    if "planned_t" in series:
        a1.plot(series["planned_t"], series["planned_force"], color="k", lw=1.0, ls="--", label="planned")
        if "planned_direction" in series:
            pd = np.unwrap(series["planned_direction"])
            a2.plot(series["planned_t"], np.degrees(pd - direction[0]), color="k", lw=1.0, ls="--", label="planned")
    a1.set_ylabel("force (N)")
    a1.legend(loc="upper right", fontsize=8)
    a2.plot(t, np.degrees(direction - direction[0]), color="tab:red", lw=1.2, label="actual")
    a2.set_ylabel("direction (deg, from start)")
    a3.step(t, series["q"], where="post", color="tab:orange", label="walking")
    a3.plot(t, series["string"], color="tab:blue", label="string length s (m)")
    a3.set_ylabel("state / s")
    a3.set_xlabel("time (s)")
    a3.legend(loc="upper right", fontsize=8)
    a1.set_title(title)
    save_figure(fig, out)
