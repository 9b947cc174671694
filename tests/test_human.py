"""The paper's standing/walking transition and the stochastic population."""

import numpy as np
import pytest

from guide_env.config import HumanConfig
from guide_env.human import SUBJECT_1, SUBJECT_2, HumanModel, HumanParams, transition

T, F_TH, DF = 0.2, 8.0, 15.0  # delta_F * T = 3 N per step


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
    people = [HumanParams.sample(HumanConfig(), rng) for _ in range(400)]
    alphas = np.array([p.alpha for p in people])
    betas = np.array([p.beta for p in people])
    assert alphas.min() < SUBJECT_1[0] and alphas.max() > SUBJECT_2[0]
    assert betas.min() < SUBJECT_1[1] and betas.max() > SUBJECT_2[1]


def test_walking_speed_is_clamped_at_zero():
    cfg = HumanConfig()
    p = HumanParams(alpha=0.0105, beta=-0.2, step_hz=1.8, reaction_delay=0.15, heading_noise=0.0, sway=0.0,
                    hesitation_prob=0.0, hesitation_time=0.0)
    h = HumanModel(cfg, p, 0.05, np.random.default_rng(0))
    for _ in range(40):
        v = h.step(10.0, np.array([1.0, 0.0]))
    assert h.q == 1 and np.allclose(v, 0.0)


def test_paper_human_walks_at_alpha_f_plus_beta_along_the_rope():
    p = HumanParams.paper()
    h = HumanModel(HumanConfig(), p, 0.05, np.random.default_rng(0))
    for _ in range(40):
        v = h.step(20.0, np.array([0.0, 1.0]))
    assert v[0] == pytest.approx(0.0, abs=1e-9)
    assert v[1] == pytest.approx(p.alpha * 20.0 + p.beta, rel=1e-3)  # felt force has settled at 20 N
