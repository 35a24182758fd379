"""Episode starts: the start-time window, and a start and goal clear of every pedestrian."""

from __future__ import annotations

import numpy as np

from crowdenv.data.trajectories import ANNOTATION_DT
from crowdenv.envs.config import ScenarioConfig
from crowdenv.envs.obstacles import MapChecks
from crowdenv.sim.replay import PedestrianReplay

WINDOW_PARTS = ("train", "eval")


def choose_window(
    cfg: ScenarioConfig, rng: np.random.Generator, part: str, recording: str | None = None
) -> tuple[str, float]:
    """(recording, start time [s]) drawn uniformly over the total length of the ``part``
    windows (optionally only those of ``recording``)."""
    if part not in WINDOW_PARTS:
        raise ValueError(f"options['window']: expected 'train' or 'eval', got {part!r}")
    windows = [w for w in getattr(cfg.windows, part) if recording in (None, w.recording)]
    if not windows:
        raise ValueError(f"options['recording']: {recording!r} has no {part} window")
    lengths = np.array([w.end - w.start for w in windows]) + 1e-6
    w = windows[int(rng.choice(len(windows), p=lengths / lengths.sum()))]
    return w.recording, float(rng.uniform(w.start, w.end))


def clear_of_pedestrians(cfg: ScenarioConfig, replay: PedestrianReplay, point: np.ndarray, k: int) -> bool:
    """Whether a robot at ``point`` [m] leaves ``sampling.clearance`` [m] to everyone at step ``k``."""
    present = replay.present[k]
    if not present.any():
        return True
    d = np.linalg.norm(replay.positions[k, present] - point, axis=1)
    gap = cfg.robot.radius + cfg.pedestrian_radius + cfg.sampling.clearance
    return bool((d >= gap).all())


def arrival_points(cfg: ScenarioConfig, replay: PedestrianReplay, k: int) -> np.ndarray:
    """(n, 2) [m] where the tracks that begin during an episode starting at step ``k`` begin."""
    last = k + int(round(cfg.time_limit / ANNOTATION_DT))
    first = replay.first_steps
    return replay.first_positions[(first > k) & (first <= last)]


def clear_of_arrivals(cfg: ScenarioConfig, arrivals: np.ndarray, point: np.ndarray) -> bool:
    """Whether ``point`` [m] is at least ``arrivals.start_goal_clearance`` from every arrival."""
    if not len(arrivals):
        return True
    off = arrivals - point
    return bool(((off * off).sum(axis=1) >= cfg.arrivals.start_goal_clearance**2).all())


def sample_start_goal(
    cfg: ScenarioConfig, replay: PedestrianReplay, k: int, rng: np.random.Generator,
    checks: MapChecks | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal [m] uniform in ``sampling.region``, at least ``min_start_goal_distance``
    apart and both clear of the pedestrians present at step ``k`` (and, with
    ``arrivals.start_goal_clearance`` > 0, that far from where the episode's new tracks begin).
    With the scene map (``checks``) both also keep ``robot.radius + map.obstacle_clearance``
    from every obstacle and the goal is reachable from the start at the robot's radius."""
    s = cfg.sampling
    arrivals = arrival_points(cfg, replay, k) if cfg.arrivals.start_goal_clearance > 0 else None
    lo = np.array(s.region[:2])
    hi = np.array(s.region[2:])
    for _ in range(s.max_tries):
        start = rng.uniform(lo, hi)
        goal = rng.uniform(lo, hi)
        if np.linalg.norm(goal - start) < s.min_start_goal_distance:
            continue
        if not (clear_of_pedestrians(cfg, replay, start, k) and clear_of_pedestrians(cfg, replay, goal, k)):
            continue
        if arrivals is not None and not (
            clear_of_arrivals(cfg, arrivals, start) and clear_of_arrivals(cfg, arrivals, goal)
        ):
            continue
        if checks is None or (checks.clear(start) and checks.clear(goal) and checks.reachable(start, goal)):
            return start, goal
    raise RuntimeError(
        f"no start/goal pair found in {s.max_tries} tries (sampling.region {s.region}, "
        f"min_start_goal_distance {s.min_start_goal_distance} m) at step {k}"
    )
