"""MP4 videos of seeded episodes: the env's camera beside a trace of the rope tension.

``write_episode_video`` replays one episode from its seed, exactly as ``run_episode`` in
agents/evaluation.py runs it (rendering reads the simulation and changes nothing in it), and
writes each frame as the scene (``env.render()``, 640x480, ``view`` "chase" or "top") with a
320x480 panel on its right: the true tension so far against time, with the F_max line.

``write_videos`` does that for every controller and seed into ``out/videos/NAME__SEED.mp4``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import guide_env  # noqa: E402,F401  (registers GuideDog-v0)
from agents.results import file_stem  # noqa: E402
from guide_env.camera import tension_color  # noqa: E402
from guide_env.controller import ControllerStepper  # noqa: E402

PANEL_WIDTH = 320
# A frame every this many control steps: 2 -> 10 fps at the 20 Hz control rate. A 640x480
# frame takes PyBullet's CPU renderer 50-150 ms (the step itself 2 ms), so 20 fps (every=1)
# doubles the time a video takes.
FRAME_EVERY = 2


def video_path(out: Path, controller: str, seed: int) -> Path:
    """``out/videos/NAME__SEED.mp4``, the controller name made safe for a file name."""
    return Path(out) / "videos" / f"{file_stem(controller)}__{seed}.mp4"


class ForcePanel:
    """The tension trace as an image, one Agg figure reused for every frame.

    The axes are drawn again only when the trace outgrows the time axis (it doubles); between,
    the saved background is restored and only the trace, the marker and the label are drawn.
    """

    def __init__(self, f_max: float, height: int, width: int = PANEL_WIDTH, title: str = "", t_span: float = 10.0) -> None:
        self.f_max, self.t_span = f_max, t_span
        dpi = 100
        self.fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes((0.2, 0.1, 0.74, 0.8))
        ax.axhline(f_max, color="tab:red", ls="--", lw=1.2)
        ax.text(0.02, f_max, f"F_max {f_max:g} N", color="tab:red", fontsize=8, va="bottom", transform=ax.get_yaxis_transform())
        ax.set_ylim(0, 1.5 * f_max)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("rope tension (N)")
        ax.grid(alpha=0.3)
        self.fig.suptitle(title, fontsize=9)
        (self.line,) = ax.plot([], [], color="k", lw=1.2, animated=True)
        (self.dot,) = ax.plot([], [], "o", ms=7, mec="k", animated=True)
        self.label = ax.text(0.03, 0.97, "", transform=ax.transAxes, fontsize=9, va="top", family="monospace", animated=True)
        self._background = None

    def _redraw_axes(self) -> None:
        self.ax.set_xlim(0, self.t_span)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def image(self, t: np.ndarray, force: np.ndarray) -> np.ndarray:
        """(height, width, 3) uint8 of the trace ``force`` (N) against ``t`` (s)."""
        if self._background is None or t[-1] > self.t_span:
            while t[-1] > self.t_span:
                self.t_span *= 2
            self._redraw_axes()
        self.canvas.restore_region(self._background)
        f = float(force[-1])
        self.line.set_data(t, np.minimum(force, 1.48 * self.f_max))
        self.dot.set_data([t[-1]], [min(f, 1.48 * self.f_max)])
        self.dot.set_color(tension_color(f, self.f_max) / 255.0)
        self.dot.set_markeredgecolor("k")
        self.label.set_text(f"t {t[-1]:6.2f} s\nF {f:6.1f} N")
        for artist in (self.line, self.dot, self.label):
            self.ax.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()


def write_episode_video(
    controller_name: str,
    seed: int,
    env_kwargs: dict[str, Any],
    config: str | None,
    path: str | os.PathLike,
    view: str = "chase",
    every: int = FRAME_EVERY,
    progress: bool = True,
) -> Path:
    """Replay controller ``controller_name``'s episode on ``seed`` and write it to ``path`` (MP4).

    The episode is the one ``agents.evaluation.run_episode(controller_name, seed, env_kwargs,
    config)`` runs: the same env settings (``env_kwargs`` under the controller's own overrides),
    the same seed, the same :class:`~guide_env.controller.ControllerStepper`. A frame is taken at
    reset, every ``every`` control steps and at the last step, at ``control_hz / every`` fps.
    The file appears whole or not at all (written beside ``path``, then renamed).
    """
    from tqdm import tqdm

    from agents.registry import make_controller

    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    path = Path(path)
    controller, overrides = make_controller(controller_name)
    env = gym.make("GuideDog-v0", config=config, render_mode="rgb_array", **{**env_kwargs, **overrides, "render_view": view})
    u = env.unwrapped
    fps = u.metadata["render_fps"] / every
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".mp4")
    os.close(fd)
    bar = None
    try:
        import imageio.v2 as imageio

        stepper = ControllerStepper.for_env(controller, env)
        obs, info = env.reset(seed=seed)
        stepper.reset(info["scenario"])
        scene = u.render()
        panel = ForcePanel(u.cfg.human.F_max, scene.shape[0], title=f"{controller_name}  seed {seed}  ({u.cfg.scenario})")
        ts, fs = [u.t], [u.traction.tension]
        bar = tqdm(total=int(round(u.time_limit / u.dt)), unit="step", desc=f"video {controller_name} {seed}",
                   disable=not progress, dynamic_ncols=True, leave=False)
        with imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                                macro_block_size=16, ffmpeg_log_level="error") as writer:
            writer.append_data(np.concatenate([scene, panel.image(np.array(ts), np.array(fs))], axis=1))
            step = 0
            while True:
                obs, _, terminated, truncated, info = env.step(stepper.act(obs))
                step += 1
                ts.append(u.t)
                fs.append(info["tension"])
                bar.update()
                done = terminated or truncated
                if step % every == 0 or done:
                    writer.append_data(np.concatenate([u.render(), panel.image(np.array(ts), np.array(fs))], axis=1))
                if done:
                    break
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if bar is not None:
            bar.close()
        env.close()
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_videos(
    out: str | os.PathLike,
    controllers: list[str],
    seeds: list[int],
    env_kwargs: dict[str, Any],
    config: str | None,
    view: str = "chase",
    every: int = FRAME_EVERY,
    progress: bool = True,
) -> list[Path]:
    """One video per (controller, seed): ``out/videos/NAME__SEED.mp4`` (see ``video_path``).

    ``evaluate.py --video K`` calls ``write_videos(out, controllers, seeds[:K], env_kwargs,
    config, view)`` with the same ``env_kwargs`` and ``config`` as its episodes, so that each
    video shows the episode whose metrics are in ``out/episodes.jsonl``. Returns the paths
    written, controllers outer, seeds inner.
    """
    paths = []
    for name in controllers:
        for seed in seeds:
            paths.append(write_episode_video(name, int(seed), env_kwargs, config, video_path(Path(out), name, int(seed)),
                                             view=view, every=every, progress=progress))
    return paths
