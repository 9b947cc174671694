"""The batched world's dynamics: a control step is its physics substeps, the envs of a batch are
independent, the planar base tracks its command through a capped drive, and a batch of people is
so many people alone."""

import numpy as np
import pytest

from guide_env.config import load_env_config
from guide_env.human import HumanBatch, HumanParams
from guide_env.world import World

FIELDS = ("base", "human", "human_velocity", "string_length", "reel_speed", "integral", "tension", "measured",
          "distance", "tick")


def _assert_states_equal(a: World, b: World, ia=slice(None), ib=slice(None)) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a.state, name)[ia], getattr(b.state, name)[ib], err_msg=name)


def _drive(k: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Control step k's commands (n, 4) and hand velocities (n, 2): the bases drive and turn, the
    hands walk away and back, so the ropes go slack and taut and the reel works."""
    i = np.arange(n)
    command = np.stack([0.4 + 0.2 * np.sin(k / 15 + i), 0.1 * np.cos(k / 9 + i), 0.4 * np.sin(k / 20 + 2 * i),
                        15.0 + 15.0 * (k > 60) + 3.0 * i], axis=1)
    hand = np.stack([0.4 + 0.5 * np.sin(k / 7 + i), 0.2 * np.cos(k / 11 + i)], axis=1)
    return command, hand


def _start(world: World) -> None:
    n = world.n
    poses = np.stack([np.arange(n) * 3.0, np.arange(n) * -1.0, 0.4 * np.arange(n)], axis=1)
    world.reset(np.arange(n), poses, poses[:, :2] - 1.5 * np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=1))


@pytest.mark.parametrize("traction", ["fcd", "elastic", "inelastic"])
def test_a_control_step_is_its_physics_substeps_one_at_a_time(traction):
    """A World at the env's rates (12 substeps a step, the reel loop every 3rd) against one at
    physics = control rate stepped 12 times, both given the same commands, hand velocities and
    load-cell normals (the 12-substep world takes its 4 a step in loop-tick order): every state
    array equal, step for step."""
    coarse = World(load_env_config(traction=traction), 2)
    fine = World(load_env_config(traction=traction, rates={"physics_hz": 240.0, "control_hz": 240.0}), 2)
    assert (coarse.substeps, coarse.loop_every, coarse.loop_reads_per_step) == (12, 3, 4)
    assert (fine.substeps, fine.loop_every, fine.loop_reads_per_step) == (1, 3, 1)
    _start(coarse)
    _start(fine)
    rng = np.random.default_rng(0)
    tensions, lengths = [], []
    for k in range(150):
        command, hand = _drive(k, 2)
        z = rng.standard_normal((2, 4))
        coarse.command[:], coarse.state.human_velocity[:] = command, hand
        fine.command[:], fine.state.human_velocity[:] = command, hand
        coarse.step(z)
        for j in range(12):
            fine.step(z[:, j // 3:j // 3 + 1] if j % 3 == 0 else np.full((2, 1), np.nan))  # off-tick: unread
        _assert_states_equal(coarse, fine)
        tensions.append(coarse.state.tension.copy())
        lengths.append(coarse.state.string_length.copy())
    tensions, lengths = np.array(tensions), np.array(lengths)
    assert (tensions == 0).any() and (tensions > 5).any()  # slack and taut
    assert np.ptp(lengths) > 0.05 if traction == "fcd" else np.ptp(lengths) == 0.0


def test_the_envs_of_a_world_are_independent():
    """Three envs in one World are three Worlds of one given the same inputs; resetting one env
    mid-run leaves the others as they were and starts it as a fresh World."""
    cfg = load_env_config()
    batch = World(cfg, 3)
    singles = [World(cfg, 1) for _ in range(3)]
    _start(batch)
    for i, w in enumerate(singles):
        w.reset(np.arange(1), batch.state.base[i:i + 1, :3].copy(), batch.state.human[i:i + 1].copy())
    rng = np.random.default_rng(1)
    for k in range(120):
        if k == 60:  # env 1 starts over somewhere else
            pose, hand = np.array([[5.0, 5.0, -1.0]]), np.array([[4.0, 6.0]])
            batch.reset(np.array([1]), pose, hand)
            singles[1] = World(cfg, 1)
            singles[1].reset(np.arange(1), pose, hand)
        command, hand_v = _drive(k, 3)
        z = rng.standard_normal((3, batch.loop_reads_per_step))
        batch.command[:], batch.state.human_velocity[:] = command, hand_v
        batch.step(z)
        for i, w in enumerate(singles):
            w.command[:], w.state.human_velocity[:] = command[i:i + 1], hand_v[i:i + 1]
            w.step(z[i:i + 1])
            _assert_states_equal(batch, w, slice(i, i + 1), slice(None))


# ------------------------------------------------------------ the planar base
def _free_world(**rates) -> World:
    """One base free of the rope (a string of 100 m never pulls), at rest at the origin."""
    world = World(load_env_config(traction="elastic", rope={"string_length": 100.0}, **rates), 1)
    world.reset(np.arange(1), np.zeros((1, 3)), np.array([[-1.0, 0.0]]))
    return world


def test_the_base_settles_at_its_commanded_body_velocity():
    """Free of the rope, a constant (vx, vy, yaw_rate) command: after 4 s the base turns at the
    commanded rate and moves at the commanded velocity in its own frame (the drive tracks a
    rotating target with a lag of mass / drive_gain, 0.024 s: under 1 cm/s here)."""
    world = _free_world()
    world.command[0, :3] = [0.6, 0.2, 0.5]
    for _ in range(4 * 20):
        world.step(np.zeros((1, world.loop_reads_per_step)))
    *_, yaw, vx, vy, w = world.state.base[0]
    assert w == pytest.approx(0.5, abs=1e-9)
    c, s = np.cos(yaw), np.sin(yaw)
    body = np.array([c * vx + s * vy, -s * vx + c * vy])
    np.testing.assert_allclose(body, [0.6, 0.2], atol=0.01)
    # and a straight command is tracked exactly, with no drift sideways or in yaw
    world = _free_world()
    world.command[0, :3] = [0.5, 0.0, 0.0]
    for _ in range(2 * 20):
        world.step(np.zeros((1, world.loop_reads_per_step)))
    np.testing.assert_allclose(world.state.base[0, 3:], [0.5, 0.0, 0.0], atol=1e-9)
    assert world.state.base[0, 1] == 0.0 and world.state.base[0, 2] == 0.0


def test_the_drive_force_and_torque_are_capped():
    """From rest, one substep: a (0.5, 0.5) m/s command asks 1000 x 0.71 N, the drive gives
    drive_force_max (125 N) along it, the cap on the force's norm; a 1 rad/s yaw command asks
    60 N m and gets yaw_torque_max (40 N m). Half a m/s of forward command is within the cap once
    the speed is within 0.125 m/s of it."""
    world = _free_world(rates={"physics_hz": 240.0, "control_hz": 240.0})
    r, dt = world.cfg.robot, world.physics_dt
    world.command[0, :3] = [0.5, 0.5, 1.0]
    world.step(np.zeros((1, 1)))
    vx, vy, w = world.state.base[0, 3:]
    assert (vx, vy) == pytest.approx((dt * r.drive_force_max / r.mass / np.sqrt(2),) * 2, rel=1e-12)
    assert w == pytest.approx(dt * r.yaw_torque_max / r.yaw_inertia, rel=1e-12)
    world = _free_world(rates={"physics_hz": 240.0, "control_hz": 240.0})
    world.state.base[0, 3] = 0.4  # 0.1 m/s short of 0.5: 100 N, under the cap
    world.command[0, :3] = [0.5, 0.0, 0.0]
    world.step(np.zeros((1, 1)))
    assert world.state.base[0, 3] == pytest.approx(0.4 + dt * r.drive_gain * 0.1 / r.mass, rel=1e-12)


def test_a_50N_pull_at_half_a_metre_a_second_costs_a_tenth_of_the_speed():
    """At the env's rates, the base commanded to 0.5 m/s leads a hand that walks behind it at
    0.45 m/s: the chain settles where the drive's force, drive_gain x the 0.05 m/s shortfall,
    balances the rope: 50 N, the robot module's "a 50 N pull at 0.5 m/s costs about 10% of the
    speed". The chain is slow to settle (drive_gain / K = 5 s), so it gets 30 s. Past the drive cap
    (125 N) a pull drags the base back."""
    world = World(load_env_config(traction="elastic"), 1)
    world.reset(np.arange(1), np.zeros((1, 3)), np.array([[-0.35 - 1.2, 0.0]]))
    world.command[0, :3] = [0.5, 0.0, 0.0]
    world.state.human_velocity[:] = [[0.45, 0.0]]
    for _ in range(30 * 20):
        tension = world.step(np.zeros((1, world.loop_reads_per_step)))[0]
    assert world.state.base[0, 3] == pytest.approx(0.45, abs=1e-3)
    assert tension == pytest.approx(50.0, abs=0.5)
    # a hand standing still 1.1 + 155 / 200 m behind: 155 N, 30 N past the cap
    world = World(load_env_config(traction="elastic", rates={"physics_hz": 240.0, "control_hz": 240.0}), 1)
    world.reset(np.arange(1), np.zeros((1, 3)), np.array([[-0.35 - 1.1 - 155.0 / 200.0, 0.0]]))
    world.command[0, :3] = [0.5, 0.0, 0.0]
    world.step(np.zeros((1, 1)))
    r = world.cfg.robot
    assert world.state.base[0, 3] == pytest.approx(world.physics_dt * (r.drive_force_max - 155.0) / r.mass, rel=1e-9)


# ------------------------------------------------------------ the batched person
def test_a_batch_of_people_is_so_many_people_alone():
    """Six sampled people under varying pulls and rope directions, each env's noise its own: the
    batch's velocities, states, felt forces and sway equal six batches of one, exactly; a person
    reset mid-run starts afresh while the others go on."""
    cfg = load_env_config().human
    people = [HumanParams.sample(cfg, np.random.default_rng(k)) for k in range(6)]
    phases = np.random.default_rng(6).uniform(0, 2 * np.pi, 6)
    batch = HumanBatch(cfg, 0.05, 6)
    batch.reset(np.arange(6), people, phases)
    singles = [HumanBatch(cfg, 0.05, 1) for _ in people]
    for i, h in enumerate(singles):
        h.reset(np.arange(1), [people[i]], phases[i:i + 1])
    rng, q_before, changes = np.random.default_rng(1), batch.q.copy(), 0
    newcomer = HumanParams.sample(cfg, np.random.default_rng(99))
    for k in range(400):
        if k == 200:
            batch.reset(np.array([3]), [newcomer], np.array([1.0]))
            singles[3] = HumanBatch(cfg, 0.05, 1)
            singles[3].reset(np.arange(1), [newcomer], np.array([1.0]))
        tension = 10 + 15 * np.sin(k / 17 + np.arange(6))
        rope_dir = np.stack([np.cos(k / 50 + np.arange(6)), np.sin(k / 50 + np.arange(6))], axis=1)
        z, u = rng.standard_normal(6), rng.random(6)
        v = batch.step(tension, rope_dir, z, u)
        for i, h in enumerate(singles):
            np.testing.assert_array_equal(v[i:i + 1], h.step(tension[i:i + 1], rope_dir[i:i + 1], z[i:i + 1], u[i:i + 1]))
            for name in ("q", "felt", "sway_offset", "walk_velocity"):
                np.testing.assert_array_equal(getattr(batch, name)[i:i + 1], getattr(h, name), err_msg=name)
        changes += int(np.sum(batch.q != q_before))
        q_before = batch.q.copy()
    assert changes > 20  # the pulls made them stop and go
