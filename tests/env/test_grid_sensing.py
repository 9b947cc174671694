"""Grid LiDAR and contacts (guide_env/grid_sensing.py) against PyBullet on the same walls."""

import math

import gymnasium as gym
import numpy as np
import pybullet as pb
import pytest

import guide_env  # noqa: F401
from guide_env.config import load_env_config
from guide_env.geometry import body_circles
from guide_env.grid_sensing import (
    GridWorlds,
    disc_wall_contact,
    human_wall_contact,
    lidar_ranges,
    robot_human_contact,
    robot_wall_contact,
    segments_blocked,
)
from guide_env.scenarios import load_scenario
from guide_env.sensors import Lidar
from guide_env.walls import build_walls

NAMES = ("corridor", "paper_route", "bend_1.2_1.0", "side_door_0.9_1.0", "random_office")
CFG = load_env_config(sensors={"lidar_sigma": 0.0})
ANGLES = np.linspace(-math.pi, math.pi, CFG.sensors.lidar_beams, endpoint=False)
MAX_RANGE = CFG.sensors.lidar_range


@pytest.fixture(scope="module")
def scenes():
    """The scenarios, their stacked worlds, and a PyBullet client with each one's walls."""
    scenarios = [load_scenario(n, seed=11) for n in NAMES]
    clients = []
    for sc in scenarios:
        c = pb.connect(pb.DIRECT)
        build_walls(c, sc.grid)
        clients.append(c)
    yield scenarios, GridWorlds.from_grids([sc.grid for sc in scenarios]), clients
    for c in clients:
        pb.disconnect(c)


def _free_poses(grid, n, rng):
    """Uniform in free space, so rays also start inside and behind walls."""
    iy, ix = np.nonzero(grid.free)
    pick = rng.integers(len(ix), size=n)
    xy = grid.cell_centers(ix[pick], iy[pick]) + rng.uniform(-0.5, 0.5, (n, 2)) * grid.resolution
    return np.column_stack([xy, rng.uniform(-math.pi, math.pi, n)])


def _bullet_ranges(client, poses):
    """The env's own ``Lidar.scan`` with zero noise: one rayTestBatch per pose."""
    lidar = Lidar(client, CFG.sensors)
    return np.array([lidar.scan(x, y, yaw) for x, y, yaw in poses])


# --- (a) LiDAR agreement ---------------------------------------------------------------------


def test_lidar_matches_pybullet_on_mixed_maps(scenes):
    scenarios, worlds, clients = scenes
    rng = np.random.default_rng(0)
    per_map = [_free_poses(sc.grid, 300, rng) for sc in scenarios]
    for poses in per_map:  # axis-aligned headings: some beams have a direction component of exactly 0
        poses[:50, 2] = rng.choice([0.0, math.pi / 2, -math.pi / 2, math.pi], 50)
    # one call for every env, each on its own map
    poses = np.concatenate(per_map)
    index = np.repeat(np.arange(len(scenarios)), 300)
    grid = lidar_ranges(worlds, index, poses, ANGLES, MAX_RANGE)
    assert grid.shape == (len(poses), len(ANGLES))
    assert grid.min() >= 0.4 and grid.max() <= MAX_RANGE
    for k, sc in enumerate(scenarios):
        err = np.abs(grid[index == k] - _bullet_ranges(clients[k], per_map[k]))
        # misses: rays grazing a box corner within Bullet's triangle edge tolerance
        assert (err <= 0.03).mean() >= 0.99, (sc.name, (err <= 0.03).mean(), err.max())
        assert np.median(err) < 1e-9, sc.name


def test_lidar_from_outside_the_map(scenes):
    scenarios, worlds, clients = scenes
    grid = scenarios[0].grid
    x0, x1, y0, y1 = grid.extent
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(x0 - 3, x1 + 3, 200), rng.uniform(y0 - 3, y1 + 3, 200),
                             rng.uniform(-math.pi, math.pi, 200)])
    err = np.abs(lidar_ranges(worlds, 0, poses, ANGLES, MAX_RANGE) - _bullet_ranges(clients[0], poses))
    assert (err <= 0.03).mean() >= 0.99 and np.median(err) < 1e-9


def test_lidar_sees_the_human_capsule_as_bullet_does(scenes):
    scenarios, worlds, clients = scenes
    k, c = 1, clients[1]
    h = CFG.human
    shape = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=h.radius, height=h.height - 2 * h.radius, physicsClientId=c)
    body = pb.createMultiBody(h.mass, shape, -1, [0, 0, h.height / 2], physicsClientId=c)
    rng = np.random.default_rng(2)
    poses = _free_poses(scenarios[k].grid, 200, rng)
    # within 1.2 m: many beams start inside the capsule, heading towards or away from its axis
    humans = poses[:, :2] + rng.uniform(-1.2, 1.2, (200, 2))
    ref = []
    for pose, xy in zip(poses, humans):
        pb.resetBasePositionAndOrientation(body, [*xy, h.height / 2], [0, 0, 0, 1], physicsClientId=c)
        ref.append(_bullet_ranges(c, pose[None])[0])
    pb.removeBody(body, physicsClientId=c)
    grid = lidar_ranges(worlds, k, poses, ANGLES, MAX_RANGE, human_xy=humans, human_radius=h.radius)
    err = np.abs(grid - np.array(ref))
    assert (err <= 0.03).mean() >= 0.99 and np.median(err) < 1e-3
    inside = np.linalg.norm(poses[:, None, :2] + 0.4 * np.stack([np.cos(ANGLES + poses[:, 2:]), np.sin(ANGLES + poses[:, 2:])], 2)
                            - humans[:, None], axis=2) < h.radius
    assert inside.sum() > 50 and (err[inside] <= 0.03).mean() >= 0.99


def test_env_lidar_equals_grid_with_the_person():
    env = gym.make("GuideDog-v0", scenario="corridor", sensors={"lidar_sigma": 0.0})
    u = env.unwrapped
    env.reset(seed=0)
    worlds = GridWorlds.from_grids([u.scenario.grid])
    rng = np.random.default_rng(0)
    errs = []
    for k in range(60):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        if terminated or truncated:
            env.reset(seed=k + 1)
        pose = u.robot.pose()
        grid = lidar_ranges(worlds, 0, np.array([pose]), u.lidar.angles, MAX_RANGE,
                            human_xy=u.human_xy[None], human_radius=u.cfg.human.radius)
        errs.append(np.abs(grid[0] - u.lidar.scan(*pose)))
    env.close()
    # the robot's own chassis and legs are never hit; the person is
    assert (np.concatenate(errs) <= 0.03).mean() >= 0.99


# --- (b) contacts ----------------------------------------------------------------------------


def _bullet_capsule_distance(client, xy):
    h = CFG.human
    shape = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=h.radius, height=h.height - 2 * h.radius, physicsClientId=client)
    body = pb.createMultiBody(0.0, shape, -1, [*xy, h.height / 2], physicsClientId=client)
    pb.performCollisionDetection(physicsClientId=client)
    walls = [pb.getBodyUniqueId(i, physicsClientId=client) for i in range(pb.getNumBodies(physicsClientId=client))]
    d = min((cp[8] for w in walls if w != body for cp in pb.getClosestPoints(body, w, 0.1, physicsClientId=client)), default=0.1)
    pb.removeBody(body, physicsClientId=client)
    return d


@pytest.mark.parametrize("gap, touches", [(-0.01, True), (0.01, False)])
def test_discs_one_centimetre_from_a_wall_and_a_corner(scenes, gap, touches):
    scenarios, worlds, clients = scenes
    r = CFG.human.radius
    # corridor: its south wall's face is y = 1.0; paper_route: the lobby door's south jamb has its
    # corner at (5.0, 2.45), nearest to points up and to the left of it
    cases = [(0, (4.0, 1.0 + r + gap)), (1, (5.0 - (r + gap) / math.sqrt(2), 2.45 + (r + gap) / math.sqrt(2)))]
    for k, xy in cases:
        got = human_wall_contact(worlds, k, np.array([xy]), r)
        assert got.tolist() == [touches], (scenarios[k].name, xy)
        assert (_bullet_capsule_distance(clients[k], xy) <= 0.0) == touches
    robot = CFG.robot
    poses = np.array([[4.0, 1.0 + robot.body_circle_radius + gap, 0.0],
                      [15.0 - robot.body_circle_offset - robot.body_circle_radius - gap, 1.75, 0.0]])
    assert robot_wall_contact(worlds, 0, poses, robot).tolist() == [touches, touches]


def test_disc_contact_is_distance_to_the_wall_boxes(scenes):
    scenarios, worlds, _ = scenes
    rng = np.random.default_rng(3)
    for k, sc in enumerate(scenarios):
        g = sc.grid
        centres = _free_poses(g, 500, rng)[:, :2]
        # exact distance to the boundary cells' squares, by brute force
        d = np.maximum(np.abs(centres[:, None] - g.boundary_points[None]) - g.resolution / 2, 0.0)
        dist = np.sqrt((d ** 2).sum(axis=2)).min(axis=1)
        for r in (0.0, 0.2, 0.3, 0.75):
            got = disc_wall_contact(worlds, k, centres[:, None], r)[:, 0]
            clear = np.abs(dist - r) > 1e-9
            assert (got == (dist <= r))[clear].all(), (sc.name, r)


def test_robot_human_contact_at_the_sum_of_radii():
    robot, r = CFG.robot, CFG.human.radius
    off, touch = robot.body_circle_offset, robot.body_circle_radius + r
    poses = np.zeros((4, 3))
    humans = np.array([[off + touch - 0.01, 0.0], [off + touch + 0.01, 0.0], [-off, -touch + 0.01], [-off, -touch - 0.01]])
    assert robot_human_contact(poses, humans, robot, r).tolist() == [True, False, True, False]
    # GuideEnv._check_contacts' rule, pose by pose
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-1, 1, (500, 2)), rng.uniform(-math.pi, math.pi, 500)])
    humans = rng.uniform(-1, 1, (500, 2))
    expected = [np.linalg.norm(body_circles(*p, off) - h, axis=1).min() < touch for p, h in zip(poses, humans)]
    assert robot_human_contact(poses, humans, robot, r).tolist() == expected


def test_rope_grazing_a_corner(scenes):
    scenarios, worlds, _ = scenes
    g = scenarios[1].grid  # the lobby door's south jamb: x in [5.0, 5.2], corner at y = 2.45
    # through the jamb 1 cm below its top, 1 cm above it, cutting the corner by 1 cm, through it
    anchor = np.array([[4.6, 2.44], [4.6, 2.46], [4.8, 2.28], [4.6, 2.05]])
    hand = np.array([[5.6, 2.44], [5.6, 2.46], [5.2, 2.60], [5.4, 2.85]])
    expected = [True, False, True, False]
    assert [not g.segment_is_free(a, b) for a, b in zip(anchor, hand)] == expected
    assert segments_blocked(worlds, 1, anchor, hand).tolist() == expected


def test_rope_follows_segment_is_free(scenes):
    scenarios, worlds, _ = scenes
    rng = np.random.default_rng(4)
    for k, sc in enumerate(scenarios):
        a = _free_poses(sc.grid, 400, rng)[:, :2]
        b = a + rng.uniform(-2.0, 2.0, (400, 2))
        b[:50, 1] = a[:50, 1]  # axis-aligned ropes, some along cell edges
        expected = [not sc.grid.segment_is_free(p, q) for p, q in zip(a, b)]
        assert segments_blocked(worlds, k, a, b).tolist() == expected, sc.name


# --- (c) argument checks ---------------------------------------------------------------------


def test_bad_shapes_name_the_argument(scenes):
    _, worlds, _ = scenes
    poses, xy = np.zeros((4, 3)), np.zeros((4, 2))
    robot = CFG.robot
    cases = [
        ("poses", lambda: lidar_ranges(worlds, 0, np.zeros((4, 2)), ANGLES, 8.0)),
        ("angles", lambda: lidar_ranges(worlds, 0, poses, np.zeros((2, 3)), 8.0)),
        ("map_index", lambda: lidar_ranges(worlds, np.zeros(3, int), poses, ANGLES, 8.0)),
        ("map_index", lambda: lidar_ranges(worlds, np.zeros(4), poses, ANGLES, 8.0)),
        ("map_index", lambda: lidar_ranges(worlds, len(worlds), poses, ANGLES, 8.0)),
        ("max_range", lambda: lidar_ranges(worlds, 0, poses, ANGLES, 0.3)),
        ("human_xy", lambda: lidar_ranges(worlds, 0, poses, ANGLES, 8.0, human_xy=np.zeros((3, 2)), human_radius=0.3)),
        ("human_radius", lambda: lidar_ranges(worlds, 0, poses, ANGLES, 8.0, human_xy=xy)),
        ("centres", lambda: disc_wall_contact(worlds, 0, xy, 0.3)),
        ("radius", lambda: disc_wall_contact(worlds, 0, xy[:, None], -1.0)),
        ("poses", lambda: robot_wall_contact(worlds, 0, xy, robot)),
        ("human_xy", lambda: human_wall_contact(worlds, 0, poses, 0.3)),
        ("human_xy", lambda: robot_human_contact(poses, xy[:3], robot, 0.3)),
        ("start", lambda: segments_blocked(worlds, 0, poses, xy)),
        ("end", lambda: segments_blocked(worlds, 0, xy, xy[:2])),
        ("grids", lambda: GridWorlds.from_grids([])),
    ]
    for name, call in cases:
        with pytest.raises(ValueError, match=name):
            call()
