"""Map loading (ROS map_server semantics), scenarios, built-ins and wall geometry."""

import re

import numpy as np
import pybullet as pb
import pytest
import yaml

from guide_env.maps import MapError, OccupancyGrid, load_map, save_map
from guide_env.scenarios import BUILTINS, _builtin, load_scenario, random_office
from guide_env.walls import build_walls, merge_cells


def _write_map(tmp_path, pixels, **meta):
    from PIL import Image

    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(tmp_path / "m.pgm")
    body = {"image": "m.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196, **meta}
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(body))
    return tmp_path / "m.yaml"


def test_thresholds_negate_and_unknown(tmp_path):
    # top row: free (254), unknown (205), occupied (0); image row 0 is the top of the map
    pixels = [[254, 205, 0], [254, 254, 254]]
    g = load_map(_write_map(tmp_path, pixels))
    assert g.free.tolist() == [[True, True, True], [True, False, False]]
    assert g.occupied.tolist() == [[False, False, False], [False, False, True]]
    neg = load_map(_write_map(tmp_path, pixels, negate=1))
    assert neg.free.tolist() == [[False, False, False], [False, False, True]]


def test_bad_map_files_say_why(tmp_path):
    with pytest.raises(MapError, match="not found"):
        load_map(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("image: nothing.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="map image not found"):
        load_map(tmp_path / "bad.yaml")
    (tmp_path / "keys.yaml").write_text("resolution: 0.1\n")
    with pytest.raises(MapError, match="lacks required keys"):
        load_map(tmp_path / "keys.yaml")
    (tmp_path / "junk.pgm").write_bytes(b"not an image")
    (tmp_path / "junk.yaml").write_text("image: junk.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="cannot be read"):
        load_map(tmp_path / "junk.yaml")


@pytest.mark.parametrize(
    "meta, message",
    [
        ({"resolution": 0.0}, r"resolution: must be > 0, got 0\.0"),
        ({"resolution": float("nan")}, r"resolution: must be a finite number"),
        ({"resolution": "fine"}, r"resolution: must be a number"),
        ({"free_thresh": 1.5}, r"free_thresh: must be in \[0, 1\], got 1\.5"),
        ({"occupied_thresh": -0.1}, r"occupied_thresh: must be in \[0, 1\]"),
        ({"free_thresh": 0.7}, r"free_thresh: must be < occupied_thresh \(0\.65\), got 0\.7"),
        ({"negate": 2}, r"negate: must be one of \(0, 1\), got 2"),
        ({"mode": "raw"}, r"mode: must be one of \('trinary', 'scale'\), got 'raw'"),
        ({"origin": [0.0]}, r"origin: must be \[x, y, yaw\]"),
        ({"origin": [0.0, 0.0, 0.5]}, r"origin: must have yaw 0 \(a rotated origin is not supported\)"),
        ({"origin": [0.0, "left", 0.0]}, r"origin\[1\]: must be a number"),
        ({"image": 3}, r"image: must be a string"),
        ({"colour": "red"}, r"colour: unknown key"),
    ],
)
def test_bad_map_values_name_the_key_and_the_file(tmp_path, meta, message):
    path = _write_map(tmp_path, [[254, 254], [254, 254]], **meta)
    with pytest.raises(MapError, match=f"^map file {re.escape(str(path))}: {message}"):
        load_map(path)


def test_map_defaults_are_map_servers(tmp_path):
    """Without negate, thresholds and mode, a map loads as map_server reads it (0.65, 0.196, trinary)."""
    from PIL import Image

    Image.fromarray(np.array([[254, 205, 0]], dtype=np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 1\norigin: [1, 2]\n")
    g = load_map(tmp_path / "m.yaml")
    assert g.free.tolist() == [[True, False, False]] and g.occupied.tolist() == [[False, False, True]]
    assert g.resolution == 1.0 and g.origin == (1.0, 2.0)


def test_save_and_load_round_trip(tmp_path):
    _, _ = _builtin("doorway")
    g, _ = _builtin("doorway")
    save_map(g, tmp_path / "d.yaml")
    h = load_map(tmp_path / "d.yaml")
    assert (h.free == g.free).all() and h.resolution == g.resolution


def test_builtin_files_match_their_generator():
    for name in BUILTINS:
        sc = load_scenario(name)
        grid, _ = _builtin(name)
        assert (sc.grid.free == grid.free).all(), f"configs/scenarios/{name}_map.pgm is stale: rerun --write-builtins"


@pytest.mark.slow
def test_random_office_is_seeded():
    a, b, c = random_office(5), random_office(5), random_office(6)
    assert (a.grid.free == b.grid.free).all() and a.human_start == b.human_start
    assert a.grid.shape != c.grid.shape or not (a.grid.free == c.grid.free).all()


def test_start_inside_a_wall_and_unreachable_goal_are_clear_errors(tmp_path):
    grid, _ = _builtin("doorway")
    free = grid.free.copy()
    free[:, 118:126] = False  # close the door (x 6.0..6.2 m)
    save_map(OccupancyGrid(free=free, resolution=grid.resolution), tmp_path / "closed.yaml")
    sc = {"map": "closed.yaml", "human_start": [2.0, 2.5, 0.0], "goal": [8.5, 4.0]}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(sc))
    with pytest.raises(MapError, match="cannot be reached"):
        load_scenario(str(tmp_path / "s.yaml"))
    sc["human_start"] = [0.2, 0.2, 0.0]
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(sc))
    with pytest.raises(MapError, match="inside an obstacle"):
        load_scenario(str(tmp_path / "s.yaml"))


def test_merged_boxes_cover_the_boundary_exactly():
    mask = np.random.default_rng(0).random((40, 50)) < 0.3
    cover = np.zeros_like(mask)
    for x0, y0, x1, y1 in merge_cells(mask):
        assert not cover[y0:y1, x0:x1].any()
        cover[y0:y1, x0:x1] = True
    assert (cover == mask).all()


def test_willow_loads_and_blocks_a_ray_cast_into_a_wall(willow_yaml):
    g = load_map(willow_yaml)
    assert g.shape == (608, 566)
    assert g.occupied.sum() < 1000 < g.boundary_mask.sum()  # walls are mostly unknown cells
    client = pb.connect(pb.DIRECT)
    try:
        bodies = build_walls(client, g)
        assert len(bodies) <= 10
        start = np.array([18.05, 19.95])
        for angle in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            d = np.array([np.cos(angle), np.sin(angle)])
            steps = np.arange(0, 20, 0.02)
            blocked = ~g.is_free(start + steps[:, None] * d)
            grid_hit = steps[np.argmax(blocked)]
            hit = pb.rayTest([*start, 0.3], [*(start + 20 * d), 0.3], physicsClientId=client)[0]
            assert hit[0] in bodies, f"ray at {angle:.2f} rad passed through a wall"
            # Solid: never beyond the first wall cell; and what it hits is a wall (a ray may clip
            # the corner of a cell that the 2 cm march steps over).
            assert hit[2] * 20 <= grid_hit + 0.15
            assert g.clearance(start + (hit[2] * 20 - 0.01) * d) <= 0.1
    finally:
        pb.disconnect(client)
