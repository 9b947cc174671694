"""Closed-loop episodes of the MPC controller in GuideEnv (each a few seconds of CPU)."""

from __future__ import annotations

from pathlib import Path

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import yaml
from scipy import ndimage

import guide_env  # noqa: F401  (registers GuideDog-v0)
from guide_env.human import SUBJECT_1, SUBJECT_2, HumanParams
from guide_env.maps import OccupancyGrid, save_map
from mpc_baseline.controller import MPCController
from mpc_baseline.robot_mpc import body_circles

RES = 0.05
HAIRPIN = {"name": "hairpin", "map": "hairpin_map.yaml", "human_start": [2.0, 1.75, 0.0], "goal": [4.0, 4.45]}


def hairpin_grid() -> OccupancyGrid:
    """Two 1.5 m corridors joined by a U-bend round a 1.2 m wall (configs/scenarios/hairpin.yaml)."""
    free = np.zeros((round(6.2 / RES), round(11.0 / RES)), dtype=bool)
    for x0, x1, y0, y1 in ((1.0, 8.0, 1.0, 2.5), (8.0, 10.0, 1.0, 5.2), (1.0, 10.0, 3.7, 5.2)):
        free[round(y0 / RES):round(y1 / RES), round(x0 / RES):round(x1 / RES)] = True
    walls = ndimage.binary_dilation(free, np.ones((5, 5), bool)) & ~free
    return OccupancyGrid(free=free, occupied=walls, resolution=RES)


def write_hairpin(directory: Path) -> Path:
    """The scenario files; ``python tests/mpc/test_mpc_closed_loop.py`` rewrites configs/scenarios/."""
    directory.mkdir(parents=True, exist_ok=True)
    save_map(hairpin_grid(), directory / "hairpin_map.yaml")
    path = directory / "hairpin.yaml"
    path.write_text(yaml.safe_dump(HAIRPIN, sort_keys=False))
    return path


def no_identification() -> MPCController:
    c = MPCController()
    c.config = dataclasses.replace(c.config, identification=dataclasses.replace(c.config.identification, enabled=False))
    return c


def forward(env, controller, sent):
    """What the run loops do: the identified alpha, beta to the UKF."""
    if controller.human_params is not None and controller.human_params != sent:
        env.unwrapped.set_estimator_human_params(*controller.human_params)
    return controller.human_params or sent


def run(env, controller, seed: int, tamper=None, max_steps: int | None = None):
    obs, info = env.reset(seed=seed)
    controller.reset(info["scenario"])
    q, step_info, steps, sent = [], {}, 0, None
    while max_steps is None or steps < max_steps:
        obs_in = tamper(obs) if tamper else obs
        action = controller.act(obs_in)
        assert action.shape == (4,) and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)
        sent = forward(env, controller, sent)
        obs, _, terminated, truncated, step_info = env.step(action)
        q.append(env.unwrapped.human.q)
        steps += 1
        if terminated or truncated:
            break
    return step_info, np.array(q), obs


def test_corridor_episode_succeeds_with_identification():
    env = gym.make("GuideDog-v0", scenario="corridor")
    c = MPCController()
    info, _, _ = run(env, c, seed=3)
    m = info["metrics"]
    assert m["success"] and m["human_collisions"] == 0 and m["robot_collisions"] == 0
    assert c.stats["identification_end_t"] > 0 and c.human_params is not None
    ps = c.planned_series()
    # one entry per control step, identification and stops included
    assert len(ps["t"]) == c.step and np.allclose(np.diff(ps["t"]), env.unwrapped.dt)
    assert np.all((ps["force"] >= 0.0) & (ps["force"] <= 40.0 + 1e-6))


def test_hairpin_plans_a_stop_and_restart(tmp_path):
    env = gym.make("GuideDog-v0", scenario=str(write_hairpin(tmp_path)), human={"model": "paper"})
    c = no_identification()
    info, q, _ = run(env, c, seed=0)
    assert c.human_params is None and (c.alpha, c.beta) == (0.019, 0.008)  # configs/mpc.yaml's
    m = info["metrics"]
    assert m["success"] and m["human_collisions"] == 0 and m["robot_collisions"] == 0
    # the controller stood the person at the bend and walked them on: a planned stop schedule
    # or the safe stop's repositioning (which is what drives it at this bend today)
    assert c.stats["planned_restarts"] + c.stats["safe_stops"] >= 1
    changes = np.flatnonzero(np.diff(q) != 0)
    assert len(changes) >= 3 and q[changes[1] + 1] == 0 and q[-1] == 1  # start, stop, restart


def test_infeasible_estimate_falls_back_to_a_safe_stop():
    env = gym.make("GuideDog-v0", scenario="corridor")
    c = no_identification()

    def human_in_wall(obs):  # the estimate says the person stands in the wall: no plan is feasible
        obs = dict(obs)
        obs["human_world"] = np.array([4.0, 0.95], dtype=np.float32)
        return obs

    _, _, obs = run(env, c, seed=0, tamper=human_in_wall, max_steps=30)
    assert c.stats["solver_failures"] > 0 and c.stats["planner_failures"] > 0
    assert c.stats["safe_stops"] >= 1 and c.stopping
    command = c.scale.to_command(c.act(human_in_wall(obs)))
    # the force is eased below F_th (the person stands); the robot only repositions, slowly
    assert command[3] <= c.params.stop_force + 1e-6
    assert np.hypot(command[0], command[1]) <= c.params.reposition_speed + 0.1


def test_stage2_keeps_the_robot_off_the_estimated_human():
    env = gym.make("GuideDog-v0", scenario="corridor")
    c = no_identification()
    _, info = env.reset(seed=0)
    c.reset(info["scenario"])
    human = np.array([3.0, 0.2])
    ring = c._robot_obstacles(np.array([20.0, 20.0, 0.0]), human)  # far from the map: ring only
    g = c.rp.geometry
    # a robot circle kept d_s + r_d + r_obs from every ring point, in any direction
    a = np.linspace(0, 2 * np.pi, 721)
    for r in np.linspace(0.3, 1.0, 141):
        centre = human + r * np.column_stack([np.cos(a), np.sin(a)])
        ok = np.linalg.norm(centre[:, None] - ring[None], axis=2).min(1) >= g.d_s + g.r_d + g.r_obs
        assert np.all(~ok | (r >= g.r_h + g.r_d + c.params.human_clearance))


POPULATION = {"model": "population", "alpha_noise": 0.0, "beta_noise": 0.0}


@pytest.mark.parametrize("human, truth", [
    ({"model": "paper"}, (HumanParams.paper().alpha, HumanParams.paper().beta)),
    ({**POPULATION, "subject_mix": [0.0, 0.0]}, SUBJECT_1),
    ({**POPULATION, "subject_mix": [1.0, 1.0]}, SUBJECT_2),
], ids=["paper", "subject1", "subject2"])
def test_identification_recovers_the_human(human, truth):
    env = gym.make("GuideDog-v0", scenario="corridor", human=human)
    c = MPCController()
    obs, info = env.reset(seed=0)
    c.reset(info["scenario"])
    sent = None
    while c.identifying:
        action = c.act(obs)
        sent = forward(env, c, sent)
        obs, *_ = env.step(action)
    alpha, beta = truth
    assert abs(c.stats["identified_alpha"] / alpha - 1) < 0.10
    assert abs(c.stats["identified_beta"] - beta) < 0.02
    assert c.human_params == (c.stats["identified_alpha"], c.stats["identified_beta"])


if __name__ == "__main__":
    print(write_hairpin(Path(__file__).resolve().parents[2] / "configs" / "scenarios"))


def _reset_on(scenario: str) -> MPCController:
    env = gym.make("GuideDog-v0", scenario=scenario)
    c = no_identification()
    _, info = env.reset(seed=0)
    c.reset(info["scenario"])
    return c


def test_sight_pose_is_a_straight_pull_clear_of_the_map():
    c = _reset_on("doorway")
    g = c.hp.geometry
    for s in np.linspace(0.5, c.path.length - 1.5, 8):
        c.s_h = float(s)
        human = c.path.point_at(s)
        pose = c._sight_pose(human)
        assert pose is not None
        xf = pose[:2] - c.d_cf * np.array([np.cos(pose[2]), np.sin(pose[2])])
        rope = human + np.linspace(0, 1, 30)[:, None] * (xf - human)
        assert c.grid.clearance(rope).min() >= g.rope_clearance
        assert c.grid.clearance(body_circles(pose[:2], pose[2], g)).min() >= g.r_d + 0.5 * g.d_s
        phi = np.arctan2(*(xf - human)[::-1])
        assert abs(np.angle(np.exp(1j * (pose[2] - phi)))) <= c.hp.phi_theta + 1e-9
        assert c.hp.l_min - 1e-9 <= np.linalg.norm(xf - human) <= c.hp.l_max + 1e-9


def test_shield_sees_a_person_walking_into_a_wall():
    c = _reset_on("corridor")
    free_point = c.path.point_at(2.0)
    wall = c.points[np.argmin(np.linalg.norm(c.points - free_point, axis=1))]
    away = (free_point - wall) / np.linalg.norm(free_point - wall)
    human = wall + 0.45 * away
    pose = np.array([*(human + 1.4 * np.array([away[1], -away[0]])), 0.3])
    obs = {}
    for velocity, expected in ((-0.5 * away, True), (0.5 * np.array([away[1], -away[0]]), False), (0.5 * away, False)):
        c_, s_ = np.cos(pose[2]), np.sin(pose[2])
        obs["human_velocity"] = np.array([c_ * velocity[0] + s_ * velocity[1], -s_ * velocity[0] + c_ * velocity[1]])
        assert c._heading_into_wall(human, pose, obs) is expected


def test_a_plan_whose_rope_crosses_a_wall_is_cut_where_it_does():
    """Both bodies clear of the map, the rope through a wall between them: not a plan to keep."""
    from types import SimpleNamespace

    c = _reset_on("doorway")
    c.params = dataclasses.replace(c.params, route_width=np.inf)  # wherever the wall point is; the route has its own test
    g, N, grid = c.hp.geometry, c.hp.N, c.grid
    found = None
    for w in c.points[::7]:
        for a in np.linspace(0.0, np.pi, 8, endpoint=False):
            d = np.array([np.cos(a), np.sin(a)])
            human, xf = w - 0.7 * d, w + 0.55 * d
            xd = xf + c.d_cf * d
            if (grid.clearance(human) >= g.r_h + g.d_s
                    and grid.clearance(body_circles(xd, a, g)).min() >= g.r_d + g.d_s):
                found = human, xd, a
                break
        if found:
            break
    assert found is not None
    human, xd, yaw = found
    plan = SimpleNamespace(q=np.zeros(N + 1, dtype=int), xh=np.tile(human, (N + 1, 1)),
                           xd=np.tile(xd, (N + 1, 1)), theta=np.full(N + 1, yaw), horizon_s=N * c.hp.T)
    assert c._plan_clear(plan) == 0.0
    away = human - 1.3 * (xd - human) / np.linalg.norm(xd - human)  # the robot on the person's side
    plan.xd = np.tile(away, (N + 1, 1))
    plan.theta = np.full(N + 1, yaw + np.pi)
    assert grid.clearance(body_circles(away, yaw + np.pi, g)).min() >= g.r_d + g.d_s
    assert c._plan_clear(plan) == plan.horizon_s


def test_the_identification_manoeuvre_ends_before_a_narrow_place():
    """corridor is straight and 1.46 m wide (0.73 m of clearance on its centre line): the
    manoeuvre, which has no shield, runs on; asked for 0.8 m, the same corridor ends it.
    Regression: on random_office seed 2015 a person walking the rope's line, not the path,
    through a door right at the start hit its jamb during the manoeuvre."""
    c = _reset_on("corridor")
    c.s_h = 1.0
    assert not c._manoeuvre_ends_ahead(c.s_h + 1.4, 0.3)
    ip = dataclasses.replace(c.config.identification, clearance_min=0.8)
    c.config = dataclasses.replace(c.config, identification=ip)
    assert c._manoeuvre_ends_ahead(c.s_h + 1.4, 0.3)


def test_the_arrival_pull_needs_a_clear_straight_walk_to_the_goal():
    """Near the goal with the robot repositioned: pull while walking the rope's line reaches
    the goal before the rope gets short; not when the line misses it or the goal is far."""
    c = _reset_on("corridor")
    c.step, c.stop_t = 0, 0.0
    human = c.path.point_at(3.0)
    ahead = c.path.point_at(4.0) - human
    ahead /= np.linalg.norm(ahead)
    yaw = float(np.arctan2(ahead[1], ahead[0]))
    pose = np.array([*(human + (1.1 + c.d_cf) * ahead), yaw])  # fixed point 1.1 m ahead
    c.stop_target = pose.copy()
    c.goal = human + 0.5 * ahead
    assert c._arrival_line_clear(pose, human)
    c.goal = human + 0.5 * np.array([ahead[1], -ahead[0]])  # beside the person, off the rope's line
    assert not c._arrival_line_clear(pose, human)
    c.goal = human + 2.0 * ahead  # beyond arrival_radius
    assert not c._arrival_line_clear(pose, human)
    c.goal = human + 0.5 * ahead
    c.stop_target = pose + np.array([0.5, 0.0, 0.0])  # still repositioning
    assert not c._arrival_line_clear(pose, human)


def test_a_plan_into_the_door_across_the_corridor_is_cut():
    """random_office:1000002 leaves a room into a 1.3 m corridor with a door straight across:
    a plan parking the robot in that door, a rope length from the person and clear of the map,
    is cut at once (the person would then stand between the robot and the way on), unless the
    goal is near. Sight poses keep to the route too."""
    from types import SimpleNamespace

    c = _reset_on("random_office:1000002")
    g, N = c.hp.geometry, c.hp.N
    human, xd, yaw = np.array([8.9, 6.1]), np.array([8.9, 4.85]), -np.pi / 2
    assert c.grid.clearance(human) >= g.r_h + g.d_s
    assert c.grid.clearance(body_circles(xd, yaw, g)).min() >= g.r_d + g.d_s
    assert c.path.distance_to(xd[None])[0] > c.params.route_width
    plan = SimpleNamespace(q=np.ones(N + 1, dtype=int), xh=np.tile(human, (N + 1, 1)),
                           xd=np.tile(xd, (N + 1, 1)), theta=np.full(N + 1, yaw), horizon_s=N * c.hp.T)
    c.s_h = c.path.project(human)
    assert c._plan_clear(plan) == 0.0
    pose = c._sight_pose(human)
    assert pose is None or c.path.distance_to(pose[None, :2])[0] <= c.params.route_width
    c.s_h = c.path.length - 1.0
    assert c._plan_clear(plan) == plan.horizon_s


def test_the_arrival_pose_by_a_wall_stands_the_robot_sideways():
    """random_office:3012 ends at a goal 0.4 m from a wall; its person stood 0.54 m short of
    it with the robot against the wall beyond until the time limit. The arrival pose puts the
    fixed point on their line towards the goal, the robot clear of the wall (not facing along
    the rope, which reaches into it), and from there the arrival pull may start."""
    c = _reset_on("random_office:3012")
    g = c.hp.geometry
    human = np.array([12.41, 9.16])
    pose = c._arrival_pose(human)
    assert pose is not None
    assert c.grid.clearance(body_circles(pose[:2], pose[2], g)).min() >= g.r_d + 0.5 * g.d_s
    fixed = np.array(c._fixed_point(pose))
    e = (c.goal - human) / np.linalg.norm(c.goal - human)
    d = fixed - human
    assert abs(e[0] * d[1] - e[1] * d[0]) < 1e-9 and float(e @ d) > 0
    along = np.arctan2(e[1], e[0])
    facing = fixed + c.d_cf * np.array([np.cos(along), np.sin(along)])
    assert c.grid.clearance(body_circles(facing, along, g)).min() < g.r_d + 0.5 * g.d_s
    c.step, c.stop_t, c.stop_target = 0, 0.0, pose.copy()
    assert c._arrival_line_clear(pose, human)
    assert c._arrival_pose(human + 2.0 * (human - c.goal)) is None  # beyond arrival_radius


def test_a_rejected_plan_seeds_the_next_cold_start_once():
    """Stage 1 sees only the map points near its own guess; a plan the full-map check rejects
    starts the next solve (its points then include the walls it came near), but a seeded
    plan rejected again goes back to the sight guess, so no reject feeds on itself.
    Regressions: random_office 1000002's restart was rejected call after call from the same
    sight guess, 5 mm too near a wall it had not seen (the person stood 140 s); seeding from
    seeded rejects kept random_office 3003 on plans that left the route."""
    from types import SimpleNamespace

    c = _reset_on("random_office:1000002")
    N = c.hp.N
    human, xd, yaw = np.array([8.9, 6.1]), np.array([8.9, 4.85]), -np.pi / 2  # off the route: rejected
    pose = np.array([*xd, yaw])
    c.s_h = c.path.project(human)
    phi = np.full(N + 1, -np.pi / 2)
    rejected = SimpleNamespace(
        q=np.ones(N + 1, dtype=int), xh=np.tile(human, (N + 1, 1)), xd=np.tile(xd, (N + 1, 1)),
        theta=np.full(N + 1, yaw), horizon_s=N * c.hp.T, success=True, solve_time_s=0.0,
        F=np.linspace(8.0, 22.0, N + 1)[:, None] * np.stack([np.cos(phi), np.sin(phi)], 1),
        e_F=np.stack([np.cos(phi), np.sin(phi)], 1), l=np.linspace(1.1, 1.3, N + 1),
    )
    guesses = []

    class Planner:
        warm = False

        def plan(self, *args, initial=None, **kwargs):
            guesses.append(initial)
            return rejected

        def reset(self):
            pass

    c.planner = Planner()
    for _ in range(3):
        c._plan(0.0, pose, human, 8.0, 1)
    assert c.stats["plans_rejected"] == 3
    sight = c._sight_guess(human, pose, 8.0, 1)
    np.testing.assert_allclose(guesses[0], sight)

    def shifted(a):  # k = 1..N of the next call
        return np.r_[a[2:], a[-1:]]

    np.testing.assert_allclose(guesses[1][:, 0], shifted(np.linalg.norm(rejected.F, axis=1)))
    np.testing.assert_allclose(guesses[1][:, 2], shifted(rejected.l))
    np.testing.assert_allclose(guesses[2], sight)


def test_the_reposition_pose_follows_a_person_who_walked_on():
    """A safe stop's pose is chosen for where the person is; they still walk a reaction time
    and a step after the force drops, so once they are retarget_distance from there it is
    chosen anew (random_office 3009 leaned against the way on until the time limit)."""
    c = _reset_on("doorway")
    c.stopping, c.stop_t = True, 0.0
    human = c.path.point_at(2.0)
    pose = np.array([*c.path.point_at(3.3), 0.0])
    c.s_h = 2.0
    c._reposition(1.0, pose, human)
    first = c.stop_target.copy()
    c._reposition(2.0, pose, human + np.array([0.1, 0.0]))
    np.testing.assert_array_equal(c.stop_target, first)  # a sway is not a move
    assert c.stop_t == 0.0
    c.s_h = 2.8
    moved = c.path.point_at(2.8)
    c._reposition(3.0, pose, moved)
    np.testing.assert_allclose(c.stop_target, c._sight_pose(moved))
    assert not np.allclose(c.stop_target, first) and c.stop_t == 3.0


def test_the_robot_holds_where_no_route_passes_the_person():
    """The person stands in the only door and the reposition pose is beyond it: the robot holds
    instead of sliding round its ring towards them (random_office 3008: stage 2's relaxed rows
    gave way a little each solve and the robot backed into the person standing in the door)."""
    c = _reset_on("doorway")
    m = float(c.path.point_at(0.0)[0]) - 1.0  # the canvas margin: the person starts at m + 1
    human = np.array([m + 5.1, m + 2.5])
    pose, target = np.array([m + 4.2, m + 2.5, 0.0]), np.array([m + 6.2, m + 2.5, 0.0])
    c.stop_route = None
    ref = c._reposition_reference(pose, human, target)
    assert c.stop_route is None  # no route round them
    np.testing.assert_array_equal(ref, np.tile(pose, (c.rp.M + 1, 1)))
    aside = np.array([m + 4.2, m + 1.0, 0.0])  # a line that passes them by: straight on
    assert np.linalg.norm(c._reposition_reference(pose, human, aside)[-1, :2] - pose[:2]) > 0.1


def test_the_sight_pose_never_turns_the_robot_from_the_way_on():
    """A person in a door mouth with the path turning beyond: the reposition pose faces the robot
    along the way on, not back (random_office 1000008 stood 130 s at the clearest such pose)."""
    env = gym.make("GuideDog-v0", scenario="random_office")
    c = no_identification()
    _, info = env.reset(seed=1000008)
    c.reset(info["scenario"])
    human, c.s_h = np.array([5.047, 6.909]), 3.275  # the estimate when that pose was chosen
    g = c.hp.geometry
    aim, s = c._sight_aim(human, c.s_h, min(g.r_h + 0.5 * g.d_s, float(c.grid.clearance(human)) - 0.01))
    phi = float(np.arctan2(*(aim - human)[::-1]))
    lean = c._lean(phi, s)
    assert lean > 0.3  # the way on turns left of the pull
    pose = c._sight_pose(human)
    # the clearest pose there turned the robot 60 degrees right; with none turned left clear,
    # there is no sight pose (the safe stop takes the path a rope length ahead)
    assert pose is None or float(np.angle(np.exp(1j * (pose[2] - phi)))) * lean >= 0.0
