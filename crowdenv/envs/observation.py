"""The Dict observation: spaces and the function that fills them, all in the robot frame.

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
