"""The Dict observation: spaces and the functions that fill them, all in the robot frame.

Robot frame: origin at the robot centre, x axis along the robot's heading. For a holonomic robot
the heading is defined as the direction to its goal (CrowdNav's rotated frame), for a unicycle
it is the body's orientation. Everything is float32, finite, and clipped to the space bounds.

Every entry is a 1-D Box (what SB3's ``MultiInputPolicy`` and its env checker expect): arrays
with a logical shape such as (K, 8, 2) are flattened row-major; :func:`logical_shapes` gives the
shapes and :func:`unflatten` restores them.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from crowdenv.envs.config import ScenarioConfig
from predictor.contract import check_within

PED_FEATURES = ("dx", "dy", "vx", "vy", "radius")  # [m], [m], [m/s], [m/s], [m]
ROBOT_FEATURES = ("vx", "vy", "goal_dx", "goal_dy", "radius", "preferred_speed")


def _box(low: float, high: float, shape: tuple[int, ...]) -> spaces.Box:
    return spaces.Box(low=np.float32(low), high=np.float32(high), shape=shape, dtype=np.float32)


def logical_shapes(cfg: ScenarioConfig) -> dict[str, tuple[int, ...]]:
    """Unflattened shape of every observation entry."""
    o, p = cfg.observation, cfg.predictor
    k, h = o.max_pedestrians, o.history_steps
    shapes = {
        "robot": (len(ROBOT_FEATURES),),
        "pedestrians": (k, len(PED_FEATURES)),
        "pedestrian_mask": (k,),
        "history": (k, h, 2),
        "history_mask": (k, h),
    }
    if cfg.map.enabled:
        shapes["map"] = (cfg.map.lidar_beams,)  # range readings to obstacles [m]
    if p.type != "none":
        shapes["predictions"] = (k, p.horizon, p.num_samples, 2)
        if p.summary:
            shapes["prediction_mean"] = (k, p.horizon, 2)
            shapes["prediction_cov"] = (k, p.horizon, 3)  # var_x, cov_xy, var_y [m^2]
    return shapes


def unflatten(obs: dict[str, np.ndarray], cfg: ScenarioConfig) -> dict[str, np.ndarray]:
    """Reshape flat observation entries (optionally with leading batch dims) to their shapes."""
    out = {}
    for key, shape in logical_shapes(cfg).items():
        flat = np.asarray(obs[key])
        out[key] = flat.reshape(flat.shape[:-1] + shape)
    return out


def build_space(cfg: ScenarioConfig) -> spaces.Dict:
    """The observation space for ``cfg`` (keys in a fixed order, every entry 1-D)."""
    o = cfg.observation
    lim, vlim = o.position_limit, o.velocity_limit
    shapes = logical_shapes(cfg)
    size = {key: int(np.prod(shape)) for key, shape in shapes.items()}
    robot_low = np.array([-vlim, -vlim, -lim, -lim, 0.0, 0.0], dtype=np.float32)
    robot_high = np.array([vlim, vlim, lim, lim, 10.0, 10.0], dtype=np.float32)
    k = o.max_pedestrians
    ped_low = np.tile(np.array([-lim, -lim, -vlim, -vlim, 0.0], dtype=np.float32), k)
    ped_high = np.tile(np.array([lim, lim, vlim, vlim, 10.0], dtype=np.float32), k)
    entries: dict[str, spaces.Space] = {
        "robot": spaces.Box(robot_low, robot_high, dtype=np.float32),
        "pedestrians": spaces.Box(ped_low, ped_high, dtype=np.float32),
        "pedestrian_mask": _box(0.0, 1.0, (size["pedestrian_mask"],)),
        "history": _box(-lim, lim, (size["history"],)),
        "history_mask": _box(0.0, 1.0, (size["history_mask"],)),
    }
    if "map" in shapes:
        entries["map"] = _box(0.0, cfg.map.lidar_range, shapes["map"])
    if "predictions" in shapes:
        entries["predictions"] = _box(-lim, lim, (size["predictions"],))
    if "prediction_mean" in shapes:
        entries["prediction_mean"] = _box(-lim, lim, (size["prediction_mean"],))
        entries["prediction_cov"] = _box(-lim * lim, lim * lim, (size["prediction_cov"],))
    return spaces.Dict(entries)


def rotation(heading: float) -> np.ndarray:
    """2x2 matrix taking world-frame vectors (as row vectors, ``v @ R``) into the robot frame."""
    c, s = np.cos(heading), np.sin(heading)
    return np.array([[c, -s], [s, c]])


def clip_inplace(x: np.ndarray, limit: float) -> np.ndarray:
    """Clip to [-limit, limit] in place (plain ufuncs: np.clip's wrappers cost more here)."""
    np.minimum(x, limit, out=x)
    np.maximum(x, -limit, out=x)
    return x


def nearest_within(d2: np.ndarray, k: int, sensing_range: float) -> np.ndarray:
    """Indices of the at most ``k`` entries of squared distances ``d2`` [m^2] within
    ``sensing_range`` [m], nearest first (ties in index order)."""
    inside = np.flatnonzero(d2 <= sensing_range * sensing_range)
    if len(inside) > k:
        inside = inside[np.argpartition(d2[inside], k - 1)[:k]]
    return inside[np.argsort(d2[inside], kind="stable")]


def robot_entry(
    cfg: ScenarioConfig, velocity: np.ndarray, goal_offset: np.ndarray, rot: np.ndarray
) -> np.ndarray:
    """``robot``: velocity [m/s] and goal offset [m] (world frame, rotated by ``rot``), radius
    [m], preferred speed [m/s]."""
    o = cfg.observation
    v = velocity @ rot
    g = goal_offset @ rot
    robot = np.array([v[0], v[1], g[0], g[1], cfg.robot.radius, cfg.robot.preferred_speed], dtype=np.float32)
    clip_inplace(robot[0:2], o.velocity_limit)
    clip_inplace(robot[2:4], o.position_limit)
    return robot


def pedestrian_entries(
    cfg: ScenarioConfig,
    offsets: np.ndarray,
    hist: np.ndarray,
    hist_valid: np.ndarray,
    origin: np.ndarray,
    rot: np.ndarray,
    dt: float,
) -> dict[str, np.ndarray]:
    """``pedestrians``, ``pedestrian_mask``, ``history`` and ``history_mask`` of the n observed
    pedestrians: ``offsets`` (n, 2) [m] from the robot, ``hist`` (n, H, 2) world positions [m]
    with validity ``hist_valid`` (n, H); velocities are backward differences over ``dt`` [s]."""
    o = cfg.observation
    K, H = o.max_pedestrians, o.history_steps
    lim = o.position_limit
    n = len(offsets)
    vel = (hist[:, -1] - hist[:, -2]) / dt
    peds = np.zeros((K, len(PED_FEATURES)), dtype=np.float32)
    peds[:n, 0:2] = offsets @ rot
    peds[:n, 2:4] = clip_inplace(vel @ rot, o.velocity_limit)
    peds[:n, 4] = cfg.pedestrian_radius
    mask = np.zeros(K, dtype=np.float32)
    mask[:n] = 1.0
    history = np.zeros((K, H, 2), dtype=np.float32)
    history[:n] = (hist - origin) @ rot
    history_mask = np.zeros((K, H), dtype=np.float32)
    history_mask[:n] = hist_valid
    return {
        "pedestrians": clip_inplace(peds, lim).reshape(-1),
        "pedestrian_mask": mask,
        "history": clip_inplace(history, lim).reshape(-1),
        "history_mask": history_mask.reshape(-1),
    }


def forecast_entries(
    cfg: ScenarioConfig, samples: np.ndarray, origin: np.ndarray, rot: np.ndarray,
    checked: str | None = None,
) -> dict[str, np.ndarray]:
    """``predictions`` (and with ``predictor.summary`` the per-step sample mean and covariance)
    from the n observed pedestrians' world-frame ``samples`` (n, T, S, 2) [m].

    ``checked``: the name of a plug-in forecaster whose samples must lie within the clip: one
    beyond ``observation.position_limit`` is a ``ValueError`` naming it instead of clipped."""
    o, p = cfg.observation, cfg.predictor
    lim = o.position_limit
    n = len(samples)
    pred = np.zeros((o.max_pedestrians, p.horizon, p.num_samples, 2), dtype=np.float32)
    pred[:n] = (samples - origin.astype(np.float32)) @ rot.astype(np.float32)
    if checked is not None:
        check_within(pred[:n], lim, checked)
    pred = clip_inplace(pred, lim)
    out = {"predictions": pred.reshape(-1)}
    if p.summary:
        mean = pred.mean(axis=2)
        dev = pred - mean[:, :, None, :]
        cov = np.stack(
            [
                (dev[..., 0] ** 2).mean(axis=2),
                (dev[..., 0] * dev[..., 1]).mean(axis=2),
                (dev[..., 1] ** 2).mean(axis=2),
            ],
            axis=-1,
        )
        out["prediction_mean"] = mean.reshape(-1)
        out["prediction_cov"] = clip_inplace(cov, lim * lim).reshape(-1)
    return out
