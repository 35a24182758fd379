"""The scenes' static geometry: obstacle polygons in metres, in the trajectory files' frame.

Each scene's map is a committed file ``scenarios/maps/<scene>.yaml`` (derived from the datasets'
own maps by ``experiments/scene_maps.py``, which records the sources and the transform in it).
:func:`load_map` reads it into a :class:`SceneMap`, whose queries are vectorised numpy over all
points and all segments at once (no Python loop over segments; the range readings the env takes
every step are one numba kernel). Inside means inside an odd number of the polygons' rings
(even-odd rule), so a ring drawn inside another is a hole.

No gymnasium, torch or pymunk here: the simulator, the env and the planners all use this module.
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass, field
from functools import cache

import numpy as np
import yaml
from numba import njit

from crowdenv.ids import SCENE_TITLES

MAP_PACKAGE = "crowdenv.scenarios"  #: where ``maps/<scene>.yaml`` is shipped
MAP_FOLDER = "maps"


@dataclass(frozen=True)
class OccupancyGrid:
    """Cells of ``resolution`` [m]; cell (i, j) covers x in ``origin[0] + [j, j+1) * resolution``
    and y in ``origin[1] + [i, i+1) * resolution``; ``occupied[i, j]`` is True in an obstacle (or
    closer than the inflation radius to one)."""

    origin: tuple[float, float]  # [m] lower-left corner
    resolution: float  # [m]
    occupied: np.ndarray  # (rows, cols) bool

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """(P, 2) int (row, col) of ``points`` (P, 2) [m], clipped onto the grid."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        col = np.floor((p[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((p[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        rows, cols = self.occupied.shape
        return np.stack([np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)], axis=1)

    def centres(self) -> np.ndarray:
        """(rows, cols, 2) [m] cell centres."""
        rows, cols = self.occupied.shape
        x = self.origin[0] + (np.arange(cols) + 0.5) * self.resolution
        y = self.origin[1] + (np.arange(rows) + 0.5) * self.resolution
        xx, yy = np.meshgrid(x, y)
        return np.stack([xx, yy], axis=-1)


@dataclass(frozen=True)
class SceneMap:
    """Obstacle polygons of one scene [m] (trajectory frame)."""

    scene: str
    polygons: tuple[np.ndarray, ...]  # each (n, 2) [m], a closed ring (last vertex joins the first)
    extent: tuple[float, float, float, float]  # [m] xmin, ymin, xmax, ymax the map covers
    info: dict = field(default_factory=dict, compare=False)  # the file's provenance keys
    segments: np.ndarray = field(init=False, compare=False)  # (M, 2, 2) [m] every ring edge

    def __post_init__(self) -> None:
        edges = [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in self.polygons if len(p) >= 3]
        seg = np.concatenate(edges) if edges else np.zeros((0, 2, 2))
        object.__setattr__(self, "segments", np.ascontiguousarray(seg, dtype=np.float64))

    # --- queries ---------------------------------------------------------------------------
    def distance(self, points: np.ndarray) -> np.ndarray:
        """(P,) [m] from each of ``points`` (P, 2) to the nearest obstacle surface (the polygon
        boundaries; inf with no obstacles). Inside an obstacle it is the distance to its boundary:
        use :meth:`contains` to tell the sides apart."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not len(self.segments):
            return np.full(len(p), np.inf)
        a, d = self.segments[:, 0], self.segments[:, 1] - self.segments[:, 0]  # (M, 2)
        length2 = np.einsum("ij,ij->i", d, d)
        length2 = np.where(length2 > 0.0, length2, 1.0)
        ap = p[:, None, :] - a[None]  # (P, M, 2)
        t = np.clip(np.einsum("pmk,mk->pm", ap, d) / length2, 0.0, 1.0)
        off = ap - t[..., None] * d[None]
        return np.sqrt(np.einsum("pmk,pmk->pm", off, off).min(axis=1))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool: each of ``points`` (P, 2) [m] lies inside an obstacle (even-odd rule)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not len(self.segments):
            return np.zeros(len(p), dtype=bool)
        x0, y0 = self.segments[:, 0, 0], self.segments[:, 0, 1]
        x1, y1 = self.segments[:, 1, 0], self.segments[:, 1, 1]
        px, py = p[:, :1], p[:, 1:]
        straddles = (y0 > py) != (y1 > py)  # (P, M): the edge crosses the horizontal line
        dy = np.where(y1 != y0, y1 - y0, 1.0)
        x_cross = x0 + (py - y0) * (x1 - x0) / dy
        crossings = (straddles & (px < x_cross)).sum(axis=1)
        return (crossings % 2) == 1

    def crosses(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(P,) bool: the straight move from each of ``starts`` to ``ends`` (P, 2) [m] crosses
        an obstacle boundary (touching counts)."""
        a = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
        if not len(self.segments):
            return np.zeros(len(a), dtype=bool)
        c, e = self.segments[:, 0], self.segments[:, 1]

        def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
            return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (
                q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

        A, B = a[:, None, :], b[:, None, :]
        C, E = c[None], e[None]
        o1, o2 = orient(A, B, C), orient(A, B, E)
        o3, o4 = orient(C, E, A), orient(C, E, B)
        # the boxes must overlap too: it settles the collinear cases (all four orientations 0)
        boxes = ((np.minimum(A, B) <= np.maximum(C, E)) & (np.minimum(C, E) <= np.maximum(A, B))).all(axis=2)
        return ((o1 * o2 <= 0) & (o3 * o4 <= 0) & boxes).any(axis=1)

    def ranges(self, origin: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
        """(N,) [m] distance from ``origin`` (2,) along each of ``angles`` (N,) [rad, world frame]
        to the first obstacle boundary, ``max_range`` where none is nearer (a 2-D lidar over
        the map only)."""
        o = np.asarray(origin, dtype=np.float64)
        a = np.ascontiguousarray(angles, dtype=np.float64)
        return _ray_ranges(o[0], o[1], a, self.segments, float(max_range))

    def segments_near(self, point: np.ndarray, radius: float) -> np.ndarray:
        """(m, 2, 2) [m] the segments with a point within ``radius`` [m] of ``point`` (a cheap
        bounding-box test: it may keep a few more)."""
        s = self.segments
        lo = np.minimum(s[:, 0], s[:, 1])
        hi = np.maximum(s[:, 0], s[:, 1])
        p = np.asarray(point, dtype=np.float64)
        keep = ((lo <= p + radius) & (hi >= p - radius)).all(axis=1)
        return s[keep]

    def occupancy(
        self, resolution: float, inflate: float = 0.0,
        extent: tuple[float, float, float, float] | None = None,
    ) -> OccupancyGrid:
        """Grid of ``resolution`` [m] over ``extent`` (default the map's): a cell is occupied when
        its centre is inside an obstacle or within ``inflate`` [m] of one."""
        if resolution <= 0:
            raise ValueError(f"resolution must be positive, got {resolution}")
        x0, y0, x1, y1 = self.extent if extent is None else extent
        cols = max(1, int(np.ceil((x1 - x0) / resolution)))
        rows = max(1, int(np.ceil((y1 - y0) / resolution)))
        grid = OccupancyGrid((float(x0), float(y0)), float(resolution), np.zeros((rows, cols), bool))
        centres = grid.centres().reshape(-1, 2)
        occupied = np.zeros(len(centres), dtype=bool)
        for lo in range(0, len(centres), 4096):  # in chunks: (chunk, M) arrays stay small
            chunk = centres[lo:lo + 4096]
            hit = self.contains(chunk)
            if inflate > 0.0:
                hit |= self.distance(chunk) < inflate
            occupied[lo:lo + 4096] = hit
        grid.occupied[:] = occupied.reshape(rows, cols)
        return grid


@njit(cache=True)
def _ray_ranges(ox, oy, angles, segments, max_range):  # type: ignore[no-untyped-def]
    """(N,) [m] from (ox, oy) along each of ``angles`` to the first of ``segments`` (M, 2, 2)."""
    out = np.full(len(angles), max_range)
    for i in range(len(angles)):
        ux, uy = np.cos(angles[i]), np.sin(angles[i])
        best = max_range
        for m in range(segments.shape[0]):
            cx, cy = segments[m, 0, 0] - ox, segments[m, 0, 1] - oy
            ex, ey = segments[m, 1, 0] - segments[m, 0, 0], segments[m, 1, 1] - segments[m, 0, 1]
            denom = ux * ey - uy * ex
            if denom == 0.0:
                continue
            t = (cx * ey - cy * ex) / denom  # along the ray
            s = (cx * uy - cy * ux) / denom  # along the segment
            if t >= 0.0 and 0.0 <= s <= 1.0 and t < best:
                best = t
        out[i] = best
    return out


def map_resource(scene: str) -> importlib.resources.abc.Traversable:
    """The shipped file of ``scene``'s map (``scenarios/maps/<scene>.yaml``)."""
    if scene not in SCENE_TITLES:
        raise ValueError(f"no map for scene {scene!r}; expected one of {sorted(SCENE_TITLES)}")
    return importlib.resources.files(MAP_PACKAGE) / MAP_FOLDER / f"{scene}.yaml"


def parse_map(text: str, name: str) -> SceneMap:
    """A :class:`SceneMap` from the YAML ``text`` of a map file called ``name`` (for errors)."""
    data = yaml.safe_load(text)
    if not isinstance(data, dict):
        raise ValueError(f"{name}: a map file must hold a mapping")
    for key in ("scene", "extent", "polygons"):
        if key not in data:
            raise ValueError(f"{name}: missing key {key!r}")
    polygons = []
    for i, ring in enumerate(data["polygons"]):
        p = np.asarray(ring, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.isfinite(p).all():
            raise ValueError(f"{name}: polygons[{i}] must be at least 3 finite (x, y) vertices [m]")
        polygons.append(p)
    extent = tuple(float(v) for v in data["extent"])
    if len(extent) != 4 or not (extent[0] < extent[2] and extent[1] < extent[3]):
        raise ValueError(f"{name}: extent must be [xmin, ymin, xmax, ymax] with min < max")
    info = {k: v for k, v in data.items() if k not in ("polygons",)}
    return SceneMap(str(data["scene"]), tuple(polygons), extent, info)  # type: ignore[arg-type]


@cache
def load_map(scene: str) -> SceneMap:
    """The committed map of ``scene`` (one of the ETH/UCY scenes: eth, hotel, univ, zara1, zara2)."""
    resource = map_resource(scene)
    if not resource.is_file():
        raise ValueError(f"scene {scene!r} has no map file {MAP_PACKAGE}/{MAP_FOLDER}/{scene}.yaml")
    return parse_map(resource.read_text(encoding="utf-8"), f"scenarios/{MAP_FOLDER}/{scene}.yaml")


#: the columns of :func:`maps_table`
TABLE_HEAD = ("| scene | sources | violations before: positions, steps | after | obstacle area cleared "
              "by the correction [m²] | hand edits |\n|---|---|---|---|---|---|")


def maps_table() -> str:
    """The markdown table of every committed map's provenance and violation counts (from the
    files themselves; docs/environment.md holds it, written by ``experiments/scene_maps.py``)."""
    rows = [TABLE_HEAD]
    for scene in sorted(SCENE_TITLES):
        info = load_map(scene).info
        before, after = info["violations_before"], info["violations_after"]
        c = info["correction"]
        edits = "svg paths " + ", ".join(info["hand_edits"]["svg_paths_made_walkable"]) + " walkable" \
            if "hand_edits" in info else "none"
        rows.append(
            f"| {SCENE_TITLES[scene]} | {', '.join(f'`{s}`' for s in info['sources'])} "
            f"| {before['positions_inside']}, {before['steps_crossing']} of {before['positions']}, "
            f"{before['steps']} | {after['positions_inside']}, {after['steps_crossing']} "
            f"| {c['area_cleared_m2']} of {c['obstacle_area_m2_before']} | {edits} |")
    return "\n".join(rows)
