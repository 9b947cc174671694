"""The paper's standing/walking transition, the reaction delay and felt-force filter, the stochastic population."""

import dataclasses

import numpy as np
import pytest

from guide_env.config import HumanConfig, load_env_config
from guide_env.human import SUBJECT_1, SUBJECT_2, HumanModel, HumanParams, transition

T, F_TH, DF = 0.2, 8.0, 15.0  # delta_F * T = 3 N per step


def _human(**changes) -> HumanConfig:
    """configs/env.yaml's human section, ``changes`` made."""
    return dataclasses.replace(load_env_config().human, **changes)


def run(q0, forces):
    q, out = q0, []
    for f_now, f_next in zip(forces[:-1], forces[1:]):
        q = transition(q, f_next, f_now, F_TH, DF, T)
        out.append(q)
    return out


@pytest.mark.parametrize(
    "q0, forces, expected",
    [
        (0, [2.0, 4.0, 6.0], [0, 0]),  # slow rise below F_th: keeps standing
        (0, [2.0, 5.0], [1]),  # a jump of delta_F*T starts walking
        (0, [2.0, 4.99], [0]),  # just under the jump threshold
        (0, [8.0, 8.0], [1]),  # at F_th walks
        (0, [7.99, 7.99], [0]),
        (1, [10.0, 10.0, 10.0], [1, 1]),  # steady force above F_th keeps walking
        (1, [10.0, 7.0], [1]),  # drop of exactly delta_F*T with F_k >= F_th keeps walking
        (1, [10.0, 6.99], [0]),  # a faster drop stops
        (1, [7.9, 9.0], [0]),  # F_k under F_th stops, even rising slowly
        (1, [12.0, 11.0, 9.0, 7.5, 7.0], [1, 1, 1, 0]),
    ],
)
def test_scripted_forces_give_the_paper_transitions(q0, forces, expected):
    assert run(q0, forces) == expected


def test_population_spans_the_paper_subjects():
    rng = np.random.default_rng(0)
    people = [HumanParams.sample(_human(), rng) for _ in range(400)]
    alphas = np.array([p.alpha for p in people])
    betas = np.array([p.beta for p in people])
    assert alphas.min() < SUBJECT_1[0] and alphas.max() > SUBJECT_2[0]
    assert betas.min() < SUBJECT_1[1] and betas.max() > SUBJECT_2[1]


def test_walking_speed_is_clamped_at_zero():
    cfg = _human()
    p = HumanParams(alpha=0.0105, beta=-0.2, step_hz=1.8, reaction_delay=0.15, heading_noise=0.0, sway=0.0,
                    hesitation_prob=0.0, hesitation_time=0.0)
    h = HumanModel(cfg, p, 0.05, np.random.default_rng(0))
    for _ in range(40):
        v = h.step(10.0, np.array([1.0, 0.0]))
    assert h.q == 1 and np.allclose(v, 0.0)


def test_paper_human_walks_at_alpha_f_plus_beta_along_the_rope():
    p = HumanParams.paper()
    h = HumanModel(_human(), p, 0.05, np.random.default_rng(0))
    for _ in range(40):
        v = h.step(20.0, np.array([0.0, 1.0]))
    assert v[0] == pytest.approx(0.0, abs=1e-9)
    assert v[1] == pytest.approx(p.alpha * 20.0 + p.beta, rel=1e-3)  # felt force has settled at 20 N


# ------------------------------------------------------------ transition, reaction delay, felt force
DT = 0.05  # the env's control step


def _person(reaction_delay: float) -> HumanParams:
    """A noise-free person (no heading noise, sway or hesitation) with the given reaction delay."""
    return HumanParams(alpha=0.02, beta=0.01, step_hz=1.8, reaction_delay=reaction_delay, heading_noise=0.0,
                       sway=0.0, hesitation_prob=0.0, hesitation_time=0.0)


def _run(h: HumanModel, tensions: list[float]) -> tuple[list[int], list[float]]:
    """Step ``h`` through ``tensions`` along +x; the walking state and speed after each step."""
    qs, speeds = [], []
    for f in tensions:
        v = h.step(f, np.array([1.0, 0.0]))
        qs.append(h.q)
        speeds.append(float(v[0]))
    return qs, speeds


@pytest.mark.parametrize(
    "q, f_now, f_next, expected",
    [
        (0, 5.0, 7.0, 0),  # standing stays: a rise under delta_F*T, F_k under F_th
        (0, 2.0, 5.0, 1),  # standing -> walking on a jump of delta_F*T, far under F_th
        (0, 9.0, 0.0, 1),  # standing -> walking at F_k >= F_th, even as the force collapses (as printed)
        (1, 8.0, 5.0, 1),  # walking stays: F_k at F_th and a drop of exactly delta_F*T
        (1, 20.0, 16.9, 0),  # walking -> standing on a drop faster than delta_F*T, far over F_th
        (1, 7.9, 30.0, 0),  # walking -> standing at F_k < F_th, even on a jump
    ],
    ids=["stand-stays", "stand-jump-walks", "stand-level-walks", "walk-stays", "walk-drop-stops", "walk-level-stops"],
)
def test_transition_four_cases(q: int, f_now: float, f_next: float, expected: int) -> None:
    """Standing walks on a jump OR at F_th; walking keeps on if no fast drop AND at F_th (F_k, not F_{k+1})."""
    assert transition(q, f_next, f_now, F_TH, DF, T) == expected


def test_transition_thresholds_scale_with_the_step_and_f_th() -> None:
    """The jump and drop thresholds are delta_F * T (T the decision step); the level one is F_th."""
    assert transition(0, 7.0, 2.0, F_TH, DF, 0.2) == 1 and transition(0, 7.0, 2.0, F_TH, DF, 0.4) == 0  # 5 N: 3 vs 6
    assert transition(1, 15.0, 20.0, F_TH, DF, 0.4) == 1 and transition(1, 15.0, 20.0, F_TH, DF, 0.2) == 0
    assert transition(0, 9.0, 9.0, 8.0, DF, T) == 1 and transition(0, 9.0, 9.0, 10.0, DF, T) == 0
    assert transition(1, 9.0, 9.0, 8.0, DF, T) == 1 and transition(1, 9.0, 9.0, 10.0, DF, T) == 0


@pytest.mark.parametrize("delay", [0.0, 0.15, 0.2, 0.4])
def test_a_tension_step_is_acted_on_only_after_the_reaction_delay(delay: float) -> None:
    """A 20 N step at t = 0 (no filter, a decision every control step): the person stands for
    exactly reaction_delay / dt steps, then walks at alpha * 20 + beta."""
    cfg = _human(step_T=DT, felt_force_tau=0.0)
    p = _person(delay)
    qs, speeds = _run(HumanModel(cfg, p, DT, np.random.default_rng(0)), [20.0] * 12)
    n = round(delay / DT)
    assert qs == [0] * n + [1] * (12 - n)
    assert speeds[:n] == [0.0] * n
    assert speeds[n:] == pytest.approx([p.alpha * 20.0 + p.beta] * (12 - n))


def test_a_change_of_pull_reaches_the_walking_speed_one_reaction_delay_later() -> None:
    """Walking at 20 N, the tension steps to 30 N: the speed keeps alpha * 20 + beta for the
    reaction delay (0.2 s, 4 steps), then takes alpha * 30 + beta."""
    cfg = _human(step_T=DT, felt_force_tau=0.0)
    p = _person(0.2)
    h = HumanModel(cfg, p, DT, np.random.default_rng(0))
    _run(h, [20.0] * 10)
    qs, speeds = _run(h, [30.0] * 8)
    assert qs == [1] * 8
    assert speeds == pytest.approx([p.alpha * 20.0 + p.beta] * 4 + [p.alpha * 30.0 + p.beta] * 4)


def test_the_person_decides_once_per_step_T() -> None:
    """With step_T = 4 control steps, a pull arriving just after a decision waits for the next one."""
    cfg = _human(step_T=4 * DT, felt_force_tau=0.0)
    qs, _ = _run(HumanModel(cfg, _person(0.0), DT, np.random.default_rng(0)), [0.0] + [20.0] * 8)
    assert qs == [0, 0, 0, 0, 1, 1, 1, 1, 1]


def test_felt_force_is_a_first_order_lag_of_the_tension() -> None:
    """After n steps of a 20 N step the felt force is 20 (1 - (tau / (tau + dt))^n), the implicit
    first-order filter of time constant felt_force_tau; with a fine step it is 63 % there at t = tau."""
    cfg = _human(felt_force_tau=0.1)
    h = HumanModel(cfg, _person(0.0), DT, np.random.default_rng(0))
    for n in range(1, 21):
        h.step(20.0, np.array([1.0, 0.0]))
        assert h.felt == pytest.approx(20.0 * (1.0 - (0.1 / (0.1 + DT)) ** n), rel=1e-12)
    fine = HumanModel(cfg, _person(0.0), 0.001, np.random.default_rng(0))
    for _ in range(100):  # 0.1 s = tau
        fine.step(20.0, np.array([1.0, 0.0]))
    assert fine.felt == pytest.approx(20.0 * (1.0 - np.exp(-1.0)), rel=0.01)


def test_walking_speed_uses_the_filtered_force_from_reaction_delay_ago() -> None:
    """With the filter (tau 0.1 s) and a 0.1 s delay (2 steps), the speed after step j is alpha times
    the felt force after step j - 2, plus beta: filtered, then delayed."""
    cfg = _human(step_T=DT, felt_force_tau=0.1)
    p = _person(0.1)
    qs, speeds = _run(HumanModel(cfg, p, DT, np.random.default_rng(0)), [20.0] * 20)
    felt_after = lambda j: 20.0 * (1.0 - (0.1 / (0.1 + DT)) ** (j + 1))  # noqa: E731
    assert qs[6:] == [1] * 14
    assert speeds[6:] == pytest.approx([p.alpha * felt_after(j - 2) + p.beta for j in range(6, 20)], rel=1e-12)
