"""env.render(): robot, rope and person together, the rope coloured by tension; RecordVideo and
agents/video.py write readable MP4s; render_mode=None builds nothing."""

from __future__ import annotations

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pybullet as pb
import pytest

import guide_env  # noqa: F401
from agents.baselines import PathFollower
from agents.video import video_path, write_episode_video, write_videos
from guide_env.camera import HEIGHT, WIDTH, tension_color
from guide_env.config import load_env_config
from guide_env.loader import ConfigError


def _env(view: str = "chase", render_mode: str | None = "rgb_array", **kw):
    return gym.make("GuideDog-v0", scenario="corridor", render_mode=render_mode, render_view=view, **kw)


def _guide(env, steps: int, render: bool = False):
    """The path follower for ``steps`` steps from seed 0; the frames if ``render``."""
    ctrl = PathFollower()
    obs, info = env.reset(seed=0)
    ctrl.reset(info["scenario"])
    frames = [env.render()] if render else []
    for _ in range(steps):
        obs, *_ = env.step(ctrl.act(obs))
        if render:
            frames.append(env.render())
    return frames


@pytest.mark.parametrize("view", ["chase", "top"])
def test_render_shows_robot_rope_and_person_at_640x480(view):
    env = _env(view)
    _guide(env, 40)
    img = env.render()
    u = env.unwrapped
    seg, rope = u._camera.segmentation, u._camera.rope_mask
    env.close()
    assert img.shape == (HEIGHT, WIDTH, 3) and HEIGHT >= 480 and WIDTH >= 640 and img.dtype == np.uint8
    # Each is seen, not hidden behind another: the person must not cover the robot.
    assert (seg == u.robot.body).sum() > 100
    assert (seg == u.human_body).sum() > 100
    assert rope.sum() > 30


def test_top_view_shows_the_walls_of_the_map():
    env = _env("top")
    env.reset(seed=0)
    env.render()
    u = env.unwrapped
    seen = set(np.unique(u._camera.segmentation).tolist())
    env.close()
    assert set(u.walls) <= seen


@pytest.mark.parametrize("view", ["chase", "top"])
def test_rope_colour_follows_the_tension(view):
    env = _env(view)
    env.reset(seed=0)
    u = env.unwrapped
    f_max = u.cfg.human.F_max
    slack = env.render()
    assert u.traction.tension == 0.0
    frames = _guide(env, 30, render=True)
    tension = u.traction.tension
    taut = frames[-1]
    env.close()
    assert 5.0 < tension < f_max  # the path follower holds about 18 N
    grey, green_red = tension_color(0.0, f_max), tension_color(tension, f_max)
    assert not np.array_equal(grey, green_red)
    count = lambda img, c: int((img == c).all(axis=-1).sum())  # noqa: E731
    assert count(slack, grey) > 30 and count(slack, green_red) == 0
    assert count(taut, green_red) > 30 and count(taut, grey) < 20


def test_tension_colours_run_grey_green_red_against_f_max():
    f_max = load_env_config().human.F_max
    assert f_max == 40.0
    grey, low, mid, high, over = (tension_color(f, f_max) for f in (0.0, 2.0, 20.0, 40.0, 45.0))
    assert grey[0] == grey[1] == grey[2]  # slack: grey
    assert low[1] > low[0] and low[1] > low[2]  # green
    assert high[0] > 200 and high[1] < 60  # red at F_max
    assert mid[0] > low[0] and high[0] > mid[1]
    assert not np.array_equal(over, high)  # beyond the limit stands out


def test_render_mode_none_builds_nothing_and_rendering_adds_no_body():
    plain = _env(render_mode=None)
    _guide(plain, 5)
    u = plain.unwrapped
    bodies = pb.getNumBodies(physicsClientId=u.client)
    assert plain.render() is None
    assert bodies == len(u.walls) + 3 and getattr(u, "_camera", None) is None  # the robot, its footprint, the person
    plain.close()
    drawn = _env("chase")
    _guide(drawn, 5, render=True)
    assert pb.getNumBodies(physicsClientId=drawn.unwrapped.client) == bodies
    drawn.close()


def test_rendering_leaves_the_episode_unchanged():
    series = []
    for render in (False, True):
        env = _env("chase" if render else "top", render_mode="rgb_array" if render else None)
        _guide(env, 25, render=render)
        log = env.unwrapped.episode_log
        series.append((log["force"], log["robot"], log["human"]))
        env.close()
    for a, b in zip(*series):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", ["side", "Top", 3])
def test_an_unknown_render_view_is_a_config_error_naming_the_key(bad):
    with pytest.raises(ConfigError, match="render_view"):
        load_env_config(render_view=bad)
    with pytest.raises(ConfigError, match="render_view"):
        gym.make("GuideDog-v0", render_mode="rgb_array", render_view=bad)


def test_render_before_reset_says_so():
    env = _env()
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.render()  # the wrapper gym.make adds would say it first
    env.close()


def test_record_video_writes_an_mp4(tmp_path):
    folder = tmp_path / "videos"
    env = gym.wrappers.RecordVideo(_env("top", episode={"time_limit": 1.0, "time_per_metre": 0.0}), str(folder), episode_trigger=lambda i: True,
                                   disable_logger=True)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(np.zeros(4, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    env.close()
    (video,) = folder.glob("*.mp4")
    frames = iio.imread(video)
    assert frames.shape == (steps + 1, HEIGHT, WIDTH, 3)


@pytest.mark.parametrize("every", [1, 2])
def test_write_episode_video_writes_the_episode_with_its_force_trace(tmp_path, every):
    path = write_episode_video("baseline", 0, {"scenario": "corridor", "episode": {"time_limit": 2.0, "time_per_metre": 0.0}}, None,
                               tmp_path / "v.mp4", view="chase", every=every, progress=False)
    assert path == tmp_path / "v.mp4"
    frames = iio.imread(path)
    steps = 40  # 2 s at 20 Hz; the path follower does not reach the goal in that time
    assert frames.shape[0] == steps // every + 1
    assert frames.shape[1] == HEIGHT and frames.shape[2] > WIDTH  # the scene and the panel beside it
    assert iio.immeta(path)["fps"] == pytest.approx(20 / every)
    # The panel draws the trace: it changes while the tension rises from 0.
    panel = frames[:, :, WIDTH:].astype(int)
    assert np.abs(panel[-1] - panel[0]).mean() > 0.6  # 0.1 s of trace changes it by about 0.3
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]  # no temporary left beside it


def test_write_videos_names_each_controller_and_seed(tmp_path):
    kw = {"scenario": "corridor", "episode": {"time_limit": 0.5, "time_per_metre": 0.0}}
    paths = write_videos(tmp_path, ["baseline", "baseline_elastic"], [0, 3], kw, None, view="top", every=1, progress=False)
    expected = [video_path(tmp_path, n, s) for n in ("baseline", "baseline_elastic") for s in (0, 3)]
    assert paths == expected and expected[0] == tmp_path / "videos" / "baseline__0.mp4"
    assert all(iio.imread(p).shape[0] == 11 for p in paths)


def test_a_failed_episode_leaves_no_file(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="unknown controller"):
        write_episode_video("no_such_controller", 0, {}, None, tmp_path / "x.mp4", progress=False)
    with pytest.raises(ConfigError, match="render_view"):
        write_episode_video("baseline", 0, {}, None, tmp_path / "x.mp4", view="side", progress=False)
    calls = []

    def act(self, obs):
        calls.append(1)
        if len(calls) > 5:
            raise RuntimeError("controller crashed")
        return np.zeros(4, dtype=np.float32)

    monkeypatch.setattr(PathFollower, "act", act)
    with pytest.raises(RuntimeError, match="crashed"):
        write_episode_video("baseline", 0, {"scenario": "corridor"}, None, tmp_path / "x.mp4", progress=False)
    assert len(calls) == 6
    assert list(tmp_path.iterdir()) == []  # neither the video nor its temporary
