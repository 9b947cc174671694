"""The paper's standing/walking transition, the reaction delay and felt-force filter, the
stochastic population, and the noise the caller feeds the batched person (HumanBatch)."""

import dataclasses

import numpy as np
import pytest

from guide_env.config import HumanConfig, load_env_config
from guide_env.human import SUBJECT_1, SUBJECT_2, HumanBatch, HumanParams, transition

T, F_TH, DF = 0.2, 8.0, 15.0  # delta_F * T = 3 N per step


def _human(**changes) -> HumanConfig:
    """configs/env.yaml's human section, ``changes`` made."""
    return dataclasses.replace(load_env_config().human, **changes)


class _Person:
    """One person as a HumanBatch of one, stepped with scalars. Its decision noise (a standard
    normal and a uniform per step) comes from a seeded generator, as the env's person stream
    gives it; the people here have no heading noise or hesitation, so the numbers must not
    matter."""

    def __init__(self, cfg: HumanConfig, p: HumanParams, dt: float, seed: int = 0) -> None:
        self.batch = HumanBatch(cfg, dt, 1)
        self.batch.reset(np.arange(1), [p], np.zeros(1))
        self.rng = np.random.default_rng(seed)

    @property
    def q(self) -> int:
        return int(self.batch.q[0])

    @property
    def felt(self) -> float:
        return float(self.batch.felt[0])

    def step(self, tension: float, rope_dir: np.ndarray) -> np.ndarray:
        z, u = self.rng.standard_normal(1), self.rng.random(1)
        return self.batch.step(np.array([tension]), np.asarray(rope_dir, dtype=float)[None], z, u)[0]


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
    h = _Person(cfg, p, 0.05)
    for _ in range(40):
        v = h.step(10.0, np.array([1.0, 0.0]))
    assert h.q == 1 and np.allclose(v, 0.0)


def test_paper_human_walks_at_alpha_f_plus_beta_along_the_rope():
    p = HumanParams.paper()
    h = _Person(_human(), p, 0.05)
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


def _run(h: _Person, tensions: list[float]) -> tuple[list[int], list[float]]:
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
    qs, speeds = _run(_Person(cfg, p, DT), [20.0] * 12)
    n = round(delay / DT)
    assert qs == [0] * n + [1] * (12 - n)
    assert speeds[:n] == [0.0] * n
    assert speeds[n:] == pytest.approx([p.alpha * 20.0 + p.beta] * (12 - n))


def test_a_change_of_pull_reaches_the_walking_speed_one_reaction_delay_later() -> None:
    """Walking at 20 N, the tension steps to 30 N: the speed keeps alpha * 20 + beta for the
    reaction delay (0.2 s, 4 steps), then takes alpha * 30 + beta."""
    cfg = _human(step_T=DT, felt_force_tau=0.0)
    p = _person(0.2)
    h = _Person(cfg, p, DT)
    _run(h, [20.0] * 10)
    qs, speeds = _run(h, [30.0] * 8)
    assert qs == [1] * 8
    assert speeds == pytest.approx([p.alpha * 20.0 + p.beta] * 4 + [p.alpha * 30.0 + p.beta] * 4)


def test_the_person_decides_once_per_step_T() -> None:
    """With step_T = 4 control steps, a pull arriving just after a decision waits for the next one."""
    cfg = _human(step_T=4 * DT, felt_force_tau=0.0)
    qs, _ = _run(_Person(cfg, _person(0.0), DT), [0.0] + [20.0] * 8)
    assert qs == [0, 0, 0, 0, 1, 1, 1, 1, 1]


def test_felt_force_is_a_first_order_lag_of_the_tension() -> None:
    """After n steps of a 20 N step the felt force is 20 (1 - (tau / (tau + dt))^n), the implicit
    first-order filter of time constant felt_force_tau; with a fine step it is 63 % there at t = tau."""
    cfg = _human(felt_force_tau=0.1)
    h = _Person(cfg, _person(0.0), DT)
    for n in range(1, 21):
        h.step(20.0, np.array([1.0, 0.0]))
        assert h.felt == pytest.approx(20.0 * (1.0 - (0.1 / (0.1 + DT)) ** n), rel=1e-12)
    fine = _Person(cfg, _person(0.0), 0.001)
    for _ in range(100):  # 0.1 s = tau
        fine.step(20.0, np.array([1.0, 0.0]))
    assert fine.felt == pytest.approx(20.0 * (1.0 - np.exp(-1.0)), rel=0.01)


def test_walking_speed_uses_the_filtered_force_from_reaction_delay_ago() -> None:
    """With the filter (tau 0.1 s) and a 0.1 s delay (2 steps), the speed after step j is alpha times
    the felt force after step j - 2, plus beta: filtered, then delayed."""
    cfg = _human(step_T=DT, felt_force_tau=0.1)
    p = _person(0.1)
    qs, speeds = _run(_Person(cfg, p, DT), [20.0] * 20)
    felt_after = lambda j: 20.0 * (1.0 - (0.1 / (0.1 + DT)) ** (j + 1))  # noqa: E731
    assert qs[6:] == [1] * 14
    assert speeds[6:] == pytest.approx([p.alpha * felt_after(j - 2) + p.beta for j in range(6, 20)], rel=1e-12)


# ------------------------------------------------------------ a batch, and the noise the caller feeds
def test_each_person_of_a_batch_acts_after_their_own_reaction_delay() -> None:
    """Four people of delays 0, 0.15, 0.2 and 0.4 s in one batch (one felt-force ring sized for
    the longest), the same 20 N step: each stands exactly their own reaction_delay / dt steps."""
    cfg = _human(step_T=DT, felt_force_tau=0.0)
    delays = [0.0, 0.15, 0.2, 0.4]
    h = HumanBatch(cfg, DT, 4)
    h.reset(np.arange(4), [_person(d) for d in delays], np.zeros(4))
    qs = []
    for _ in range(12):
        h.step(np.full(4, 20.0), np.tile([1.0, 0.0], (4, 1)), np.zeros(4), np.ones(4))
        qs.append(h.q.copy())
    qs = np.array(qs)
    for i, d in enumerate(delays):
        n = round(d / DT)
        assert qs[:, i].tolist() == [0] * n + [1] * (12 - n)


def _hesitant(prob: float) -> HumanParams:
    return dataclasses.replace(_person(0.0), hesitation_prob=prob, hesitation_time=0.275)


def _speeds(h: HumanBatch, tensions, uniforms, normals=None) -> list[float]:
    """Step a batch of one along +x with the given noise; the speed after each step."""
    normals = np.zeros(len(tensions)) if normals is None else normals
    return [float(h.step(np.array([f]), np.array([[1.0, 0.0]]), np.array([z]), np.array([u]))[0, 0])
            for f, u, z in zip(tensions, uniforms, normals)]


@pytest.mark.parametrize("u, hesitates", [(0.49, True), (0.5, False), (0.99, False)])
def test_a_person_hesitates_on_starting_when_the_uniform_is_under_hesitation_prob(u: float, hesitates: bool) -> None:
    """hesitation_prob 0.5, hesitation_time 0.275 s: a uniform under 0.5 at the decision that starts
    the walk keeps the person in place (walking state, zero speed) for 6 steps (t = 0 .. 0.25 s)."""
    cfg = _human(step_T=DT, felt_force_tau=0.0)
    p = _hesitant(0.5)
    h = HumanBatch(cfg, DT, 1)
    h.reset(np.arange(1), [p], np.zeros(1))
    speeds = _speeds(h, [20.0] * 10, [u] + [0.0] * 9)  # only the starting decision reads it
    walk = p.alpha * 20.0 + p.beta
    assert h.q[0] == 1
    assert speeds == pytest.approx([0.0] * 6 + [walk] * 4 if hesitates else [walk] * 10)


def test_the_hesitation_uniform_is_read_only_when_starting_to_walk() -> None:
    """A walking person fed uniforms of 0 never hesitates again; after a stop, the next start reads
    its own uniform afresh."""
    cfg = _human(step_T=DT, felt_force_tau=0.0)
    p = _hesitant(1.0)  # every start hesitates
    h = HumanBatch(cfg, DT, 1)
    h.reset(np.arange(1), [p], np.zeros(1))
    walk = p.alpha * 20.0 + p.beta
    assert _speeds(h, [20.0] * 10, [0.0] * 10) == pytest.approx([0.0] * 6 + [walk] * 4)
    assert _speeds(h, [0.0] * 3, [0.0] * 3) == [0.0] * 3  # the pull drops: stands
    assert h.q[0] == 0
    assert _speeds(h, [20.0] * 8, [0.0] * 8) == pytest.approx([0.0] * 6 + [walk] * 2)


def test_heading_noise_is_a_wandering_offset_fed_by_the_callers_normals() -> None:
    """heading_noise 0.1 rad, a decision every 2 steps: at each walking decision the heading offset
    becomes 0.7 x itself + 0.1 z (z that step's normal); between decisions the normals go unread.
    The walk keeps its speed and turns by the offset off the rope direction."""
    cfg = _human(step_T=2 * DT, felt_force_tau=0.0)
    p = dataclasses.replace(_person(0.0), heading_noise=0.1)
    h = HumanBatch(cfg, DT, 1)
    h.reset(np.arange(1), [p], np.zeros(1))
    z = np.random.default_rng(3).standard_normal(20)
    rope = np.array([0.6, 0.8])
    offset, speed = 0.0, p.alpha * 20.0 + p.beta
    for k in range(20):
        v = h.step(np.array([20.0]), rope[None], z[k:k + 1], np.ones(1))[0]
        if k % 2 == 0:
            offset = 0.7 * offset + 0.1 * z[k]
        assert np.hypot(*v) == pytest.approx(speed, rel=1e-12)
        turned = np.arctan2(rope[0] * v[1] - rope[1] * v[0], rope @ v)
        assert turned == pytest.approx(offset, abs=1e-12)
    assert abs(offset) > 0.01  # it did wander


def test_sway_is_lateral_at_half_the_step_rate_while_walking() -> None:
    """sway 0.02 m at step_hz 2: while walking the body adds a lateral velocity whose integral,
    the sway offset, swings +-0.02 m across the rope once a second and lags the velocity by a step;
    standing, there is none."""
    cfg = _human(step_T=0.01, felt_force_tau=0.0)
    p = dataclasses.replace(_person(0.0), sway=0.02, step_hz=2.0)
    dt = 0.01
    h = HumanBatch(cfg, dt, 1)
    h.reset(np.arange(1), [p], np.zeros(1))
    down = np.array([[0.0, -1.0]])  # the rope along -y: the sway is along x
    for _ in range(5):  # no pull: standing, no sway
        v = h.step(np.zeros(1), down, np.zeros(1), np.ones(1))[0]
        assert np.allclose(v, 0.0) and np.allclose(h.sway_offset, 0.0)
    offsets, velocities = [], []
    for _ in range(200):
        velocities.append(h.step(np.array([20.0]), down, np.zeros(1), np.ones(1))[0])
        offsets.append(h.sway_offset[0].copy())
    velocities, offsets = np.array(velocities), np.array(offsets)
    walk = p.alpha * 20.0 + p.beta
    np.testing.assert_allclose(velocities[:, 1], -walk)  # along the rope: the walk alone
    np.testing.assert_allclose(offsets[:, 1], 0.0, atol=1e-15)
    np.testing.assert_allclose(offsets[1:, 0], np.cumsum(velocities[:-1, 0]) * dt, atol=1e-12)  # a step behind
    assert offsets[0, 0] == 0.0
    assert offsets[:, 0].max() - offsets[:, 0].min() == pytest.approx(2 * 0.02, rel=0.02)
    assert np.sum(np.diff(np.sign(velocities[:, 0])) != 0) == 4  # two seconds, one sway cycle a second
