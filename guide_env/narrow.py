"""The narrow suite: parametric maps of the bends and doors of real buildings.

Every scenario is generated from its name, so a width is part of it:

- ``bend_IN_OUT``: a 90-degree left bend from a corridor IN m wide into one OUT m wide;
- ``side_door_DOOR_CORRIDOR``: a door DOOR m wide in the side wall of a corridor CORRIDOR m
  wide, into a room (the person walks along the corridor and turns through the door);
- ``u_turn``: a 1.2 m corridor, a 1.0 m passage round a 1.0 m wall, and a 1.2 m corridor back;
- ``pillar_GAP``: a pillar in a 1.5 m corridor that leaves GAP m beside it (and too little on
  its other side for a person);
- ``paper_route_v2``: the paper's route as its text describes it (see :func:`paper_route_v2`).

Walls are 0.2 m thick; every map has a 1 m margin of unknown space, and every edge lies on the
0.05 m grid, so a width is drawn exactly (widths round to 0.05 m). Each goal leaves about 2 m
ahead for the robot, which leads the person by about 1.6 m.
"""

from __future__ import annotations

import re

from guide_env.canvas import Canvas
from guide_env.scenarios import Scenario

NARROW_SUITE = (
    "bend_1.0_1.2", "bend_1.2_1.0", "bend_1.1_1.1", "bend_1.2_1.2", "bend_1.5_1.0",
    "side_door_0.9_1.0", "side_door_1.0_1.0", "side_door_1.1_1.0",
    "side_door_0.9_1.2", "side_door_1.0_1.2", "side_door_1.1_1.2",
    "u_turn", "pillar_0.9", "paper_route_v2",
)
M = 1.0  # m of unknown space round each map
WALL = 0.2  # m
_NUMBER = r"(\d+(?:\.\d+)?)"
_PATTERNS = {
    "bend": re.compile(rf"bend_{_NUMBER}_{_NUMBER}"),
    "side_door": re.compile(rf"side_door_{_NUMBER}_{_NUMBER}"),
    "pillar": re.compile(rf"pillar_{_NUMBER}"),
}
_MIN_WIDTH, _MAX_WIDTH = 0.5, 3.0  # m: what the generators draw sensibly


def narrow_problem(name: str) -> str | None:
    """What is wrong with a narrow-suite name, or None; "" if it is not one at all."""
    if name in ("u_turn", "paper_route_v2"):
        return None
    for kind, pattern in _PATTERNS.items():
        match = pattern.fullmatch(name)
        if match:
            widths = [float(w) for w in match.groups()]
            bad = [w for w in widths if not _MIN_WIDTH <= w <= _MAX_WIDTH]
            if bad:
                return f"{kind} widths must be in [{_MIN_WIDTH}, {_MAX_WIDTH}] m, got {bad[0]}"
            return None
    return ""


def narrow_scenario(name: str) -> Scenario:
    """The narrow-suite scenario of that name (see the module docstring)."""
    problem = narrow_problem(name)
    if problem is None:
        if name == "u_turn":
            return u_turn(name)
        if name == "paper_route_v2":
            return paper_route_v2(name)
        for kind, pattern in _PATTERNS.items():
            match = pattern.fullmatch(name)
            if match:
                widths = [float(w) for w in match.groups()]
                return {"bend": bend, "side_door": side_door, "pillar": pillar}[kind](*widths, name=name)
    raise ValueError(f"{name!r} is not a narrow-suite scenario{': ' + problem if problem else ''}")


def bend(w_in: float, w_out: float, name: str | None = None, length: float = 6.0) -> Scenario:
    """East along a corridor w_in wide, then north into one w_out wide (each ``length`` m)."""
    c = Canvas(length + w_out + 2 * M, w_in + length + 2 * M)
    c.carve(M, M + length + w_out, M, M + w_in)
    c.carve(M + length, M + length + w_out, M, M + w_in + length)
    return Scenario(name or f"bend_{w_in}_{w_out}", c.grid(), (M + 1.0, M + w_in / 2, 0.0),
                    (M + length + w_out / 2, M + w_in + length - 2.0))


def side_door(door: float, corridor: float, name: str | None = None) -> Scenario:
    """East along a corridor, then north through a door in its side wall into a 5 x 5 m room."""
    length, room = 10.0, 5.0
    c = Canvas(length + 2 * M, corridor + WALL + room + 2 * M)
    c.carve(M, M + length, M, M + corridor)
    x_door = M + 5.6  # the door's west jamb: about 5 m of corridor walked before it
    y_room = M + corridor + WALL
    c.carve(x_door, x_door + door, M + corridor, y_room)
    c.carve(x_door + door / 2 - room / 2, x_door + door / 2 + room / 2, y_room, y_room + room)
    return Scenario(name or f"side_door_{door}_{corridor}", c.grid(), (M + 1.0, M + corridor / 2, 0.0),
                    (x_door + door / 2, y_room + 2.5))


def u_turn(name: str = "u_turn", outer: float = 1.2, inner: float = 1.0, length: float = 7.0) -> Scenario:
    """East along an ``outer`` corridor, north through an ``inner`` passage past the end of a
    1.0 m wall, and west along a second ``outer`` corridor."""
    gap = 1.0  # the wall between the two corridors
    c = Canvas(length + 2 * M, 2 * outer + gap + 2 * M)
    c.carve(M, M + length, M, M + outer)
    y_back = M + outer + gap
    c.carve(M, M + length, y_back, y_back + outer)
    c.carve(M + length - inner, M + length, M, y_back + outer)
    return Scenario(name, c.grid(), (M + 1.0, M + outer / 2, 0.0), (M + 2.5, y_back + outer / 2))


def pillar(gap: float, name: str | None = None, corridor: float = 1.5) -> Scenario:
    """A 0.4 m square pillar in a ``corridor``-wide corridor, ``gap`` m from its north wall and
    too close to its south wall for a person to pass there."""
    length, size = 12.0, 0.4
    if not gap + size < corridor:
        raise ValueError(f"pillar: gap {gap} m + pillar {size} m must be < the corridor's {corridor} m")
    c = Canvas(length + 2 * M, corridor + 2 * M)
    c.carve(M, M + length, M, M + corridor)
    y1 = M + corridor - gap
    c.block(M + 5.0, M + 5.0 + size, y1 - size, y1)
    return Scenario(name or f"pillar_{gap}", c.grid(), (M + 1.0, M + corridor / 2, 0.0), (M + 9.0, M + corridor / 2))


def paper_route_v2(name: str = "paper_route_v2") -> Scenario:
    """The paper's route as its text describes it: from the elevator lobby through a 1.1 m door,
    along a 1.5 m corridor, through a 1.3 m door into a 1.0 m corridor, and into the lab.

    Fig. 1 has the person guided "to turn out and cross the corridor", and the route turns from
    the 1.5 m corridor into the 1.0 m one. So the lobby's door opens sideways onto the corridor
    (the person turns out of the lobby into it), and the 1.3 m door is in the corridor's far side
    wall, a sideways turn into the 1.0 m corridor, which leads straight into the lab.
    """
    c = Canvas(14 + 2 * M, 16 + 2 * M)
    c.carve(M, M + 4, M, M + 4)  # the elevator lobby
    y_c = M + 4 + WALL  # the 1.5 m corridor runs east above it
    c.carve(M + 2.45, M + 3.55, M + 4, y_c)  # 1.1 m door in the lobby's north wall
    c.carve(M, M + 13, y_c, y_c + 1.5)
    y_d = y_c + 1.5  # 1.3 m door in the corridor's north wall, 7 m further east
    c.carve(M + 9.35, M + 10.65, y_d, y_d + WALL)
    c.carve(M + 9.5, M + 10.5, y_d + WALL, y_d + WALL + 4.0)  # the 1.0 m corridor north
    y_lab = y_d + WALL + 4.0
    c.carve(M + 7, M + 14, y_lab, y_lab + 5.0)  # the lab
    return Scenario(name, c.grid(), (M + 1.5, M + 1.5, 0.0), (M + 10.0, y_lab + 2.5))
