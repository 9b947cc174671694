"""The episode book both envs keep: logs that outgrow their room, the heading rate once per
human step, progress along the path, per-env resets and metrics, and the rope direction."""

import math

import numpy as np
import pytest

from guide_env.config import load_env_config
from guide_env.episode import COUNTED_EVENTS, EpisodeBook, rope_direction
from guide_env.path_batch import PathBatch
from guide_env.reference_path import ReferencePath

STEPS_PER_DECISION = 4
NO_EVENTS = {event: np.zeros(2, dtype=bool) for event in COUNTED_EVENTS.values()}


def _book(max_steps: int) -> EpisodeBook:
    """Two envs on a 10 m path along +x, both at its start facing +x."""
    path = ReferencePath(np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]))
    book = EpisodeBook(load_env_config(), PathBatch([path]), n=2, max_steps=max_steps,
                       steps_per_decision=STEPS_PER_DECISION)
    book.reset(np.arange(2), np.zeros(2, dtype=np.int64), np.zeros((2, 2)), np.zeros(2))
    return book


def test_rope_direction_points_from_the_track_to_the_anchor_and_is_zero_where_they_meet():
    track = np.array([[0.0, 0.0], [1.0, 1.0]])
    anchor = np.array([[3.0, 4.0], [1.0, 1.0]])
    np.testing.assert_allclose(rope_direction(track, anchor), [[0.6, 0.8], [0.0, 0.0]])


def test_a_walk_is_charged_its_turn_once_per_human_step_and_paid_its_progress():
    book = _book(max_steps=3)  # the logs outgrow their first room
    cfg, walking = book.cfg, np.array([1, 0])
    charged, progress = [], np.zeros(2)
    for k in range(1, 21):  # env 0 walks along the diagonal, 45 degrees off the path
        track = np.array([[0.1 * k, 0.1 * k], [0.0, 0.0]])
        book.record(np.zeros(2), walking, track, NO_EVENTS)
        terms = book.reward_terms(np.zeros(2), walking, NO_EVENTS, np.zeros(2, dtype=bool))
        charged.append(terms["heading_rate"][0])
        progress += terms["progress"]
        assert terms["heading_rate"][1] == 0.0 and terms["state_change"].tolist() == [0.0, 0.0]
    # the first human step turns the person from +x; the later ones go straight on
    due = [k for k, cost in enumerate(charged, start=1) if cost != 0.0]
    assert due == [STEPS_PER_DECISION]
    rate = (math.pi / 4) / cfg.human.step_T
    w = book.dt / max(10.0 / 0.5, 1.0)
    assert charged[due[0] - 1] == pytest.approx(-cfg.reward.heading_rate * (rate / cfg.reward.heading_rate_scale) ** 2 * w)
    np.testing.assert_allclose(progress, [cfg.reward.progress * 2.0 / 10.0, 0.0])
    assert book.series(0)["track"].shape == (21, 2)


def test_resetting_one_env_keeps_the_others_episode_and_metrics_name_only_the_done():
    book = _book(max_steps=8)
    hit = {**NO_EVENTS, "robot_collision": np.array([False, True])}
    for k in range(1, 4):
        book.record(np.array([5.0 * k, 50.0]), np.array([1, 0]), np.array([[0.1 * k, 0.0], [0.0, 0.0]]), hit)
    success, terminated, truncated = book.outcome(np.zeros((2, 2)), np.array([[9.0, 9.0], [9.0, 9.0]]), hit,
                                                  np.full(2, 0.15), np.full(2, 0.15))
    assert success.tolist() == [False, False]
    assert terminated.tolist() == [False, True] and truncated.tolist() == [True, False]
    metrics = book.metrics(np.array([1]), success, np.full(2, 0.15))
    assert math.isnan(metrics["robot_collisions"][0]) and metrics["robot_collisions"][1] == 3
    assert metrics["t_over_Fmax"][1] == pytest.approx(3 * book.dt)  # 50 N > F_max on each step
    book.reset(np.array([1]), np.zeros(1, dtype=np.int64), np.array([[2.0, 2.0]]), np.zeros(1))
    assert book.series(1)["track"].tolist() == [[2.0, 2.0]]
    assert book.series(0)["force"].tolist() == [0.0, 5.0, 10.0, 15.0]
    assert book.episode_metrics(0, False, 0.15).n_state_changes == 1
