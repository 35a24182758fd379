"""ORCA (optimal reciprocal collision avoidance) for the holonomic robot, written from
van den Berg, Guy, Lin and Manocha, "Reciprocal n-body collision avoidance", ISRR 2011.

The robot observes each pedestrian's position and velocity (the env's ``pedestrians`` entry, in
the robot frame). Every pedestrian defines a truncated velocity obstacle over ``time_horizon``
[s]; the robot's velocity must leave it by the smallest change ``u``. The recorded pedestrians
do not react to the robot, so the robot takes the whole responsibility (``responsibility=1``,
half-planes through ``v + u`` instead of the reciprocal ``v + u/2``). The new velocity is the one
closest to the preferred velocity (straight at the goal) inside all half-planes and the speed
disc, found by the paper's incremental 2-D linear program, or, when infeasible, the velocity that
least violates the most violated constraint (the 3-D program).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

EPS = 1e-9
Vec = tuple[float, float]
Line = tuple[Vec, Vec]  # (point, unit direction); valid side: det(direction, point - v) <= 0


def _det(a: Vec, b: Vec) -> float:
    return a[0] * b[1] - a[1] * b[0]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1]


def _violates(line: Line, v: Vec, slack: float = 0.0) -> bool:
    (px, py), d = line
    return _det(d, (px - v[0], py - v[1])) > slack


def _lp1(lines: list[Line], i: int, radius: float, opt: Vec, direction_opt: bool) -> Vec | None:
    """Best point on line ``i`` satisfying lines ``< i`` and the disc; None if there is none."""
    point, d = lines[i]
    dot = _dot(point, d)
    disc = dot * dot + radius * radius - _dot(point, point)
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    t_left, t_right = -dot - root, -dot + root
    for j in range(i):
        pj, dj = lines[j]
        denom = _det(d, dj)
        numer = _det(dj, (point[0] - pj[0], point[1] - pj[1]))
        if abs(denom) <= EPS:
            if numer < 0.0:
                return None
            continue
        t = numer / denom
        if denom >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return None
    if direction_opt:
        t = t_right if _dot(opt, d) > 0.0 else t_left
    else:
        t = min(max(_dot(d, (opt[0] - point[0], opt[1] - point[1])), t_left), t_right)
    return (point[0] + t * d[0], point[1] + t * d[1])


def _lp2(lines: list[Line], radius: float, opt: Vec, direction_opt: bool) -> tuple[int, Vec]:
    """Closest point to ``opt`` (or furthest along it) inside all lines and the disc. Returns
    (index of the first line that made it infeasible, or len(lines); the result so far)."""
    if direction_opt:
        result = (opt[0] * radius, opt[1] * radius)
    elif _dot(opt, opt) > radius * radius:
        n = math.hypot(*opt)
        result = (opt[0] / n * radius, opt[1] / n * radius)
    else:
        result = opt
    for i, line in enumerate(lines):
        if _violates(line, result):
            found = _lp1(lines, i, radius, opt, direction_opt)
            if found is None:
                return i, result
            result = found
    return len(lines), result


def _lp3(lines: list[Line], begin: int, radius: float, result: Vec) -> Vec:
    """Infeasible case: minimise the largest violation over lines ``>= begin``."""
    distance = 0.0
    for i in range(begin, len(lines)):
        pi, di = lines[i]
        if not _violates(lines[i], result, distance):
            continue
        projected: list[Line] = []
        for j in range(i):
            pj, dj = lines[j]
            determinant = _det(di, dj)
            if abs(determinant) <= EPS:
                if _dot(di, dj) > 0.0:
                    continue  # same direction: line j is implied
                point = (0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1]))
            else:
                t = _det(dj, (pi[0] - pj[0], pi[1] - pj[1])) / determinant
                point = (pi[0] + t * di[0], pi[1] + t * di[1])
            dx, dy = dj[0] - di[0], dj[1] - di[1]
            n = math.hypot(dx, dy)
            if n <= EPS:
                continue
            projected.append((point, (dx / n, dy / n)))
        previous = result
        count, candidate = _lp2(projected, radius, (-di[1], di[0]), True)
        result = candidate if count == len(projected) else previous
        distance = _det(di, (pi[0] - result[0], pi[1] - result[1]))
    return result


def orca_line(
    rel_pos: Vec, rel_vel: Vec, velocity: Vec, radius: float, tau: float, dt: float,
    responsibility: float = 1.0,
) -> Line:
    """Half-plane of allowed robot velocities against one neighbour.

    ``rel_pos`` = neighbour minus robot position [m], ``rel_vel`` = robot minus neighbour velocity
    [m/s], ``radius`` combined radii [m], ``tau`` time horizon [s], ``dt`` control period [s].
    """
    px, py = rel_pos
    vx, vy = rel_vel
    dist_sq = px * px + py * py
    r_sq = radius * radius
    if dist_sq > r_sq:
        # w: from the cut-off circle's centre (rel_pos / tau) to the relative velocity
        wx, wy = vx - px / tau, vy - py / tau
        w_sq = wx * wx + wy * wy
        dot1 = wx * px + wy * py
        if dot1 < 0.0 and dot1 * dot1 > r_sq * w_sq:
            w_len = math.sqrt(w_sq)
            ux, uy = wx / w_len, wy / w_len
            direction = (uy, -ux)
            scale = radius / tau - w_len
            u = (scale * ux, scale * uy)
        else:
            leg = math.sqrt(dist_sq - r_sq)
            if _det((px, py), (wx, wy)) > 0.0:  # left leg
                direction = ((px * leg - py * radius) / dist_sq, (px * radius + py * leg) / dist_sq)
            else:  # right leg
                direction = (-(px * leg + py * radius) / dist_sq, -(-px * radius + py * leg) / dist_sq)
            s = _dot((vx, vy), direction)
            u = (s * direction[0] - vx, s * direction[1] - vy)
    else:
        # already overlapping: leave within one control period
        wx, wy = vx - px / dt, vy - py / dt
        w_len = math.hypot(wx, wy)
        if w_len <= EPS:
            wx, wy, w_len = -px, -py, max(math.hypot(px, py), EPS)
        ux, uy = wx / w_len, wy / w_len
        direction = (uy, -ux)
        scale = radius / dt - w_len
        u = (scale * ux, scale * uy)
    point = (velocity[0] + responsibility * u[0], velocity[1] + responsibility * u[1])
    return point, direction


@dataclass
class OrcaParams:
    time_horizon: float = 3.0  # [s] velocity-obstacle truncation
    safety_margin: float = 0.3  # [m] added to the combined radii
    responsibility: float = 1.0  # share of the avoidance the robot takes (0.5: reciprocal)


class OrcaPolicy:
    """ORCA on the env's observation; SB3-style ``predict`` (single or batched observations).

    Needs the raw ``robot``, ``pedestrians`` and ``pedestrian_mask`` entries (robot frame) and a
    holonomic robot; actions are velocities divided by ``max_speed``.
    """

    def __init__(self, cfg: Any, params: OrcaParams | None = None) -> None:
        if cfg.robot.kinematics != "holonomic":
            raise ValueError("OrcaPolicy: needs robot.kinematics == 'holonomic'")
        self.cfg = cfg
        self.params = params or OrcaParams()

    @classmethod
    def for_env(cls, env: Any, params: OrcaParams | None = None) -> OrcaPolicy:
        return cls(env.unwrapped.cfg, params)

    def velocity(self, robot: np.ndarray, peds: np.ndarray, mask: np.ndarray,
                 ranges: np.ndarray | None = None) -> Vec:
        """New velocity [m/s] in the robot frame for one observation; with the observation's map
        ``ranges`` (B,) [m], every beam's hit point is a static obstacle (a still point the robot
        keeps its radius plus the safety margin from, all the avoidance its own)."""
        r, p, dt = self.cfg.robot, self.params, self.cfg.control_period
        v = (float(robot[0]), float(robot[1]))
        gx, gy = float(robot[2]), float(robot[3])
        dist = math.hypot(gx, gy)
        speed = min(float(robot[5]), dist / dt)
        pref = (gx / dist * speed, gy / dist * speed) if dist > EPS else (0.0, 0.0)
        lines = []
        for row, present in zip(peds.reshape(-1, 5), mask, strict=True):
            if present < 0.5:
                continue
            rel_pos = (float(row[0]), float(row[1]))
            rel_vel = (v[0] - float(row[2]), v[1] - float(row[3]))
            radius = float(robot[4]) + float(row[4]) + p.safety_margin
            lines.append(orca_line(rel_pos, rel_vel, v, radius, p.time_horizon, dt, p.responsibility))
        if ranges is not None:
            b = len(ranges)
            for i in np.flatnonzero(ranges < self.cfg.map.lidar_range):
                a = 2.0 * math.pi * i / b
                rel_pos = (float(ranges[i]) * math.cos(a), float(ranges[i]) * math.sin(a))
                radius = float(robot[4]) + p.safety_margin
                lines.append(orca_line(rel_pos, v, v, radius, p.time_horizon, dt, 1.0))
        count, result = _lp2(lines, r.max_speed, pref, False)
        if count < len(lines):
            result = _lp3(lines, count, r.max_speed, result)
        return result

    def predict(
        self,
        obs: dict[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        robot = np.asarray(obs["robot"])
        batched = robot.ndim == 2
        robots = robot if batched else robot[None]
        peds = np.asarray(obs["pedestrians"]).reshape(len(robots), -1)
        masks = np.asarray(obs["pedestrian_mask"]).reshape(len(robots), -1)
        maps = (np.asarray(obs["map"]).reshape(len(robots), -1) if "map" in obs
                else [None] * len(robots))
        vmax = self.cfg.robot.max_speed
        actions = np.array(
            [self.velocity(rb, pd, mk, mp) for rb, pd, mk, mp in zip(robots, peds, masks, maps, strict=True)],
            dtype=np.float64,
        ) / vmax
        actions = np.clip(actions, -1.0, 1.0).astype(np.float32)
        return (actions if batched else actions[0]), None
