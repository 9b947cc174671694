"""The one step helper: what a controller offers reaches the run loop, once per change."""

from __future__ import annotations

import numpy as np

from agents.baselines import StandStill
from guide_env.config import load_env_config
from guide_env.controller import ControllerStepper, ScenarioInfo


class Identifying:
    """Offers (alpha, beta) from its third step, revised at its fifth; a plan from the start."""

    name = "identifying"

    def reset(self, info) -> None:
        self.k, self.human_params, self.stats = 0, None, {"solver_failures": 0}

    def act(self, observation) -> np.ndarray:
        self.k += 1
        if self.k >= 3:
            self.human_params = (0.02, 0.01) if self.k < 5 else (0.03, 0.0)
        return np.zeros(4, np.float32)

    def planned_series(self) -> dict[str, np.ndarray]:
        return {"t": np.arange(self.k) * 0.05}


def test_identified_params_are_forwarded_once_per_change():
    sent: list[tuple[float, float]] = []
    stepper = ControllerStepper(Identifying(), lambda a, b: sent.append((a, b)))
    for _ in range(2):  # a reset forgets what was sent: the next episode's UKF starts from its prior
        stepper.reset(None)
        for _ in range(8):
            stepper.act({})
    assert sent == [(0.02, 0.01), (0.03, 0.0)] * 2
    assert stepper.stats() == {"solver_failures": 0} and len(stepper.planned_series()["t"]) == 8


def test_a_controller_offering_nothing_gets_the_protocols_defaults():
    def forward(alpha: float, beta: float) -> None:
        raise AssertionError("StandStill identifies no one")

    stepper = ControllerStepper(StandStill(), forward)
    stepper.reset(ScenarioInfo("x", None, np.zeros(2), None, load_env_config(), 0.05))
    assert stepper.act({}).shape == (4,)
    assert stepper.stats() == {} and stepper.planned_series() is None
