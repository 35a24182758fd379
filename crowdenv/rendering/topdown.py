"""A dependency-free top-down rasteriser for ``render_mode="rgb_array"`` (numpy only)."""

from __future__ import annotations

from typing import Any

import numpy as np

BACKGROUND = (245, 245, 240)
ROBOT = (220, 60, 40)
GOAL = (40, 160, 60)
PEDESTRIAN = (50, 90, 200)
HISTORY = (150, 170, 220)
FORECAST = (250, 170, 60)
WALL = (60, 60, 60)
PATH = (240, 140, 120)


class Canvas:
    """An RGB image with a world-to-pixel map keeping the aspect ratio (y up)."""

    def __init__(self, bounds: tuple[float, float, float, float], width: int = 480) -> None:
        x0, y0, x1, y1 = bounds
        self.scale = width / (x1 - x0)  # [px/m]
        height = max(1, int(round((y1 - y0) * self.scale)))
        self.x0, self.y1 = x0, y1
        self.image = np.empty((height, width, 3), dtype=np.uint8)
        self.image[:] = BACKGROUND
        rows, cols = np.mgrid[0:height, 0:width]
        self._rows, self._cols = rows, cols

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.stack([(xy[:, 0] - self.x0) * self.scale, (self.y1 - xy[:, 1]) * self.scale], 1)

    def disc(self, centre: np.ndarray, radius_m: float, colour: tuple[int, int, int]) -> None:
        (cx, cy), = self.to_px(centre)
        r = max(1.0, radius_m * self.scale)
        h, w = self.image.shape[:2]
        r0, r1 = int(max(0, cy - r - 1)), int(min(h, cy + r + 2))
        c0, c1 = int(max(0, cx - r - 1)), int(min(w, cx + r + 2))
        if r0 >= r1 or c0 >= c1:
            return
        rr, cc = self._rows[r0:r1, c0:c1], self._cols[r0:r1, c0:c1]
        inside = (rr - cy) ** 2 + (cc - cx) ** 2 <= r * r
        self.image[r0:r1, c0:c1][inside] = colour

    def points(self, xy: np.ndarray, colour: tuple[int, int, int]) -> None:
        px = np.round(self.to_px(xy)).astype(int)
        h, w = self.image.shape[:2]
        ok = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        self.image[px[ok, 1], px[ok, 0]] = colour

    def polyline(self, xy: np.ndarray, colour: tuple[int, int, int]) -> None:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(xy) < 2:
            return
        seg = np.diff(xy, axis=0)
        n = max(2, int(np.abs(seg).sum() * self.scale) + 2)
        t = np.linspace(0.0, 1.0, n)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
        if cum[-1] == 0:
            return
        s = t * cum[-1]
        pts = np.stack([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])], 1)
        self.points(pts, colour)


def draw_scene(snap: dict[str, Any], width: int = 480) -> np.ndarray:
    """Top-down uint8 (H, W, 3) image of a :meth:`CrowdNavEnv.snapshot`."""
    canvas = Canvas(snap["bounds"], width)
    for x0, y0, x1, y1 in snap["walls"]:
        canvas.polyline(np.array([[x0, y0], [x1, y1]]), WALL)
    for ring in snap.get("obstacles", []):  # the scene map's obstacle outlines (closed)
        canvas.polyline(np.vstack([ring, ring[:1]]), WALL)
    if "forecast" in snap and len(snap["forecast"]):
        canvas.points(snap["forecast"].reshape(-1, 2), FORECAST)
    for hist, valid in zip(snap["histories"], snap["history_valid"], strict=True):
        canvas.polyline(hist[valid], HISTORY)
    for p in snap["pedestrian_positions"]:
        canvas.disc(p, snap["pedestrian_radius"], PEDESTRIAN)
    canvas.polyline(snap["robot_path"], PATH)
    canvas.disc(snap["goal"], 0.2, GOAL)
    canvas.disc(snap["robot_position"], snap["robot_radius"], ROBOT)
    heading = snap["robot_heading"]
    tip = snap["robot_position"] + 0.6 * np.array([np.cos(heading), np.sin(heading)])
    canvas.polyline(np.array([snap["robot_position"], tip]), (0, 0, 0))
    return canvas.image
