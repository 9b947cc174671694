"""Scenarios: a map, the human's start and goal, and optionally the robot's start.

A scenario file is YAML: ``map`` (path of a map_server YAML, relative to the scenario file),
``human_start: [x, y, heading]``, ``robot_start: [x, y, yaw]`` (optional), ``goal: [x, y]``.
Built-ins live in ``configs/scenarios/``; ``random_office`` (or ``random_office:SEED``) is
drawn by :func:`random_office`. Regenerate the built-in maps with
``python -m guide_env.scenarios --write-builtins``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from guide_env.canvas import Canvas
from guide_env.config import CONFIG_DIR, RobotConfig, load_env_config
from guide_env.fileio import atomic_write_text
from guide_env.geometry import body_circles
from guide_env.loader import ConfigError, read_yaml
from guide_env.maps import MapError, OccupancyGrid, load_map, save_map

SCENARIO_DIR = CONFIG_DIR / "scenarios"
BUILTINS = ("corridor", "l_turn", "doorway", "paper_route")


@dataclass(frozen=True, eq=False)
class Scenario:
    name: str
    grid: OccupancyGrid
    human_start: tuple[float, float, float]
    goal: tuple[float, float]
    robot_start: tuple[float, float, float] | None = None


def scenario_problem(name_or_path: str) -> str | None:
    """What is wrong with a scenario name (see :func:`load_scenario`), or None; reads no map."""
    if name_or_path in BUILTINS or name_or_path == "random_office":
        return None
    head, colon, seed = name_or_path.partition(":")
    if head == "random_office" and colon:
        try:
            int(seed)
        except ValueError:
            return "the random_office seed must be an integer (random_office:SEED)"
        return None
    from guide_env.narrow import narrow_problem  # it imports this module

    narrow = narrow_problem(name_or_path)
    if narrow is not None and narrow:
        return narrow
    if narrow is None or Path(name_or_path).is_file():
        return None
    return (f"unknown scenario (built-ins: {', '.join(BUILTINS)}, random_office[:SEED], the narrow suite "
            "(bend_IN_OUT, side_door_DOOR_CORRIDOR, u_turn, pillar_GAP, paper_route_v2: guide_env/narrow.py); "
            "else the path of a scenario YAML)")


def load_scenario(name_or_path: str, seed: int | None = None, robot: RobotConfig | None = None,
                  human_radius: float | None = None) -> Scenario:
    """A built-in name, ``random_office[:SEED]``, or the path of a scenario YAML.

    ``random_office`` is seed ``seed`` (0 if None); ``random_office:SEED`` is SEED, whatever
    ``seed``. ``robot`` and ``human_radius`` (default: configs/env.yaml's) check the starts.
    """
    problem = scenario_problem(name_or_path)
    if problem:
        raise MapError(f"scenario {name_or_path!r}: {problem}")
    if name_or_path == "random_office" or name_or_path.startswith("random_office:"):
        _, _, fixed = name_or_path.partition(":")
        return random_office(int(fixed) if fixed else 0 if seed is None else seed)
    from guide_env.narrow import narrow_problem, narrow_scenario

    if narrow_problem(name_or_path) is None:
        return check_scenario(narrow_scenario(name_or_path), human_radius, robot)
    path = SCENARIO_DIR / f"{name_or_path}.yaml" if name_or_path in BUILTINS else Path(name_or_path)
    try:
        data = read_yaml(path, what="scenario file")
    except ConfigError as e:
        raise MapError(str(e)) from None
    allowed = {"map", "human_start", "robot_start", "goal", "name"}
    unknown = set(data) - allowed
    if unknown:
        raise MapError(f"scenario {path}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    missing = {"map", "human_start", "goal"} - set(data)
    if missing:
        raise MapError(f"scenario {path} lacks required keys {sorted(missing)}")
    grid = load_map(path.parent / str(data["map"]))
    robot_start = data.get("robot_start")
    return check_scenario(
        Scenario(
            name=str(data.get("name", path.stem)),
            grid=grid,
            human_start=_vector(data["human_start"], 3, "human_start", path),
            goal=_vector(data["goal"], 2, "goal", path),
            robot_start=None if robot_start is None else _vector(robot_start, 3, "robot_start", path),
        ),
        human_radius,
        robot,
    )


def _vector(value: object, n: int, key: str, path: Path) -> tuple[float, ...]:
    if not (isinstance(value, list) and len(value) == n and all(isinstance(v, (int, float)) for v in value)):
        raise MapError(f"scenario {path}: {key} must be a list of {n} numbers, got {value!r}")
    return tuple(float(v) for v in value)


def check_scenario(sc: Scenario, human_radius: float | None = None, robot: RobotConfig | None = None) -> Scenario:
    """Reject starts inside obstacles or closer to a wall than the body (the human's disk, each
    of the robot's body circles), a robot that overlaps the human, and goals the human cannot
    reach. ``human_radius`` and ``robot`` default to configs/env.yaml's."""
    human_radius = load_env_config().human.radius if human_radius is None else human_radius
    robot = load_env_config().robot if robot is None else robot
    grid = sc.grid
    hs, goal = np.array(sc.human_start[:2]), np.array(sc.goal)
    for label, xy in (("human_start", hs), ("goal", goal)):
        if not grid.is_free(xy):
            raise MapError(f"scenario {sc.name}: {label} {tuple(xy)} is inside an obstacle or unknown space")
    if grid.clearance(hs) < human_radius:
        raise MapError(
            f"scenario {sc.name}: human_start {tuple(hs)} is {grid.clearance(hs):.2f} m from a wall, "
            f"closer than the human's radius {human_radius} m"
        )
    if sc.robot_start is not None:
        x, y, yaw = sc.robot_start
        if not grid.is_free(np.array([x, y])):
            raise MapError(f"scenario {sc.name}: robot_start {(x, y)} is inside an obstacle")
        circles = body_circles(x, y, yaw, robot.body_circle_offset)
        clearance = float(grid.clearance(circles).min())
        if clearance < robot.body_circle_radius:
            raise MapError(
                f"scenario {sc.name}: robot_start {sc.robot_start} puts a body circle {clearance:.2f} m from a wall, "
                f"closer than its radius {robot.body_circle_radius} m"
            )
        gap = float(np.linalg.norm(circles - hs, axis=1).min())
        if gap < human_radius + robot.body_circle_radius:
            raise MapError(
                f"scenario {sc.name}: robot_start {sc.robot_start} overlaps the human: a body circle is {gap:.2f} m "
                f"from human_start, closer than {human_radius + robot.body_circle_radius} m (human radius + body circle radius)"
            )
    if not grid.connected(hs, goal):
        raise MapError(f"scenario {sc.name}: the goal {tuple(goal)} cannot be reached from human_start {tuple(hs)}")
    return sc


def _builtin(name: str) -> tuple[OccupancyGrid, dict]:
    """The geometry of each built-in, offset by a 1 m margin of unknown space.

    Each goal leaves room ahead for the robot, which leads the human by about 1.6 m.
    """
    m = 1.0
    if name == "corridor":
        c = Canvas(14 + 2 * m, 1.5 + 2 * m)
        c.carve(m, m + 14, m, m + 1.5)
        spec = {"human_start": [m + 1.0, m + 0.75, 0.0], "goal": [m + 11.0, m + 0.75]}
    elif name == "l_turn":
        c = Canvas(9 + 2 * m, 9 + 2 * m)
        c.carve(m, m + 9, m, m + 1.5)
        c.carve(m + 7.5, m + 9, m, m + 9)
        spec = {"human_start": [m + 1.0, m + 0.75, 0.0], "goal": [m + 8.25, m + 6.5]}
    elif name == "doorway":
        c = Canvas(10.2 + 2 * m, 5 + 2 * m)
        c.carve(m, m + 5, m, m + 5)
        c.carve(m + 5.2, m + 10.2, m, m + 5)
        c.carve(m + 5, m + 5.2, m + 1.95, m + 3.05)  # the 1.1 m door
        spec = {"human_start": [m + 1.0, m + 1.5, 0.0], "goal": [m + 7.5, m + 3.0]}
    elif name == "paper_route":
        # Elevator lobby -> 1.1 m door -> 1.5 m corridor with an L-bend -> 1.3 m door
        # -> 1.0 m corridor -> lab. Doors sit in line with the corridors they join; the one bend
        # is corridor to corridor, as at the paper's turn out of the lobby's corridor.
        c = Canvas(14 + 2 * m, 18 + 2 * m)
        c.carve(m, m + 4, m, m + 4)  # lobby
        c.carve(m + 4, m + 4.2, m + 1.45, m + 2.55)  # 1.1 m door
        c.carve(m + 4.2, m + 11, m + 1.25, m + 2.75)  # 1.5 m corridor, east
        c.carve(m + 9.5, m + 11, m + 1.25, m + 8)  # 1.5 m corridor, north after the bend
        c.carve(m + 9.6, m + 10.9, m + 8, m + 8.2)  # 1.3 m door
        c.carve(m + 9.75, m + 10.75, m + 8.2, m + 13)  # 1.0 m corridor
        c.carve(m + 7, m + 14, m + 13, m + 18)  # lab
        spec = {"human_start": [m + 1.0, m + 2.0, 0.0], "goal": [m + 11.5, m + 15.0]}
    else:
        raise MapError(f"no built-in scenario {name!r}; built-ins are {BUILTINS}")
    return c.grid(), spec


def write_builtins(directory: Path = SCENARIO_DIR) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for name in BUILTINS:
        grid, spec = _builtin(name)
        save_map(grid, directory / f"{name}_map.yaml")
        body = {"name": name, "map": f"{name}_map.yaml", **spec}
        atomic_write_text(directory / f"{name}.yaml", yaml.safe_dump(body, sort_keys=False))


def random_office(seed: int) -> Scenario:
    """A seeded office: rooms on both sides of a 1.0-2.0 m corridor, each through a 0.9-1.3 m
    door that opens sideways off it, clutter in rooms.

    Draws are repeated (deterministically) until a person can walk from start to goal (the A*
    for the person alone), so every seed is an episode; whether the robot and rope can follow,
    or must stop to reposition, is the controller's problem.
    """
    from guide_env.planning import PlannerParams, PlanningError, plan_reference_path

    rng = np.random.default_rng([seed, 0x0FF1CE])
    for _ in range(20):
        sc = _draw_office(rng, seed)
        try:
            check_scenario(sc)
            plan_reference_path(sc.grid, sc.human_start, sc.goal, PlannerParams(robot_check=False))
            return sc
        except (MapError, PlanningError):
            continue
    raise MapError(f"random_office({seed}) drew no feasible office in 20 tries")


def _draw_office(rng: np.random.Generator, seed: int) -> Scenario:
    m, wall = 1.0, 0.2
    corridor_w = rng.uniform(1.0, 2.0)
    n_rooms = int(rng.integers(2, 5))
    room_w = rng.uniform(3.5, 5.0, size=n_rooms)
    room_d = rng.uniform(3.5, 5.0, size=2)
    length = float(room_w.sum() + wall * (n_rooms + 1))
    height = room_d[0] + room_d[1] + corridor_w + 2 * wall
    c = Canvas(length + 2 * m, height + 2 * m)
    y_c0 = m + room_d[0] + wall
    c.carve(m, m + length, y_c0, y_c0 + corridor_w)
    rooms: list[tuple[float, float, float, float]] = []
    x = m + wall
    for w in room_w:
        for side in (0, 1):
            y0, y1 = (m, m + room_d[0]) if side == 0 else (y_c0 + corridor_w + wall, y_c0 + corridor_w + wall + room_d[1])
            c.carve(x, x + w, y0, y1)
            door = rng.uniform(0.9, 1.3)
            dx = rng.uniform(x + 0.3, x + w - 0.3 - door)
            if side == 0:
                c.carve(dx, dx + door, y1, y_c0)
            else:
                c.carve(dx, dx + door, y_c0 + corridor_w, y0)
            # Clutter keeps to the far half of a room so doors stay passable.
            for _ in range(int(rng.integers(0, 3))):
                bw, bd = rng.uniform(0.4, 1.0, size=2)
                bx = rng.uniform(x + 0.2, x + w - 0.2 - bw)
                by = y0 + 0.2 if side == 0 else y1 - 0.2 - bd
                c.block(bx, bx + bw, by, by + bd)
            rooms.append((x, x + w, y0, y1))
        x += w + wall
    grid = c.grid()
    start_room, goal_room = rng.choice(len(rooms), size=2, replace=False)
    start = _room_point(grid, rooms[start_room], rng, 0.7)
    goal = _room_point(grid, rooms[goal_room], rng, 0.5)
    heading = float(rng.uniform(-np.pi, np.pi))
    return Scenario(f"random_office:{seed}", grid, (start[0], start[1], heading), (goal[0], goal[1]))


def _room_point(grid: OccupancyGrid, room: tuple[float, float, float, float], rng: np.random.Generator, clearance: float) -> tuple[float, float]:
    x0, x1, y0, y1 = room
    for _ in range(200):
        p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        if grid.clearance(p) >= clearance:
            return float(p[0]), float(p[1])
    return (x0 + x1) / 2, (y0 + y1) / 2


def main() -> None:
    parser = argparse.ArgumentParser(description="Write the built-in scenario maps into configs/scenarios/.")
    parser.add_argument("--write-builtins", action="store_true", help="regenerate the built-in YAML + PGM files")
    args = parser.parse_args()
    if not args.write_builtins:
        parser.error("nothing to do: pass --write-builtins")
    write_builtins()
    print(f"wrote {len(BUILTINS)} built-in scenarios to {SCENARIO_DIR}")


if __name__ == "__main__":
    main()
