"""Derive the committed scene maps (``scenarios/maps/<scene>.yaml``) from the datasets' own geometry.

For each scene: (1) rasterise the source obstacles in the trajectory frame at
:data:`RESOLUTION` (each cell centre taken to the camera frame's pixels by a 3x3 matrix
``world_to_frame``): ETH and Hotel through the inverse of the dataset's ``H.txt`` (map.png is in the
camera frame's pixels), the UCY scenes through the UCY homography ``students03/H.txt`` (centred
pixels, y up) refined by a fitted rotation and shift (:func:`fit_frame`: the recorded positions
should lie in the annotation's walkable region and inside the frame); (2) apply the scene's hand
edits (:data:`HAND_EDITS`); (3) count the recorded positions inside an obstacle and recorded steps
crossing a boundary ("before"); (4) carve free space within :data:`CARVE_MARGIN` of every recorded
position and step (people walked there, so no obstacle is there); (5) trace and simplify the
boundaries into polygons and count again ("after", which must be 0). The overlay PNGs (tracks over
the obstacles over the camera frame) go to ``docs/images/maps/``.

Run from the repository root: ``CROWDNAV_DATA_DIR=../shared/data python experiments/scene_maps.py``
(``--scenes eth hotel`` for some; ``--check`` only recounts the violations of the committed maps).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import contourpy
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402
from PIL import Image  # noqa: E402
from scipy import ndimage, optimize, spatial  # noqa: E402

from crowdenv.data import SCENE_RECORDINGS, data_path, load_recording  # noqa: E402
from crowdenv.maps import SceneMap, load_map, maps_table, parse_map  # noqa: E402

RESOLUTION = 0.05  # [m] raster cell
CARVE_MARGIN = 0.15  # [m] free space kept around every recorded position and step
SIMPLIFY_TOLERANCE = 0.03  # [m] Douglas-Peucker tolerance of the traced boundaries
EXTENT_MARGIN = 1.0  # [m] the map covers the recorded positions' extent plus this (bounds_margin)
MIN_AREA = 0.01  # [m^2] traced rings smaller than this are dropped
#: where each scene's sources are, under scene_maps/
SOURCES = {
    "eth": "ETH/seq_eth",
    "hotel": "ETH/seq_hotel",
    "univ": "UCY/students03",
    "zara1": "UCY/zara01",
    "zara2": "UCY/zara02",
}
UCY_HOMOGRAPHY = "scene_maps/UCY/students03/H.txt"  # the scale of every UCY trajectory file
#: svg paths redrawn as walkable, with the reason recorded in the map file
HAND_EDITS = {
    "zara2": {
        "walkable": ["path3759", "path3767"],
        "reason": "the parked car at the bottom left of the Zara annotation is in the zara01 frame "
        "only; the zara02 camera frame shows open pavement there",
    },
}
OUT_MAPS = Path("scenarios/maps")
OUT_IMAGES = Path("docs/images/maps")
DOC = Path("docs/environment.md")  #: holds :func:`crowdenv.maps.maps_table` between the markers
BEGIN, END = "<!-- scene-maps:begin", "<!-- scene-maps:end -->"


# --- sources --------------------------------------------------------------------------------------
def svg_paths(path: Path) -> tuple[list[tuple[str, str, np.ndarray]], tuple[float, float, float, float]]:
    """The filled paths of an Inkscape annotation: (id, fill colour, (n, 2) vertices in the
    camera frame's pixels), and the embedded frame's placement (x, y, width, height) on the canvas."""
    text = path.read_text()
    image = re.search(r"<image\s(.*?)/>", text, re.S)
    assert image is not None, f"{path}: no embedded frame"
    box = tuple(float(re.search(rf'\s{k}="([-0-9.e]+)"', image.group(1)).group(1))  # type: ignore[union-attr]
                for k in ("x", "y", "width", "height"))
    frame = np.asarray(Image.open(path.with_name("reference.png"))).shape
    scale = np.array([frame[1] / box[2], frame[0] / box[3]])
    out = []
    for m in re.finditer(r"<path\s(.*?)/>", text, re.S):
        body = m.group(1)
        fill = re.search(r"fill:(#[0-9a-fA-F]{6})", body).group(1).lower()  # type: ignore[union-attr]
        ident = re.search(r'\sid="([^"]*)"', body).group(1)  # type: ignore[union-attr]
        d = re.search(r'\sd="([^"]*)"', body).group(1)  # type: ignore[union-attr]
        out.append((ident, fill, (_path_vertices(d) - box[:2]) * scale))
    return out, box  # type: ignore[return-value]


def _path_vertices(d: str) -> np.ndarray:
    """Vertices of an SVG path made of M/m/L/l/z commands (absolute and relative moves)."""
    tokens = re.findall(r"[MmLlZz]|-?[0-9.]+(?:e-?[0-9]+)?", d)
    points, cmd, cur, i = [], "M", np.zeros(2), 0
    while i < len(tokens):
        t = tokens[i]
        if t in "MmLlZz":
            cmd, i = t, i + 1
            continue
        xy = np.array([float(tokens[i]), float(tokens[i + 1])])
        i += 2
        if cmd in "ml":
            cur = cur + xy if points or cmd == "l" else xy
            cmd = "l"
        else:
            cur, cmd = xy, "L"
        points.append(cur.copy())
    return np.array(points)


def recorded_tracks(scene: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every recorded position (P, 2) [m] of the scene's recordings, and every recorded step as
    start and end points (S, 2) each: consecutive annotated rows of the same person."""
    positions, starts, ends = [], [], []
    for name in SCENE_RECORDINGS[scene]:
        rec = load_recording(name)
        order = np.lexsort((rec.steps, rec.ped_ids))
        ids, xy = rec.ped_ids[order], rec.xy[order]
        same = ids[1:] == ids[:-1]
        positions.append(rec.xy)
        starts.append(xy[:-1][same])
        ends.append(xy[1:][same])
    return np.concatenate(positions), np.concatenate(starts), np.concatenate(ends)


def extent_of(positions: np.ndarray) -> tuple[float, float, float, float]:
    lo = np.floor((positions.min(axis=0) - EXTENT_MARGIN) * 10) / 10
    hi = np.ceil((positions.max(axis=0) + EXTENT_MARGIN) * 10) / 10
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def to_pixels(matrix: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(P, 2) camera-frame pixels (x right, y down) of world points [m] under ``matrix``."""
    h = np.c_[world, np.ones(len(world))] @ matrix.T
    return h[:, :2] / h[:, 2:]


# --- transforms ---------------------------------------------------------------------------------
def eth_world_to_frame(folder: str) -> np.ndarray:
    """ETH/Hotel: ``H.txt`` takes image (row, column) to world (x, y) [m]; its inverse, with the
    row and column swapped into (x, y) pixels."""
    h = np.loadtxt(data_path(f"scene_maps/{folder}/H.txt"))
    swap = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return swap @ np.linalg.inv(h)


def ucy_world_to_frame(params: np.ndarray, frame_shape: tuple[int, int], y_up: bool = True) -> np.ndarray:
    """UCY: the inverse of the UCY homography (world [m] -> pixels centred on the frame, y up),
    then a rotation by ``params[2]`` [rad] and a shift by ``params[:2]`` [px], into (x right,
    y down) pixels of a frame of ``frame_shape`` (rows, cols)."""
    h = np.loadtxt(data_path(UCY_HOMOGRAPHY))
    rows, cols = frame_shape
    c, s = np.cos(params[2]), np.sin(params[2])
    rotate = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    sy = -1.0 if y_up else 1.0
    flip = np.array([[1.0, 0.0, cols / 2 + params[0]], [0.0, sy, rows / 2 + params[1]], [0.0, 0.0, 1.0]])
    return flip @ rotate @ np.linalg.inv(h)


def walkable_mask(paths: list[tuple[str, str, np.ndarray]], shape: tuple[int, int]) -> np.ndarray:
    """(rows, cols) bool: pixels whose visible colour in the annotation is white (walkable);
    later paths are drawn over earlier ones."""
    rows, cols = shape
    yy, xx = np.mgrid[0:rows, 0:cols] + 0.5
    pts = np.c_[xx.ravel(), yy.ravel()]
    white = np.zeros(len(pts), dtype=bool)
    for _, fill, vertices in paths:
        inside = MplPath(vertices).contains_points(pts)
        white[inside] = fill == "#ffffff"
    return white.reshape(rows, cols)


def fit_frame(positions: np.ndarray, walkable: np.ndarray, y_up: bool) -> tuple[np.ndarray, float, float]:
    """The (shift x, shift y [px], rotation [rad]) minimising the mean depth [px] of the recorded
    positions in the annotation's obstacles (plus their distance outside the frame), each point's
    term capped at 30 px; returns it with the cost before (no refinement) and after."""
    depth = ndimage.distance_transform_edt(~walkable)
    rows, cols = walkable.shape

    def cost(p: np.ndarray) -> float:
        px = to_pixels(ucy_world_to_frame(p, walkable.shape, y_up), positions)
        out = np.hypot(np.maximum(0, np.maximum(-px[:, 0], px[:, 0] - cols + 1)),
                       np.maximum(0, np.maximum(-px[:, 1], px[:, 1] - rows + 1)))
        inside = depth[np.clip(px[:, 1], 0, rows - 1).astype(int), np.clip(px[:, 0], 0, cols - 1).astype(int)]
        return float(np.minimum(inside + out, 30.0).mean())

    best = None
    for x0 in (-30.0, 0.0, 30.0):
        for y0 in (-30.0, 0.0, 30.0):
            r = optimize.minimize(cost, np.array([x0, y0, 0.0]), method="Powell")
            if best is None or r.fun < best.fun:
                best = r
    assert best is not None
    return best.x, cost(np.zeros(3)), float(best.fun)


# --- raster -> polygons ---------------------------------------------------------------------------
def raster_centres(extent: tuple[float, float, float, float]) -> tuple[np.ndarray, tuple[int, int]]:
    x0, y0, x1, y1 = extent
    cols = int(round((x1 - x0) / RESOLUTION))
    rows = int(round((y1 - y0) / RESOLUTION))
    xx, yy = np.meshgrid(x0 + (np.arange(cols) + 0.5) * RESOLUTION, y0 + (np.arange(rows) + 0.5) * RESOLUTION)
    return np.stack([xx.ravel(), yy.ravel()], axis=1), (rows, cols)


def carve(obstacle: np.ndarray, centres: np.ndarray, positions: np.ndarray, starts: np.ndarray,
          ends: np.ndarray) -> int:
    """Clear (in place) the obstacle cells within :data:`CARVE_MARGIN` of a recorded position or
    step; returns how many were cleared."""
    length = np.linalg.norm(ends - starts, axis=1)
    n = np.maximum(1, np.ceil(length / (RESOLUTION / 2)).astype(int))
    idx = np.repeat(np.arange(len(starts)), n)
    frac = np.concatenate([np.arange(k) / k for k in n])
    samples = np.concatenate([positions, starts[idx] + frac[:, None] * (ends - starts)[idx]])
    tree = spatial.cKDTree(samples)
    flat = obstacle.reshape(-1)
    cells = np.flatnonzero(flat)
    d, _ = tree.query(centres[cells], distance_upper_bound=CARVE_MARGIN)
    cleared = cells[np.isfinite(d)]
    flat[cleared] = False
    return len(cleared)


def simplify(ring: np.ndarray, tolerance: float) -> np.ndarray:
    """Douglas-Peucker on a closed ring (first vertex repeated last on input and dropped on output)."""
    keep = np.zeros(len(ring), dtype=bool)
    keep[0] = keep[-1] = True
    far = int(np.argmax(np.linalg.norm(ring - ring[0], axis=1)))
    keep[far] = True
    stack = [(0, far), (far, len(ring) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = ring[i], ring[j]
        d = b - a
        seg = ring[i + 1:j] - a
        norm = np.hypot(d[0], d[1])
        dist = np.abs(seg[:, 0] * d[1] - seg[:, 1] * d[0]) / norm if norm > 0 else np.linalg.norm(seg, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return ring[keep][:-1]


def trace(obstacle: np.ndarray, extent: tuple[float, float, float, float]) -> list[np.ndarray]:
    """Closed boundary rings [m] of the obstacle raster (rows along y), simplified."""
    rows, cols = obstacle.shape
    z = np.zeros((rows + 2, cols + 2))
    z[1:-1, 1:-1] = obstacle
    x = extent[0] + (np.arange(cols + 2) - 0.5) * RESOLUTION
    y = extent[1] + (np.arange(rows + 2) - 0.5) * RESOLUTION
    gen = contourpy.contour_generator(x, y, z, line_type=contourpy.LineType.Separate)
    rings = []
    for line in gen.lines(0.5):
        if len(line) < 4:
            continue
        ring = simplify(np.asarray(line), SIMPLIFY_TOLERANCE)
        x, y = ring[:, 0], ring[:, 1]
        area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        if len(ring) >= 3 and area >= MIN_AREA:
            rings.append(np.round(ring, 3))
    return rings


def violations(scene_map: SceneMap, positions: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> dict:
    """Recorded positions inside an obstacle and recorded steps crossing a boundary."""
    inside = sum(int(scene_map.contains(positions[i:i + 2000]).sum()) for i in range(0, len(positions), 2000))
    crossing = sum(int(scene_map.crosses(starts[i:i + 2000], ends[i:i + 2000]).sum())
                   for i in range(0, len(starts), 2000))
    return {"positions_inside": inside, "steps_crossing": crossing,
            "positions": int(len(positions)), "steps": int(len(starts))}


# --- one scene --------------------------------------------------------------------------------------
def derive(scene: str) -> dict:
    folder = SOURCES[scene]
    positions, starts, ends = recorded_tracks(scene)
    extent = extent_of(positions)
    centres, shape = raster_centres(extent)
    frame = np.asarray(Image.open(data_path(f"scene_maps/{folder}/reference.png")))
    info: dict = {"scene": scene, "recordings": list(SCENE_RECORDINGS[scene]), "extent": list(extent)}
    if scene in ("eth", "hotel"):
        matrix = eth_world_to_frame(folder)
        source = np.asarray(Image.open(data_path(f"scene_maps/{folder}/map.png"))) > 127
        info["sources"] = [f"scene_maps/{folder}/map.png", f"scene_maps/{folder}/H.txt"]
        info["transform"] = ("world [m] -> map.png / reference.png pixels (x right, y down): the inverse "
                             "of H.txt (which takes image (row, column) to world), row and column swapped")
        blocked = source
    else:
        paths, _ = svg_paths(data_path(f"scene_maps/{folder}/annotated.svg"))
        edit = HAND_EDITS.get(scene)
        if edit:
            paths = [(i, "#ffffff" if i in edit["walkable"] else f, v) for i, f, v in paths]
            info["hand_edits"] = {"svg_paths_made_walkable": edit["walkable"], "reason": edit["reason"]}
        walkable = walkable_mask(paths, frame.shape[:2])
        fits = {y_up: fit_frame(positions, walkable, y_up) for y_up in (True, False)}
        y_up = min(fits, key=lambda k: fits[k][2])
        params, cost_before, cost_after = fits[y_up]
        matrix = ucy_world_to_frame(params, frame.shape[:2], y_up)
        info["sources"] = [f"scene_maps/{folder}/annotated.svg", UCY_HOMOGRAPHY]
        info["transform"] = ("world [m] -> annotated.svg / reference.png pixels (x right, y down): the "
                             "inverse of students03/H.txt (centred pixels, y up or down: the better fit), "
                             "rotated and shifted by the fit (mean depth of the recorded positions in the "
                             "annotated obstacles)")
        info["fit"] = {"shift_px": [round(float(params[0]), 2), round(float(params[1]), 2)],
                       "rotation_rad": round(float(params[2]), 4), "pixel_y_up": y_up,
                       "cost_px_other_y": round(fits[not y_up][2], 3),
                       "cost_px_unrefined": round(cost_before, 3), "cost_px_fitted": round(cost_after, 3)}
        info["unused"] = "map.xml and static.txt: another annotator's frame (map.xml spans x -7..6 m)"
        blocked = ~walkable  # whatever the annotation does not mark walkable, inside the frame
    info["world_to_frame"] = np.round(matrix / matrix[2, 2], 9).tolist()
    px = to_pixels(matrix, centres)
    rows, cols = blocked.shape
    inframe = (px[:, 0] >= 0) & (px[:, 0] < cols) & (px[:, 1] >= 0) & (px[:, 1] < rows)
    obstacle = np.zeros(len(centres), dtype=bool)
    obstacle[inframe] = blocked[px[inframe, 1].astype(int), px[inframe, 0].astype(int)]
    obstacle = obstacle.reshape(shape)
    raw = SceneMap(scene, tuple(trace(obstacle, extent)), extent)
    before = violations(raw, positions, starts, ends)
    cleared = carve(obstacle, centres, positions, starts, ends)
    rings = trace(obstacle, extent)
    info["correction"] = {
        "carve_margin_m": CARVE_MARGIN,
        "what": "obstacle cells within the margin of a recorded position or step cleared (people "
                "walked there), then the boundaries retraced",
        "area_cleared_m2": round(cleared * RESOLUTION**2, 2),
        "obstacle_area_m2_before": round(float(obstacle.sum() + cleared) * RESOLUTION**2, 2),
    }
    final = SceneMap(scene, tuple(rings), extent)
    after = violations(final, positions, starts, ends)
    info["violations_before"] = before
    info["violations_after"] = after
    info["resolution_m"] = RESOLUTION
    info["simplify_tolerance_m"] = SIMPLIFY_TOLERANCE
    write_map(info, rings)
    overlay(scene, frame, matrix, final, positions)
    return info


def write_map(info: dict, rings: list[np.ndarray]) -> None:
    OUT_MAPS.mkdir(parents=True, exist_ok=True)
    head = ("# Static obstacles of the scene in the trajectory frame [m]: written by "
            "experiments/scene_maps.py (do not edit by hand; rerun it).\n")
    body = yaml.safe_dump(info, sort_keys=False, width=100)
    polys = "polygons:  # closed rings of (x, y) [m]; inside = inside an odd number of rings\n" + "".join(
        "  - [" + ", ".join(f"[{x:.3f}, {y:.3f}]" for x, y in ring) + "]\n" for ring in rings)
    (OUT_MAPS / f"{info['scene']}.yaml").write_text(head + body + polys)


def overlay(
    scene: str, frame: np.ndarray, matrix: np.ndarray, scene_map: SceneMap, positions: np.ndarray
) -> None:
    """The camera frame, the map's obstacles and the recorded positions, in the frame's pixels."""
    OUT_IMAGES.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(frame.shape[1] / 100, frame.shape[0] / 100), dpi=60)
    ax.imshow(frame)
    for ring in scene_map.polygons:
        p = to_pixels(matrix, ring)
        ax.fill(p[:, 0], p[:, 1], fc=(1.0, 0.2, 0.2, 0.45), ec="red", lw=1.0)
    p = to_pixels(matrix, positions)
    ax.plot(p[:, 0], p[:, 1], ".", color="cyan", ms=0.8, alpha=0.5)
    ax.set_xlim(0, frame.shape[1])
    ax.set_ylim(frame.shape[0], 0)
    ax.set_axis_off()
    ax.set_title(f"{scene}: recorded positions (cyan) over the map's obstacles (red)", fontsize=8)
    fig.savefig(OUT_IMAGES / f"{scene}.png", bbox_inches="tight")
    plt.close(fig)


def check(scene: str) -> dict:
    """The violations of the committed map of ``scene``."""
    path = OUT_MAPS / f"{scene}.yaml"
    positions, starts, ends = recorded_tracks(scene)
    return violations(parse_map(path.read_text(), str(path)), positions, starts, ends)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=list(SOURCES), choices=list(SOURCES))
    parser.add_argument("--check", action="store_true", help="only recount the committed maps' violations")
    args = parser.parse_args()
    for scene in args.scenes:
        if args.check:
            print(scene, check(scene))
            continue
        info = derive(scene)
        print(scene, "before:", info["violations_before"], "after:", info["violations_after"],
              "fit:", info.get("fit"), "correction:", info["correction"], flush=True)
    if not args.check:
        load_map.cache_clear()
        write_table()


def write_table() -> None:
    """Put :func:`crowdenv.maps.maps_table` between the markers of ``docs/environment.md``."""
    text = DOC.read_text()
    head, rest = text.split(BEGIN, 1)
    marker, _, tail = rest.partition("\n")
    _, _, after = tail.partition(END)
    DOC.write_text(f"{head}{BEGIN}{marker}\n{maps_table()}\n{END}{after}")


if __name__ == "__main__":
    main()
