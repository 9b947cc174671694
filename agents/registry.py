"""Controllers by name, each with the env settings it is compared under.

``make_controller("mpc")`` or ``"ppo:runs/x/model.zip"``: the part after the colon is passed to
the factory (a model path for learned controllers). The paper's comparison methods differ only
in traction: ``inelastic`` and ``elastic`` run the same planning with the reel fixed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from guide_env.controller import Controller


@dataclass(frozen=True)
class ControllerSpec:
    factory: Callable[[str | None], Controller]
    env_overrides: dict[str, Any] = field(default_factory=dict)
    help: str = ""


def _baseline(_: str | None) -> Controller:
    from agents.baselines import PathFollower

    return PathFollower()


def _mpc(_: str | None) -> Controller:
    from mpc_baseline.controller import MPCController

    return MPCController()


def _learned(default_folder: str, kind: str, shield: bool = True) -> Callable[[str | None], Controller]:
    def make(folder: str | None) -> Controller:
        from agents.learned import REPO, PolicyController

        controller = PolicyController(folder or REPO / default_folder, shield=shield)
        controller.name = kind
        return controller

    return make


REGISTRY: dict[str, ControllerSpec] = {
    "mpc": ControllerSpec(_mpc, {"traction": "fcd"}, "the paper's two-stage MPC with the FCD (identification first)"),
    "elastic": ControllerSpec(_mpc, {"traction": "elastic"}, "the same planning, elastic rope, reel fixed"),
    "inelastic": ControllerSpec(_mpc, {"traction": "inelastic"}, "the same planning, inelastic leash"),
    "baseline": ControllerSpec(_baseline, {"traction": "fcd"}, "path follower at a constant 18 N (FCD on)"),
    "baseline_elastic": ControllerSpec(_baseline, {"traction": "elastic"}, "path follower, elastic rope, no FCD"),
    "baseline_inelastic": ControllerSpec(_baseline, {"traction": "inelastic"}, "path follower, inelastic leash"),
    "ppo": ControllerSpec(_learned("agents/pretrained/ppo_guidedog", "ppo"), {"traction": "fcd"},
                          "PPO fine-tuned from BC+DAgger of the MPC (ppo:FOLDER loads another policy folder)"),
    "ppo_unshielded": ControllerSpec(_learned("agents/pretrained/ppo_guidedog", "ppo_unshielded", shield=False),
                                     {"traction": "fcd"}, "ppo without its shield, the ablation (ppo_unshielded:FOLDER)"),
    "bc": ControllerSpec(_learned("agents/pretrained/ppo_guidedog/bc", "bc"), {"traction": "fcd"},
                         "BC+DAgger clone of the MPC, no RL (bc:FOLDER loads another)"),
    "ppo_scratch": ControllerSpec(_learned("agents/pretrained/ppo_scratch", "ppo_scratch"), {"traction": "fcd"},
                                  "PPO from scratch, same step budget (ppo_scratch:FOLDER loads another)"),
}


def parse_name(name: str) -> tuple[str, str | None]:
    base, _, arg = name.partition(":")
    if base not in REGISTRY:
        choices = ", ".join(f"{k} ({v.help})" for k, v in REGISTRY.items())
        raise ValueError(f"unknown controller {base!r}; choose from: {choices}")
    return base, arg or None


def make_controller(name: str) -> tuple[Controller, dict[str, Any]]:
    """The controller and the env overrides it runs under."""
    base, arg = parse_name(name)
    spec = REGISTRY[base]
    controller = spec.factory(arg)
    controller.name = name
    return controller, dict(spec.env_overrides)
