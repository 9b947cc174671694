"""The MPC controller's parts, each called directly on a scenario's map and reference path."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from guide_env.geometry import fixed_point
from mpc_checks import drawn_office_scene, scene
from mpc_baseline.guidance import Guidance, PlanCheck
from mpc_baseline.identification import IdentificationManoeuvre
from mpc_baseline.robot_mpc import body_circles
from mpc_baseline.route import MapPoints
from mpc_baseline.shield import Shield
from mpc_baseline.solver import PlanFailed


def standing_plan(N: int, T: float, human, xd, yaw, walking: bool = False) -> SimpleNamespace:
    """A plan that holds the person at ``human`` and the robot at (xd, yaw) for the horizon."""
    return SimpleNamespace(q=np.full(N + 1, int(walking)), xh=np.tile(human, (N + 1, 1)), xd=np.tile(xd, (N + 1, 1)),
                           theta=np.full(N + 1, yaw), horizon_s=N * T)


def test_stage2_keeps_the_robot_off_the_estimated_human():
    sc = scene("corridor")
    g, route = sc.geometry, sc.config.route
    human = np.array([3.0, 0.2])
    ring = MapPoints(sc.grid, g, route).for_robot(np.array([20.0, 20.0, 0.0]), human)  # far from the map: ring only
    # a robot circle kept d_s + r_d + r_obs from every ring point, in any direction
    a = np.linspace(0, 2 * np.pi, 721)
    for r in np.linspace(0.3, 1.0, 141):
        centre = human + r * np.column_stack([np.cos(a), np.sin(a)])
        ok = np.linalg.norm(centre[:, None] - ring[None], axis=2).min(1) >= g.d_s + g.r_d + g.r_obs
        assert np.all(~ok | (r >= g.r_h + g.r_d + route.human_clearance))


def test_sight_pose_is_a_straight_pull_clear_of_the_map():
    sc = scene("doorway")
    g, hp, sight = sc.geometry, sc.hp, sc.sight()
    for s in np.linspace(0.5, sc.path.length - 1.5, 8):
        human = sc.path.point_at(s)
        pose = sight.pose(human, float(s))
        assert pose is not None
        xf = np.array(fixed_point(*pose, g.d_cf))
        rope = human + np.linspace(0, 1, 30)[:, None] * (xf - human)
        assert sc.grid.clearance(rope).min() >= g.rope_clearance
        assert sc.grid.clearance(body_circles(pose[:2], pose[2], g)).min() >= g.r_d + 0.5 * g.d_s
        phi = np.arctan2(*(xf - human)[::-1])
        assert abs(np.angle(np.exp(1j * (pose[2] - phi)))) <= hp.phi_theta + 1e-9
        assert hp.l_min - 1e-9 <= np.linalg.norm(xf - human) <= hp.l_max + 1e-9


def test_shield_sees_a_person_walking_into_a_wall():
    sc = scene("corridor")
    shield = Shield(sc.grid, sc.geometry.r_h, sc.config.shield)
    points = sc.grid.boundary_points
    free_point = sc.path.point_at(2.0)
    wall = points[np.argmin(np.linalg.norm(points - free_point, axis=1))]
    away = (free_point - wall) / np.linalg.norm(free_point - wall)
    human = wall + 0.45 * away
    pose = np.array([*(human + 1.4 * np.array([away[1], -away[0]])), 0.3])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    along = np.array([away[1], -away[0]])
    for velocity, expected in ((-0.5 * away, True), (0.5 * along, False), (0.5 * away, False)):
        body = np.array([c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1]])  # robot frame
        assert shield.trips(human, pose, body) is expected
    # 2 cm outside the margin, walking along the wall: the estimate's lateral noise (0.06 m/s
    # towards it) takes the track into the margin but does not trip it; a person drifting in at
    # 0.2 m/s does, and so does one whose track reaches the wall, however slowly
    human = wall + (0.5 * sc.grid.resolution + sc.geometry.r_h + 0.05) * away
    assert sc.grid.wall_distance((human - 0.03 * away)[None])[0] < sc.geometry.r_h + sc.config.shield.margin
    inside = wall + (0.5 * sc.grid.resolution + sc.geometry.r_h + 0.01) * away
    for velocity, expected, at in ((0.4 * along - 0.06 * away, False, human), (0.4 * along - 0.2 * away, True, human),
                                   (0.4 * along - 0.04 * away, True, inside)):
        body = np.array([c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1]])
        assert shield.trips(at, pose, body) is expected


def test_a_plan_whose_rope_crosses_a_wall_is_cut_where_it_does():
    """Both bodies clear of the map, the rope through a wall between them: not a plan to keep."""
    sc = scene("doorway")
    g, N, grid = sc.geometry, sc.hp.N, sc.grid
    # wherever the wall point is: the route has its own test
    check = PlanCheck(grid, g, dataclasses.replace(sc.config.route, route_width=np.inf), sc.hp.T)
    found = None
    for w in grid.boundary_points[::7]:
        for a in np.linspace(0.0, np.pi, 8, endpoint=False):
            d = np.array([np.cos(a), np.sin(a)])
            human, xf = w - 0.7 * d, w + 0.55 * d
            xd = xf + g.d_cf * d
            if (grid.clearance(human) >= g.r_h + g.d_s
                    and grid.clearance(body_circles(xd, a, g)).min() >= g.r_d + g.d_s):
                found = human, xd, a
                break
        if found:
            break
    assert found is not None
    human, xd, yaw = found
    plan = standing_plan(N, sc.hp.T, human, xd, yaw)
    assert check.clear_seconds(plan, sc.path, 0.0) == 0.0
    away = human - 1.3 * (xd - human) / np.linalg.norm(xd - human)  # the robot on the person's side
    plan = standing_plan(N, sc.hp.T, human, away, yaw + np.pi)
    assert grid.clearance(body_circles(away, yaw + np.pi, g)).min() >= g.r_d + g.d_s
    assert check.clear_seconds(plan, sc.path, 0.0) == plan.horizon_s


def test_the_identification_manoeuvre_ends_before_a_narrow_place():
    """corridor is straight and 1.46 m wide (0.73 m of clearance on its centre line): the
    manoeuvre runs on; asked for 0.8 m, the same corridor ends it. Regression: on random_office
    seed 2015 a person walking the rope's line, not the path, through a door right at the start
    hit its jamb during the manoeuvre."""
    sc = scene("corridor")
    route, ip = sc.route(s_h=1.0), sc.config.identification
    for clearance_min, ends in ((ip.clearance_min, False), (0.8, True)):
        manoeuvre = IdentificationManoeuvre(dataclasses.replace(ip, clearance_min=clearance_min), route, sc.grid,
                                            sc.config.robot, 0.05, 0.0)
        assert manoeuvre.ends_ahead(route.s_h + 1.4, 0.3) is ends


def test_the_identification_manoeuvre_runs_in_a_one_metre_corridor():
    """The first 4 m of bend_1.0_1.5 are a straight 1.0 m corridor: the manoeuvre runs on there,
    and ends before the 0.9 m door of side_door_0.9_1.0 (its 1.0 m corridor turns through it)."""
    sc = scene("bend_1.0_1.5")
    route, ip = sc.route(s_h=0.0), sc.config.identification
    manoeuvre = IdentificationManoeuvre(ip, route, sc.grid, sc.config.robot, 0.05, 0.0)
    assert not manoeuvre.ends_ahead(route.s_h + 1.4, 0.3)
    sc = scene("side_door_0.9_1.0")
    route = sc.route(s_h=0.0)
    door = sc.path.project(sc.path.points[np.argmin(sc.grid.clearance(sc.path.points[:, :2])), :2])
    assert IdentificationManoeuvre(ip, route, sc.grid, sc.config.robot, 0.05, 0.0).ends_ahead(door - 1.5, 0.3)


def test_the_arrival_pull_needs_a_clear_straight_walk_to_the_goal():
    """Near the goal: pull while walking the rope's line reaches the goal before the rope gets
    short; not when the line misses it or the goal is far."""
    sc = scene("corridor")
    human = sc.path.point_at(3.0)
    ahead = sc.path.point_at(4.0) - human
    ahead /= np.linalg.norm(ahead)
    yaw = float(np.arctan2(ahead[1], ahead[0]))
    pose = np.array([*(human + (1.1 + sc.geometry.d_cf) * ahead), yaw])  # fixed point 1.1 m ahead
    assert sc.arrival(goal=human + 0.5 * ahead).line_clear(pose, human)
    assert not sc.arrival(goal=human + 0.5 * np.array([ahead[1], -ahead[0]])).line_clear(pose, human)  # off the line
    assert not sc.arrival(goal=human + 2.0 * ahead).line_clear(pose, human)  # beyond the arrival radius


def test_the_safe_stop_ends_at_its_target_or_its_timeout():
    """Plans resume once the robot is within reposition_tolerance of the pose the stop chose,
    or when it has tried for reposition_timeout."""
    sc = scene("doorway")
    stop, p = sc.safe_stop(sc.route(s_h=2.0)), sc.config.safe_stop
    stop.begin(0.0)
    human = sc.path.point_at(2.0)
    pose = np.array([*sc.path.point_at(3.3), 0.0])
    stop.reposition(0.05, pose, human, np.zeros(3))
    target = stop.target
    assert target is not None
    assert not stop.repositioned(0.1, target + np.array([0.5, 0.0, 0.0]))  # still repositioning
    assert stop.repositioned(0.1, target + np.array([0.05, 0.0, 0.1]))
    timeout = p.reposition_timeout if stop.way is None else 1e3  # (a route round the person adds its time)
    assert stop.repositioned(timeout, target + np.array([0.5, 0.0, 0.0]))


def test_a_plan_into_the_door_across_the_corridor_is_cut():
    """random_office 1000002's second draw leaves a room into a 1.3 m corridor with a door straight across:
    a plan parking the robot in that door, a rope length from the person and clear of the map,
    is cut at once (the person would then stand between the robot and the way on), unless the
    goal is near. Sight poses keep to the route too."""
    sc = drawn_office_scene(1000002, 1)
    g, N, route = sc.geometry, sc.hp.N, sc.config.route
    human, xd, yaw = np.array([8.9, 6.1]), np.array([8.9, 4.85]), -np.pi / 2
    assert sc.grid.clearance(human) >= g.r_h + g.d_s
    assert sc.grid.clearance(body_circles(xd, yaw, g)).min() >= g.r_d + g.d_s
    assert sc.path.distance_to(xd[None])[0] > route.route_width
    plan = standing_plan(N, sc.hp.T, human, xd, yaw, walking=True)
    check, s_h = PlanCheck(sc.grid, g, route, sc.hp.T), sc.path.project(human)
    assert check.clear_seconds(plan, sc.path, s_h) == 0.0
    pose = sc.sight().pose(human, s_h)
    assert pose is None or sc.path.distance_to(pose[None, :2])[0] <= route.route_width
    assert check.clear_seconds(plan, sc.path, sc.path.length - 1.0) == plan.horizon_s


def test_the_arrival_pose_by_a_wall_stands_the_robot_sideways():
    """random_office:3012 ends at a goal 0.4 m from a wall; its person stood 0.54 m short of
    it with the robot against the wall beyond until the time limit. The arrival pose puts the
    fixed point on their line towards the goal, the robot clear of the wall (not facing along
    the rope, which reaches into it), and from there the arrival pull may start."""
    sc = scene("random_office:3012")
    g, arrival = sc.geometry, sc.arrival()
    human = np.array([12.41, 9.16])
    pose = arrival.pose(human)
    assert pose is not None
    assert sc.grid.clearance(body_circles(pose[:2], pose[2], g)).min() >= g.r_d + 0.5 * g.d_s
    fixed = np.array(fixed_point(*pose, g.d_cf))
    e = (arrival.goal - human) / np.linalg.norm(arrival.goal - human)
    d = fixed - human
    assert abs(e[0] * d[1] - e[1] * d[0]) < 1e-9 and float(e @ d) > 0
    along = np.arctan2(e[1], e[0])
    facing = fixed + g.d_cf * np.array([np.cos(along), np.sin(along)])
    assert sc.grid.clearance(body_circles(facing, along, g)).min() < g.r_d + 0.5 * g.d_s
    assert arrival.line_clear(pose, human)
    assert arrival.pose(human + 2.0 * (human - arrival.goal)) is None  # beyond the arrival radius


class FakePlanner:
    """Stage 1 as Guidance calls it, returning ``result`` (or raising it) and noting the guesses."""

    warm = False

    def __init__(self, params, result) -> None:
        self.params, self.result, self.guesses = params, result, []

    def plan(self, *args, initial=None, **kwargs):
        self.guesses.append(initial)
        if isinstance(self.result, Exception):
            raise self.result
        return self.result

    def reset(self) -> None:
        pass


def guidance(sc, planner, route) -> Guidance:
    stats = dict.fromkeys(("plans", "plans_rejected", "planner_failures", "robot_failures", "solver_failures",
                           "planned_restarts"), 0)
    return Guidance(planner, sc.stage2(), sc.config.guidance, sc.grid, sc.geometry, route,
                    MapPoints(sc.grid, sc.geometry, sc.config.route), sc.sight(), True, stats, [])


def test_a_rejected_plan_seeds_the_next_cold_start_once():
    """Stage 1 sees only the map points near its own guess; a plan the full-map check rejects
    starts the next solve (its points then include the walls it came near), but a seeded
    plan rejected again goes back to the sight guess, so no reject feeds on itself.
    Regressions: random_office 1000002's (its second draw's) restart was rejected call after call from the same
    sight guess, 5 mm too near a wall it had not seen (the person stood 140 s); seeding from
    seeded rejects kept random_office 3003 on plans that left the route."""
    sc = drawn_office_scene(1000002, 1)
    N, ip = sc.hp.N, sc.config.identification
    human, xd, yaw = np.array([8.9, 6.1]), np.array([8.9, 4.85]), -np.pi / 2  # off the route: rejected
    pose = np.array([*xd, yaw])
    phi = np.full(N + 1, -np.pi / 2)
    rejected = standing_plan(N, sc.hp.T, human, xd, yaw, walking=True)
    rejected.__dict__.update(
        success=True, status="Solve_Succeeded", solve_time_s=0.0, l=np.linspace(1.1, 1.3, N + 1),
        F=np.linspace(8.0, 22.0, N + 1)[:, None] * np.stack([np.cos(phi), np.sin(phi)], 1),
        e_F=np.stack([np.cos(phi), np.sin(phi)], 1))
    planner = FakePlanner(sc.hp, rejected)
    g = guidance(sc, planner, sc.route(s_h=sc.path.project(human)))
    for _ in range(3):
        assert g.replan(0.0, pose, human, 8.0, 1, 0.0, ip.alpha, ip.beta) is None
    assert g.stats["plans_rejected"] == 3 and g.stats["planner_failures"] == 3
    sight = g.sight_guess(human, pose, 8.0, 1, ip.alpha, ip.beta)
    np.testing.assert_allclose(planner.guesses[0], sight)

    def shifted(a):  # k = 1..N of the next call
        return np.r_[a[2:], a[-1:]]

    np.testing.assert_allclose(planner.guesses[1][:, 0], shifted(np.linalg.norm(rejected.F, axis=1)))
    np.testing.assert_allclose(planner.guesses[1][:, 2], shifted(rejected.l))
    np.testing.assert_allclose(planner.guesses[2], sight)


@pytest.mark.parametrize("error", [PlanFailed("the human is at the robot's fixed point"), ValueError("a bug")],
                         ids=["plan_failed", "other"])
def test_only_plan_failed_counts_as_a_failed_plan(error):
    """A PlanFailed from stage 1 is a failed plan (counted, the safe stop after
    max_planner_failures in a row); any other exception is a bug and propagates."""
    sc = scene("corridor")
    g = guidance(sc, FakePlanner(sc.hp, error), sc.route())
    human = sc.path.point_at(0.5)
    pose = np.array([*sc.path.point_at(2.0), 0.0])
    ip = sc.config.identification
    if isinstance(error, PlanFailed):
        for k in range(sc.config.guidance.max_planner_failures):
            assert not g.failed_out
            assert g.replan(0.0, pose, human, 8.0, 1, 0.0, ip.alpha, ip.beta) is None
        assert g.failed_out and g.stats["planner_failures"] == g.stats["solver_failures"] == k + 1
    else:
        with pytest.raises(ValueError, match="a bug"):
            g.replan(0.0, pose, human, 8.0, 1, 0.0, ip.alpha, ip.beta)


def test_the_reposition_pose_follows_a_person_who_walked_on():
    """A safe stop's pose is chosen for where the person is; they still walk a reaction time
    and a step after the force drops, so once they are retarget_distance from there it is
    chosen anew (random_office 3009 leaned against the way on until the time limit)."""
    sc = scene("doorway")
    route = sc.route(s_h=2.0)
    stop = sc.safe_stop(route)
    stop.begin(0.0)
    human = sc.path.point_at(2.0)
    pose = np.array([*sc.path.point_at(3.3), 0.0])
    stop.reposition(1.0, pose, human, np.zeros(3))
    first = stop.target.copy()
    stop.reposition(2.0, pose, human + np.array([0.1, 0.0]), np.zeros(3))
    np.testing.assert_array_equal(stop.target, first)  # a sway is not a move
    assert stop.t0 == 0.0
    moved = sc.path.point_at(2.8)
    route.follow(moved)
    stop.reposition(3.0, pose, moved, np.zeros(3))
    np.testing.assert_allclose(stop.target, stop.sight.pose(moved, route.s_h))
    assert not np.allclose(stop.target, first) and stop.t0 == 3.0


def test_the_robot_holds_where_no_route_passes_the_person():
    """The person stands in the only door and the reposition pose is beyond it: the robot holds
    instead of sliding round its ring towards them (random_office 3008: stage 2's relaxed rows
    gave way a little each solve and the robot backed into the person standing in the door)."""
    sc = scene("doorway")
    stop = sc.safe_stop(sc.route())
    stop.begin(0.0)
    m = float(sc.path.point_at(0.0)[0]) - 1.0  # the canvas margin: the person starts at m + 1
    human = np.array([m + 5.1, m + 2.5])
    pose, target = np.array([m + 4.2, m + 2.5, 0.0]), np.array([m + 6.2, m + 2.5, 0.0])
    ref = stop.reference(pose, human, target)
    assert stop.way is None  # no route round them
    np.testing.assert_array_equal(ref, np.tile(pose, (sc.config.robot.M + 1, 1)))
    aside = np.array([m + 4.2, m + 1.0, 0.0])  # a line that passes them by: straight on
    assert np.linalg.norm(stop.reference(pose, human, aside)[-1, :2] - pose[:2]) > 0.1


def test_the_repositioning_fixed_point_leaves_the_person_no_faster_than_the_reel_pays_out():
    """In a planned stop, walking straight away from the standing person, the reference slows
    to reposition_radial_speed; walking round them it keeps the reposition speed, and so does a
    safe stop."""
    sc = scene("corridor")
    stop = sc.safe_stop(sc.route())
    p, T, d_cf = sc.config.safe_stop, sc.config.robot.T, sc.geometry.d_cf
    human = sc.path.point_at(1.0)  # the corridor runs along x
    pose = np.array([*sc.path.point_at(2.0), 0.0])
    away = pose + np.array([1.0, 0.0, 0.0])
    stop.begin(0.0)
    safe = stop.reference(pose, human, away)
    assert np.linalg.norm(safe[1, :2] - pose[:2]) / T == pytest.approx(p.reposition_speed)
    stop.begin(0.0, away)
    ref = stop.reference(pose, human, away)
    fixed = ref[:, :2] - d_cf * np.column_stack([np.cos(ref[:, 2]), np.sin(ref[:, 2])])
    rate = np.diff(np.linalg.norm(fixed - human, axis=1)) / T
    assert p.reposition_radial_speed < p.reposition_speed
    assert rate.max() == pytest.approx(p.reposition_radial_speed, rel=1e-6)
    across = stop.reference(pose, human, pose + np.array([0.0, 0.3, 0.0]))  # nearly round them
    assert np.linalg.norm(across[1, :2] - pose[:2]) / T > p.reposition_radial_speed


def test_the_sight_pose_never_turns_the_robot_from_the_way_on():
    """A person in a door mouth with the path turning beyond: the reposition pose faces the robot
    along the way on, not back (random_office 1000008 stood 130 s at the clearest such pose)."""
    sc = scene("random_office", seed=1000008)
    sight, g = sc.sight(), sc.geometry
    human, s_h = np.array([5.047, 6.909]), 3.275  # the estimate when that pose was chosen
    aim, s = sight.aim(human, s_h, min(g.r_h + 0.5 * g.d_s, float(sc.grid.clearance(human)) - 0.01))
    phi = float(np.arctan2(*(aim - human)[::-1]))
    lean = sight.lean(phi, s)
    assert lean > 0.3  # the way on turns left of the pull
    pose = sight.pose(human, s_h)
    # the clearest pose there turned the robot 60 degrees right; with none turned left clear,
    # there is no sight pose (the safe stop takes the path a rope length ahead)
    assert pose is None or float(np.angle(np.exp(1j * (pose[2] - phi)))) * lean >= 0.0
