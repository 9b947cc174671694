"""The fair comparison: adding a method never moves another row; doing nothing is no comfort."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.results import EpisodeResult
from agents.summary import pair_references, summarise, summary_table

REFERENCES = ["mpc", "elastic", "inelastic"]


def _episode(controller: str, seed: int, ok: bool, rng: np.random.Generator, scale: float = 1.0) -> EpisodeResult:
    metrics = {"F_dot_rms": scale * rng.uniform(5, 60), "theta_dot_rms": scale * rng.uniform(0.05, 0.4),
               "t_over_Fmax": scale * rng.uniform(0, 10), "n_state_changes": float(rng.integers(2, 60)),
               "success": ok, "time_to_goal": rng.uniform(40, 80) if ok else math.nan,
               "human_collisions": 0.0 if ok else 1.0, "robot_collisions": 0.0, "rope_contacts": 0.0}
    planned = None
    if controller == "mpc":
        planned = {"F_dot_rms": rng.uniform(2, 5), "theta_dot_rms": rng.uniform(0.05, 0.1), "t_over_Fmax": 0.0,
                   "n_state_changes": 6.0, "time_to_goal": metrics["time_to_goal"]}
    return EpisodeResult(controller, seed, metrics, planned)


def _results(seed: int = 0, n: int = 10, inelastic_wins: set[int] | None = None) -> dict:
    rng = np.random.default_rng(seed)
    out = {}
    for c in REFERENCES:
        for s in range(n):
            ok = s in inelastic_wins if (c == "inelastic" and inelastic_wins is not None) else s != 3
            out[(c, s)] = _episode(c, s, ok, rng, scale={"mpc": 0.5, "elastic": 1.0, "inelastic": 2.0}[c])
    return out


def _with(results: dict, name: str, wins: set[int], scale: float, n: int = 10, seed: int = 99) -> dict:
    rng = np.random.default_rng(seed)
    return {**results, **{(name, s): _episode(name, s, s in wins, rng, scale) for s in range(n)}}


def _reference_rows(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k in ("mpc", "elastic", "inelastic", "planned")}


def test_a_method_that_fails_half_its_seeds_moves_no_reference_row() -> None:
    """Adding `bc`, which succeeds on seeds 0-4 only, leaves the reference rows bit-identical.
    Pairing every listed controller moved mpc's F_dot_rms mean from 14.5 to 12.0 on such a set."""
    base = _results()
    with_bc = _with(base, "bc", {0, 1, 2, 3, 4}, 0.8)
    before, after = summarise(base, REFERENCES), summarise(with_bc, [*REFERENCES, "bc"])
    assert _reference_rows(after) == _reference_rows(before)
    assert before["mpc"]["paired_seeds"] == 9  # seed 3 failed for every reference controller
    bc = after["bc"]
    assert bc["paired_seeds"] == 4 and bc["success_rate"] == 0.5  # seeds 0, 1, 2, 4
    assert bc["F_dot_rms"]["mean"] == pytest.approx(np.mean([with_bc[("bc", s)].metrics["F_dot_rms"] for s in (0, 1, 2, 4)]))


def test_stand_is_not_comparable_and_moves_nothing() -> None:
    base = _results()
    before = summarise(base, REFERENCES)
    after = summarise(_with(base, "stand", set(), 0.0), [*REFERENCES, "stand"])
    assert _reference_rows(after) == _reference_rows(before)
    verdict = after["stand"]["verdict"]
    assert verdict == {"comparable": False, "more_comfortable": False,
                       "reason": "no seed on which it and the reference rows all succeeded"}
    assert "rci" not in after["stand"] and after["stand"]["paired_seeds"] == 0


def test_a_perfectly_comfortable_method_that_often_fails_is_not_more_comfortable() -> None:
    """Zero on every metric wherever it succeeds, but on 5 of 10 seeds against mpc's 9."""
    after = summarise(_with(_results(), "lazy", {0, 1, 2, 4, 5}, 0.0), [*REFERENCES, "lazy"])
    assert after["lazy"]["rci"] > after["mpc"]["rci"]
    assert after["lazy"]["verdict"]["comparable"] is False
    assert "success rate" in after["lazy"]["verdict"]["reason"]


def test_the_verdict_compares_times_over_the_paired_seeds() -> None:
    """A method as fast as mpc on every seed both finish is not "slower" because mpc also
    finished seeds the method failed (and those took mpc longer)."""
    results = _results()
    rng = np.random.default_rng(5)
    fast = {}
    for s in range(10):
        r = _episode("fast", s, s not in (3, 7), rng, 0.4)
        r.metrics["time_to_goal"] = results[("mpc", s)].metrics["time_to_goal"] if r.metrics["success"] else math.nan
        fast[("fast", s)] = r
    results[("mpc", 7)].metrics["time_to_goal"] = 1.0  # mpc's quickest seed, which fast fails
    summary = summarise({**results, **fast}, [*REFERENCES, "fast"])
    assert summary["fast"]["time_to_goal"]["mean"] == pytest.approx(
        np.mean([results[("mpc", s)].metrics["time_to_goal"] for s in range(10) if s not in (3, 7)]))
    assert "exceeds" not in summary["fast"]["verdict"]["reason"]


def test_a_reference_with_no_paired_success_is_left_out_of_every_rci() -> None:
    summary = summarise(_results(inelastic_wins=set()), REFERENCES)
    assert "rci" not in summary["inelastic"] and summary["inelastic"]["paired_seeds"] == 0
    assert summary["mpc"]["rci_references"] == ["elastic", "mpc", "planned"]
    assert "RCI references: elastic, mpc, planned." in summary_table(
        summary, {"scenario": "x", "episodes": 10, "seed": 0, "human": "population"})
    # inelastic succeeds only where elastic fails: keeping both leaves no seed, so inelastic goes
    kept, seeds = pair_references({"mpc": {0, 1, 2}, "elastic": {0, 1}, "inelastic": {2}})
    assert kept == ["elastic", "mpc"] and seeds == [0, 1]
    assert pair_references({"mpc": set(), "elastic": {0}}) == ([], [])


def test_the_planned_row_is_mpcs_whatever_the_order() -> None:
    base = _results()
    first = summarise(base, REFERENCES)
    reordered = summarise(base, ["inelastic", "elastic", "mpc"])
    assert first["planned"] == reordered["planned"] and first["planned"]["source"] == "mpc"
    mpc_planned = np.mean([base[("mpc", s)].planned["F_dot_rms"] for s in range(10) if s != 3])
    assert first["planned"]["F_dot_rms"]["mean"] == pytest.approx(mpc_planned)
    # an elastic run carries a plan too (the same planning): it is never the planned row
    for s in range(10):
        base[("elastic", s)].planned = {k: 0.0 for k in base[("mpc", s)].planned}
    assert summarise(base, ["elastic", "mpc", "inelastic"])["planned"] == first["planned"]
