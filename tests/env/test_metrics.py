"""Comfort metrics on synthetic series, TOPSIS against Table I, and the fair comparison rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guide_env.metrics import (
    METRIC_KEYS,
    PAPER_TABLE_I,
    REFERENCE_METHODS,
    WEIGHTS,
    comparison_verdict,
    episode_metrics,
    f_dot_rms,
    fair_rci,
    heading_series,
    n_state_changes,
    t_over_fmax,
    theta_dot_rms,
    topsis,
)

DT = 0.05
TABLE = np.array([[PAPER_TABLE_I[m][k] for k in METRIC_KEYS] for m in REFERENCE_METHODS])
REFERENCE = {m: TABLE[i] for i, m in enumerate(REFERENCE_METHODS)}


def test_force_ramp_has_its_slope_as_rate() -> None:
    t = np.arange(0.0, 10.0, DT)
    assert f_dot_rms(5.0 + 3.0 * t, DT) == pytest.approx(3.0)
    # Vectors count by magnitude: a constant-magnitude force that rotates has no rate.
    rot = 20.0 * np.stack([np.cos(t), np.sin(t)], axis=1)
    assert f_dot_rms(rot, DT) == pytest.approx(0.0, abs=1e-9)
    # Alternating 10 N / 30 N at the control rate: |dF/dt| = 20 N / dt on every sample.
    assert f_dot_rms(np.where(np.arange(40) % 2, 30.0, 10.0), DT) == pytest.approx(20.0 / DT)


def test_circle_walk_gives_its_angular_speed() -> None:
    omega, radius = 0.3, 2.0
    t = np.arange(0.0, 20.0, DT)
    pos = radius * np.stack([np.cos(omega * t), np.sin(omega * t)], axis=1)
    walking = np.ones(len(t), dtype=bool)
    assert theta_dot_rms(pos, DT, walking) == pytest.approx(omega, rel=1e-6)
    # Turning the other way, crossing +-pi many times: unwrapped, same rate.
    assert theta_dot_rms(pos[::-1], DT, walking) == pytest.approx(omega, rel=1e-6)


def test_heading_holds_while_standing_and_on_tiny_moves() -> None:
    # East, stand (with sway-sized jitter below min_step), then east again: no heading change.
    east = np.stack([np.arange(10) * 0.05, np.zeros(10)], axis=1)
    jitter = east[-1] + np.array([[0.0, 0.001], [0.0, 0.0]] * 5)
    pos = np.vstack([east, jitter, east + [east[-1, 0] + 0.05, 0.0]])
    walking = np.r_[np.ones(10), np.ones(10), np.ones(10)].astype(bool)
    assert theta_dot_rms(pos, DT, walking) == pytest.approx(0.0, abs=1e-12)
    # Standing flags hold it even when the body moves sideways (e.g. pushed while standing).
    side = east[-1] + np.stack([np.zeros(10), np.arange(1, 11) * 0.05], axis=1)
    pos = np.vstack([east, side])
    walking = np.r_[np.ones(9), np.zeros(11)].astype(bool)  # stands from sample 9 on
    assert np.allclose(heading_series(pos, walking)[9:], 0.0)
    # Never moving: zero, not nan.
    assert theta_dot_rms(np.zeros((5, 2)), DT, np.ones(5, bool)) == 0.0


def test_t_over_fmax_and_state_changes() -> None:
    force = np.array([10, 41, 45, 39, 50, 40.0])
    assert t_over_fmax(force, DT, 40.0) == pytest.approx(3 * DT)
    assert n_state_changes([0, 0, 1, 1, 0, 1, 1, 1]) == 3
    assert n_state_changes([True]) == 0


def test_episode_metrics_holds_every_field() -> None:
    t = np.arange(0.0, 5.0, DT)
    pos = np.stack([0.5 * t, np.zeros_like(t)], axis=1)
    m = episode_metrics(10 + t, pos, np.ones(len(t), bool), DT, 40.0, success=True, rope_contacts=2,
                        time_to_goal=4.95)
    d = m.as_dict()
    for key in ("F_dot_rms", "theta_dot_rms", "t_over_Fmax", "n_state_changes", "success", "human_collisions",
                "robot_collisions", "rope_contacts", "time_to_goal"):
        assert key in d
    assert d["F_dot_rms"] == pytest.approx(1.0) and d["rope_contacts"] == 2 and d["success"] is True
    assert np.allclose(m.row(), [1.0, 0.0, 0.0, 0.0])
    failed = episode_metrics(10 + t, pos, np.ones(len(t), bool), DT, 40.0, success=False, time_to_goal=4.95)
    assert math.isnan(failed.time_to_goal)


def test_paper_weights_reproduce_table_i_rci() -> None:
    rci = topsis(TABLE, WEIGHTS["paper"])
    expected = [PAPER_TABLE_I[m]["RCI"] for m in REFERENCE_METHODS]
    assert np.allclose(np.round(rci, 4), expected, atol=0)


def test_topsis_matches_its_definition_and_the_weights_decide_the_order() -> None:
    """Row a is best on force rate, row b on heading rate: the paper's weights (heading rate
    0.579) put b first, equal weights a; each closeness is computed here from the definition."""
    m = np.array([[1.0, 0.30, 0.0, 4.0], [3.0, 0.10, 0.0, 4.0], [2.0, 0.20, 0.0, 8.0]])
    for preset in ("paper", "equal"):
        w = np.array(WEIGHTS[preset])
        v = [[m[i, j] / math.sqrt(sum(m[r, j] ** 2 for r in range(3))) * w[j] if m[:, j].any() else 0.0
              for j in range(4)] for i in range(3)]
        best = [min(v[i][j] for i in range(3)) for j in range(4)]
        worst = [max(v[i][j] for i in range(3)) for j in range(4)]
        expected = []
        for row in v:
            d_plus = math.dist(row, best)
            d_minus = math.dist(row, worst)
            expected.append(d_minus / (d_plus + d_minus))
        assert np.allclose(topsis(m, preset), expected, rtol=1e-12)
    assert np.argmax(topsis(m, "paper")) == 1
    assert np.argmax(topsis(m, "equal")) == 0


def test_zero_column_contributes_nothing() -> None:
    m = TABLE.copy()
    m[:, 2] = 0.0
    w = np.array(WEIGHTS["paper"])
    rci = topsis(m, w)
    assert np.isfinite(rci).all()
    # Same as dropping the column: its weight is simply lost.
    w_no_t = w.copy()
    w_no_t[2] = 0.0
    assert np.allclose(rci, topsis(TABLE, w_no_t))
    assert np.allclose(topsis(np.zeros((3, 4))), 1.0)
    with pytest.raises(ValueError, match="preset"):
        topsis(TABLE, "nope")


def test_fair_rci_is_independent_of_other_methods() -> None:
    ppo = np.array([6.0, 0.100, 0.3, 7])
    bc = np.array([5.0, 0.090, 0.0, 4])
    alone = fair_rci(REFERENCE, "ppo", ppo)
    # Scoring another method first, or a third, does not touch ppo's score.
    fair_rci(REFERENCE, "bc", bc)
    assert fair_rci(REFERENCE, "ppo", ppo) == alone
    assert alone == pytest.approx(float(topsis(np.vstack([TABLE, ppo]))[-1]))
    # A reference method gets its Table I score back.
    assert fair_rci(REFERENCE, "mpc", REFERENCE["mpc"]) == pytest.approx(0.8820, abs=5e-5)
    rows_as_dicts = {m: {k: PAPER_TABLE_I[m][k] for k in METRIC_KEYS} for m in REFERENCE_METHODS}
    assert fair_rci(rows_as_dicts, "ppo", dict(zip(METRIC_KEYS, ppo))) == alone


def test_fair_rci_takes_a_reference_set_without_the_fixed_ropes() -> None:
    """A reference row with no paired success is left out; mpc and planned must stay."""
    ppo = np.array([6.0, 0.100, 0.3, 7])
    without = {k: REFERENCE[k] for k in ("elastic", "mpc", "planned")}
    assert fair_rci(without, "ppo", ppo) == pytest.approx(float(topsis(np.vstack([TABLE[1:], ppo]))[-1]))
    assert fair_rci(without, "ppo", ppo) != fair_rci(REFERENCE, "ppo", ppo)
    with pytest.raises(ValueError, match="mpc and planned"):
        fair_rci({"mpc": REFERENCE["mpc"]}, "ppo", ppo)
    with pytest.raises(ValueError, match="mpc and planned"):
        fair_rci({**REFERENCE, "ppo": ppo}, "bc", ppo)


def test_comparison_verdict_rules() -> None:
    mpc = {"success_rate": 0.95, "time_to_goal": 40.0, "rci": 0.88}
    assert comparison_verdict({"success_rate": 0.94, "time_to_goal": 47.0, "rci": 0.9}, mpc).more_comfortable
    slow = comparison_verdict({"success_rate": 0.95, "time_to_goal": 48.5, "rci": 0.99}, mpc)
    assert not slow.comparable and "1.2x" in slow.reason
    lazy = comparison_verdict({"success_rate": 0.92, "time_to_goal": 30.0, "rci": 0.99}, mpc)
    assert not lazy.comparable and "success rate" in lazy.reason
    worse = comparison_verdict({"success_rate": 0.99, "time_to_goal": 30.0, "rci": 0.5}, mpc)
    assert worse.comparable and not worse.more_comfortable
