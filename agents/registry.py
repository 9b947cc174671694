"""Controllers by name, each with the env settings it is compared under.

``make_controller("mpc")`` or ``"ppo:runs/x/model.zip"``: the part after the colon is passed to
the factory (a model path for learned controllers). The paper's comparison methods differ only
in traction: ``inelastic`` and ``elastic`` run the same planning with the reel fixed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from guide_env.controller import Controller

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class ControllerSpec:
    factory: Callable[[str | None], Controller]
    env_overrides: dict[str, Any] = field(default_factory=dict)
    help: str = ""
    # what the controller loads by default, relative to the repository: a policy folder or a config
    model: str | None = None


def _baseline(_: str | None) -> Controller:
    from agents.baselines import PathFollower

    return PathFollower()


def _stand(_: str | None) -> Controller:
    from agents.baselines import StandStill

    return StandStill()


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
    "mpc": ControllerSpec(_mpc, {"traction": "fcd"}, "the paper's two-stage MPC with the FCD (identification first)",
                          "configs/mpc.yaml"),
    "elastic": ControllerSpec(_mpc, {"traction": "elastic"}, "the same planning, elastic rope, reel fixed", "configs/mpc.yaml"),
    "inelastic": ControllerSpec(_mpc, {"traction": "inelastic"}, "the same planning, inelastic leash", "configs/mpc.yaml"),
    "stand": ControllerSpec(_stand, {"traction": "fcd"}, "the zero command: stands still and never pulls"),
    "baseline": ControllerSpec(_baseline, {"traction": "fcd"}, "path follower at a constant 18 N (FCD on)"),
    "baseline_elastic": ControllerSpec(_baseline, {"traction": "elastic"}, "path follower, elastic rope, no FCD"),
    "baseline_inelastic": ControllerSpec(_baseline, {"traction": "inelastic"}, "path follower, inelastic leash"),
    "ppo": ControllerSpec(_learned("agents/pretrained/ppo_guidedog", "ppo"), {"traction": "fcd"},
                          "PPO fine-tuned from BC+DAgger of the MPC (ppo:FOLDER loads another policy folder)",
                          "agents/pretrained/ppo_guidedog"),
    "ppo_unshielded": ControllerSpec(_learned("agents/pretrained/ppo_guidedog", "ppo_unshielded", shield=False),
                                     {"traction": "fcd"}, "ppo without its shield, the ablation (ppo_unshielded:FOLDER)",
                                     "agents/pretrained/ppo_guidedog"),
    "bc": ControllerSpec(_learned("agents/pretrained/ppo_guidedog/bc", "bc"), {"traction": "fcd"},
                         "BC+DAgger clone of the MPC, no RL (bc:FOLDER loads another)", "agents/pretrained/ppo_guidedog/bc"),
    "ppo_scratch": ControllerSpec(_learned("agents/pretrained/ppo_scratch", "ppo_scratch"), {"traction": "fcd"},
                                  "PPO from scratch, same step budget (ppo_scratch:FOLDER loads another)",
                                  "agents/pretrained/ppo_scratch"),
}


def parse_name(name: str) -> tuple[str, str | None]:
    base, _, arg = name.partition(":")
    if base not in REGISTRY:
        choices = ", ".join(f"{k} ({v.help})" for k, v in REGISTRY.items())
        raise ValueError(f"unknown controller {base!r}; choose from: {choices}")
    return base, arg or None


def make_spec(name: str) -> ControllerSpec:
    return REGISTRY[parse_name(name)[0]]


def model_files(name: str) -> list[Path]:
    """The files the controller loads (its policy or its MPC config), sorted; [] for none."""
    base, arg = parse_name(name)
    model = REGISTRY[base].model
    if model is None:
        return []
    path = Path(arg) if arg else REPO / model
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise ValueError(f"controller {name!r}: no model at {path}")
    return sorted(p for p in path.iterdir() if p.is_file() and p.suffix in (".zip", ".pkl", ".yaml"))


def make_controller(name: str) -> tuple[Controller, dict[str, Any]]:
    """The controller and the env overrides it runs under."""
    base, arg = parse_name(name)
    spec = REGISTRY[base]
    controller = spec.factory(arg)
    controller.name = name
    return controller, dict(spec.env_overrides)
