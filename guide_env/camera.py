"""What ``env.render()`` shows: robot, rope and person together, from a chase or a top-down camera.

The scene is PyBullet's ``ER_TINY_RENDERER`` picture (it works in DIRECT mode, without a GPU),
and two layers are painted onto it with the same view and projection matrices:

* the floor, where the renderer saw nothing: a texture of the map (free cells in 1 m tiles,
  non-free cells dark, the reference path green, the goal gold), looked up where each pixel's
  ray meets the ground plane;
* the rope, from the robot's fixed point to the person's hand, coloured by its true tension
  (grey slack, green through yellow to red at F_max, magenta beyond), sagging when slack, and
  depth-tested against the renderer's depth buffer so that the bodies in front of it hide it.

Nothing is added to the physics: no body, no collision shape, no debug item. A ``SceneCamera`` is
made on the first ``render()`` only, so ``render_mode=None`` costs nothing.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pybullet as pb

from guide_env.geometry import fixed_point, wrap_trig

WIDTH, HEIGHT = 640, 480
CHASE_FOV_DEG = 50.0
CHASE_ELEVATION_DEG = 55.0
# The chase camera looks along the person -> robot direction, turned this far aside so that the
# person (1.7 m tall) does not stand between the camera and the robot.
CHASE_SIDE_DEG = 35.0
# s: the chase camera follows turns with this time constant, without jumps.
CHASE_LAG = 0.3
TOP_FOV_DEG = 10.0
# m: a map that fits this window is shown whole from above; a larger one through the window,
# which follows the robot and the person.
TOP_WINDOW = (16.0, 12.0)
# Reel height on the robot's back, above its base (m).
ANCHOR_ABOVE_BASE = 0.1
ROPE_POINTS = 48
ROPE_RADIUS_PX = {"chase": 3.0, "top": 2.0}

SKY = np.array([214, 222, 232], np.uint8)
OUTSIDE = np.array([200, 200, 204], np.uint8)
TILE = (np.array([236, 230, 216], np.uint8), np.array([222, 215, 199], np.uint8))
NON_FREE = np.array([95, 95, 104], np.uint8)
PATH = np.array([70, 160, 90], np.uint8)
GOAL = np.array([246, 206, 70], np.uint8)
SLACK = np.array([128, 128, 128], np.uint8)
OVER_LIMIT = np.array([170, 20, 150], np.uint8)
# Tension / F_max -> colour, linear in between.
RAMP = ((0.0, (40, 170, 70)), (0.5, (240, 200, 30)), (1.0, (220, 30, 30)))
SLACK_BELOW = 0.05  # N


def tension_color(tension: float, f_max: float) -> np.ndarray:
    """RGB (uint8) of the rope at ``tension`` N: grey slack, green -> yellow -> red at f_max, magenta beyond."""
    if tension < SLACK_BELOW:
        return SLACK.copy()
    if tension > f_max:
        return OVER_LIMIT.copy()
    u = tension / f_max
    (u0, c0), (u1, c1) = (RAMP[0], RAMP[1]) if u <= RAMP[1][0] else (RAMP[1], RAMP[2])
    w = (u - u0) / (u1 - u0)
    return np.round((1 - w) * np.array(c0) + w * np.array(c1)).astype(np.uint8)


def rope_polyline(anchor: np.ndarray, hand: np.ndarray, length: float, taut: bool, n: int = ROPE_POINTS) -> np.ndarray:
    """(n, 3) points of the rope: straight when taut, else a parabola whose arc is about ``length``."""
    anchor, hand = np.asarray(anchor, float), np.asarray(hand, float)
    s = np.linspace(0.0, 1.0, n)[:, None]
    pts = anchor + s * (hand - anchor)
    chord = float(np.linalg.norm(hand - anchor))
    if not taut and length > chord > 1e-6:
        # A shallow parabola of depth h is about chord + 8 h^2 / (3 chord) long.
        sag = math.sqrt(3.0 * chord * (length - chord) / 8.0)
        sag = min(sag, min(anchor[2], hand[2]) - 0.03)
        pts[:, 2] -= 4.0 * max(sag, 0.0) * s[:, 0] * (1.0 - s[:, 0])
    return pts


def _matrix(flat) -> np.ndarray:
    """PyBullet's column-major 16 floats as a 4x4 matrix acting on column vectors."""
    return np.asarray(flat, dtype=float).reshape(4, 4).T


def _disc(radius: float) -> np.ndarray:
    r = int(math.ceil(radius))
    d = np.array([(dx, dy) for dy in range(-r, r + 1) for dx in range(-r, r + 1) if dx * dx + dy * dy <= radius * radius + 0.25])
    return d.astype(int)


class SceneCamera:
    """Renders one ``GuideEnv``: ``SceneCamera(env).render()`` -> (HEIGHT, WIDTH, 3) uint8."""

    def __init__(self, env: Any, width: int = WIDTH, height: int = HEIGHT) -> None:
        self.env, self.width, self.height = env, width, height
        self.view_name = env.cfg.render_view
        self.f_max = env.cfg.human.F_max
        # Of the last frame: the pixels painted in the rope's colour, and PyBullet's segmentation
        # (body id per pixel, -1 where it drew nothing).
        self.rope_mask: np.ndarray | None = None
        self.segmentation: np.ndarray | None = None
        self._path = None  # the env's path the floor texture and the smoothed camera belong to
        self._texture: np.ndarray | None = None
        self._tex_res = 0.0
        self._az: float | None = None
        self._t = 0.0
        self._target: np.ndarray | None = None
        self._ndc: tuple[np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------ frame
    def render(self) -> np.ndarray:
        env = self.env
        if getattr(env, "scenario", None) is None:
            raise RuntimeError("call reset() before render()")
        if env.path is not self._path:  # a new episode: new path, maybe a new map
            self._path = env.path
            self._texture = self._floor_texture()
            self._az = None
        view, proj = self._matrices()
        _, _, rgba, depth, seg = pb.getCameraImage(
            self.width, self.height, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=env.client
        )
        shape = (self.height, self.width)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)[:, :, :3].copy()
        depth = np.asarray(depth, dtype=float).reshape(shape)
        seg = self.segmentation = np.asarray(seg).reshape(shape)
        V, P = _matrix(view), _matrix(proj)
        empty = seg < 0
        self._paint_floor(rgb, empty, P @ V)
        self._paint_rope(rgb, depth, empty, V, P)
        return rgb

    # ----------------------------------------------------------- camera
    def _pair(self) -> tuple[np.ndarray, np.ndarray, float]:
        x, y, yaw = self.env.robot.pose()
        return np.array([x, y]), np.asarray(self.env.human_xy, float)[:2], yaw

    def _matrices(self) -> tuple[list[float], list[float]]:
        c = self.env.client
        if self.view_name == "top":
            eye, target, up, fov, near, far = self._top_camera()
        else:
            eye, target, up, fov, near, far = self._chase_camera()
        view = pb.computeViewMatrix(eye.tolist(), target.tolist(), up, physicsClientId=c)
        proj = pb.computeProjectionMatrixFOV(fov, self.width / self.height, near, far, physicsClientId=c)
        return view, proj

    def _chase_camera(self):
        robot, human, yaw = self._pair()
        ahead = robot - human
        sep = float(np.linalg.norm(ahead))
        az = math.atan2(ahead[1], ahead[0]) if sep > 0.2 else yaw
        az += math.radians(CHASE_SIDE_DEG)
        target = np.array([*(0.5 * (robot + human)), 0.4])
        if self._az is None or self.env.t < self._t:
            self._az, self._target = az, target
        else:
            k = 1.0 - math.exp(-(self.env.t - self._t) / CHASE_LAG)
            self._az += k * wrap_trig(az - self._az)
            self._target = self._target + k * (target - self._target)
        self._t = self.env.t
        el = math.radians(CHASE_ELEVATION_DEG)
        dist = 2.2 + 1.1 * sep
        look = np.array([math.cos(el) * math.cos(self._az), math.cos(el) * math.sin(self._az), -math.sin(el)])
        return self._target - dist * look, self._target, [0, 0, 1], CHASE_FOV_DEG, 0.1, 60.0

    def _top_camera(self):
        x0, x1, y0, y1 = self.env.scenario.grid.extent
        if x1 - x0 <= TOP_WINDOW[0] and y1 - y0 <= TOP_WINDOW[1]:
            cx, cy, wx, wy = (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0
        else:
            robot, human, _ = self._pair()
            (wx, wy), (mx, my) = TOP_WINDOW, 0.5 * (robot + human)
            cx = min(max(mx, x0 + wx / 2), x1 - wx / 2) if x1 - x0 > wx else (x0 + x1) / 2
            cy = min(max(my, y0 + wy / 2), y1 - wy / 2) if y1 - y0 > wy else (y0 + y1) / 2
        half_h = 0.53 * max(wy, wx * self.height / self.width)
        dist = half_h / math.tan(math.radians(TOP_FOV_DEG) / 2)
        return np.array([cx, cy, dist]), np.array([cx, cy, 0.0]), [0, 1, 0], TOP_FOV_DEG, dist - 5.0, dist + 1.0

    # ------------------------------------------------------------ floor
    def _floor_texture(self) -> np.ndarray:
        """The map as an image on the ground plane, row 0 at the map's lowest y."""
        env = self.env
        grid = env.scenario.grid
        k = 2 if grid.free.size <= 1_000_000 else 1
        self._tex_res = grid.resolution / k
        free = np.kron(grid.free, np.ones((k, k), bool))
        h, w = free.shape
        x0, _, y0, _ = grid.extent
        xs = x0 + (np.arange(w) + 0.5) * self._tex_res
        ys = y0 + (np.arange(h) + 0.5) * self._tex_res
        checker = (np.floor(xs)[None, :] + np.floor(ys)[:, None]).astype(int) % 2
        tex = np.where(checker[:, :, None] == 0, TILE[0], TILE[1])
        tex[~free] = NON_FREE
        gx, gy = env.scenario.goal
        tol = env.cfg.episode.goal_tolerance
        tex[(xs[None, :] - gx) ** 2 + (ys[:, None] - gy) ** 2 <= tol * tol] = GOAL
        path = np.asarray(env.path.points)[:, :2]
        if len(path) > 1:
            seg = np.diff(path, axis=0)
            n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / (0.5 * self._tex_res)).astype(int), 1)
            pts = np.concatenate([path[i] + np.linspace(0, 1, m, endpoint=False)[:, None] * seg[i] for i, m in enumerate(n)])
            cells = np.floor((pts - [x0, y0]) / self._tex_res).astype(int)
            for dx, dy in _disc(0.02 / self._tex_res + 0.5):
                ix, iy = cells[:, 0] + dx, cells[:, 1] + dy
                ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
                tex[iy[ok], ix[ok]] = PATH
        return tex

    def _paint_floor(self, rgb: np.ndarray, empty: np.ndarray, pv: np.ndarray) -> None:
        """Where the renderer drew nothing: the map texture where the pixel's ray meets z = 0, else sky."""
        if self._ndc is None:
            u = (np.arange(self.width, dtype=np.float32) + 0.5) / self.width * 2 - 1
            v = 1 - (np.arange(self.height, dtype=np.float32) + 0.5) / self.height * 2
            self._ndc = tuple(a.ravel() for a in np.meshgrid(u, v))
        sel = np.flatnonzero(empty.ravel())
        nx, ny = self._ndc[0][sel], self._ndc[1][sel]
        # The ground plane maps to the screen by a homography: (X, Y, 1) -> clip (x, y, w).
        hom = pv[np.ix_([0, 1, 3], [0, 1, 3])]
        inv = np.linalg.inv(hom).astype(np.float32)
        w = inv[2, 0] * nx + inv[2, 1] * ny + inv[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            gx = (inv[0, 0] * nx + inv[0, 1] * ny + inv[0, 2]) / w
            gy = (inv[1, 0] * nx + inv[1, 1] * ny + inv[1, 2]) / w
        # In front of the camera: a positive clip w of the ground point.
        ahead = (pv[3, 0] * gx + pv[3, 1] * gy + pv[3, 3]) > 0
        tex = self._texture
        x0, _, y0, _ = self.env.scenario.grid.extent
        with np.errstate(invalid="ignore"):
            ix = np.floor((gx - x0) / self._tex_res)
            iy = np.floor((gy - y0) / self._tex_res)
        inside = ahead & (ix >= 0) & (ix < tex.shape[1]) & (iy >= 0) & (iy < tex.shape[0])
        flat = np.where(inside, iy * tex.shape[1] + ix, 0).astype(np.int64)
        colours = tex.reshape(-1, 3)[flat]
        colours[~inside] = OUTSIDE
        colours[~ahead] = SKY
        rgb.reshape(-1, 3)[sel] = colours

    # ------------------------------------------------------------- rope
    def _rope_points(self) -> np.ndarray:
        env = self.env
        x, y, yaw = env.robot.pose()
        anchor = np.array([*fixed_point(x, y, yaw, env.cfg.robot.d_cf), env.cfg.robot.base_height + ANCHOR_ABOVE_BASE])
        hand = np.array([*np.asarray(env.human_xy, float)[:2], env.cfg.rope.hand_height])
        chain = env.traction
        return rope_polyline(anchor, hand, chain.string_length + env.cfg.rope.L0, taut=chain.tension >= SLACK_BELOW)

    def _paint_rope(self, rgb: np.ndarray, depth: np.ndarray, empty: np.ndarray, V: np.ndarray, P: np.ndarray) -> None:
        pts = self._rope_points()
        eye = V @ np.c_[pts, np.ones(len(pts))].T
        clip = P @ eye
        if np.any(clip[3] <= 1e-6):  # behind the camera: not drawn
            self.rope_mask = np.zeros(depth.shape, bool)
            return
        px = (clip[0] / clip[3] + 1) / 2 * self.width
        py = (1 - clip[1] / clip[3]) / 2 * self.height
        dz = -eye[2]
        # Samples every half pixel along the projected polyline.
        steps = np.maximum(np.ceil(np.hypot(np.diff(px), np.diff(py)) / 0.5).astype(int), 1)
        idx = np.concatenate([i + np.linspace(0, 1, m, endpoint=False) for i, m in enumerate(steps)] + [[len(px) - 1.0]])
        sx, sy, sz = (np.interp(idx, np.arange(len(px)), a) for a in (px, py, dz))
        # The scene's eye depth at each pixel, from the depth buffer (nothing drawn: infinitely far).
        invP = np.linalg.inv(P)
        colour = tension_color(self.env.traction.tension, self.f_max)
        radius = ROPE_RADIUS_PX.get(self.view_name, 2.0)
        mask = np.zeros(depth.shape, bool)
        for r, c, keep in ((radius + 1.2, (colour * 0.45).astype(np.uint8), False), (radius, colour, True)):
            disc = _disc(r)
            ix = (np.floor(sx)[:, None] + disc[None, :, 0]).ravel().astype(int)
            iy = (np.floor(sy)[:, None] + disc[None, :, 1]).ravel().astype(int)
            z = np.repeat(sz, len(disc))
            ok = (ix >= 0) & (ix < self.width) & (iy >= 0) & (iy < self.height)
            ix, iy, z = ix[ok], iy[ok], z[ok]
            ndc = np.stack([(ix + 0.5) / self.width * 2 - 1, 1 - (iy + 0.5) / self.height * 2,
                            2 * depth[iy, ix] - 1, np.ones(len(ix))])
            scene = invP @ ndc
            scene_z = np.where(empty[iy, ix], np.inf, -scene[2] / scene[3])
            front = z <= scene_z + 0.02
            rgb[iy[front], ix[front]] = c
            if keep:
                mask[iy[front], ix[front]] = True
        self.rope_mask = mask
