"""Sway moves the person's body, not the track the heading metric and the walk read."""

from __future__ import annotations

import pytest

from agents.evaluation import run_episode


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sway_leaves_the_heading_rate_alone(seed: int) -> None:
    """The path follower on `corridor`, with the default sway range and with no sway: the
    heading rate differs by under 15 %. With the sway offset taken in one step early (the body
    moves with a step's sway velocity during the next step's physics) seed 0 gave 0.334 rad/s
    against 0.080 without sway; with the person steering by the swaying body's rope angle,
    0.097 against 0.080."""
    swaying = run_episode("baseline", seed, {"scenario": "corridor"}).metrics["theta_dot_rms"]
    still = run_episode("baseline", seed, {"scenario": "corridor", "human": {"sway": [0.0, 0.0]}}).metrics["theta_dot_rms"]
    assert still > 0
    assert abs(swaying - still) <= 0.15 * still
