"""CrowdNav-<Scene>-v0: a robot crossing the recorded ETH/UCY pedestrians."""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crowdenv.data.catalog import load_recording
from crowdenv.data.trajectories import ANNOTATION_DT
from crowdenv.envs.attribution import classify, contact_order, episode_flags, track_age
from crowdenv.envs.config import PredictorConfig, ScenarioConfig, is_builtin_predictor, load_scenario
from crowdenv.envs.episode import EpisodeStats
from crowdenv.envs.forecast_metrics import OnlineForecastMetrics
from crowdenv.envs.forecasts import Forecaster, GroundTruthForecaster, make_forecaster
from crowdenv.envs.observation import (
    build_space,
    forecast_entries,
    nearest_within,
    pedestrian_entries,
    robot_entry,
    rotation,
)
from crowdenv.envs.obstacles import MapChecks
from crowdenv.envs.reward import step_reward
from crowdenv.envs.sampling import choose_window, sample_start_goal
from crowdenv.envs.social_metrics import SocialStats
from crowdenv.sim.avoidance import AvoidanceParams
from crowdenv.sim.replay import PedestrianReplay
from crowdenv.sim.world import CrowdWorld
from predictor.history import OBS_LEN

RESET_OPTIONS = ("window", "recording", "start_time", "start", "goal")
#: env id version -> the config layer it puts under ``config`` and the keyword overrides
VERSION_LAYERS: dict[int, dict[str, Any]] = {0: {}, 1: {"map": {"enabled": True}}}


class _Outcome(NamedTuple):
    """What a step's physics decided, carried from :meth:`CrowdNavEnv._advance` to
    :meth:`CrowdNavEnv._conclude`."""

    before: np.ndarray  # [m] robot position before the step
    after: np.ndarray  # [m] and after it
    ordered: list[Any]  # the step's contact states, in contact order
    collision_kind: str | None
    terminated: bool
    truncated: bool
    success: bool
    out_of_bounds: bool
    goal_distance: float  # [m] centre to goal after the step


@cache
def _replay(name: str) -> PedestrianReplay:
    return PedestrianReplay.from_recording(load_recording(name))


class CrowdNavEnv(gym.Env):
    """Navigate a robot to its goal through a replayed ETH/UCY crowd.

    ## Description
    Pedestrians follow their recorded tracks exactly (they do not react to the robot); with
    ``pedestrians={"model": "reactive"}`` those near the robot avoid it and rejoin their tracks
    (:class:`crowdenv.sim.world.CrowdWorld`), and the observation, forecasts and online metrics
    use where they actually are. Each
    episode starts at a random time inside the scenario's training (or evaluation) windows, with
    a start and a goal drawn in the scene's busy region at least 8 m apart, clear of everyone.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, scaled to the robot's limits and clipped. Holonomic (default):
    a velocity (vx, vy) in the robot frame times ``max_speed`` [m/s], its norm capped at
    ``max_speed``. Unicycle: (forward speed times ``max_speed`` [m/s], turn rate times
    ``max_angular_speed`` [rad/s]). NaN/inf or a wrong shape raise ``ValueError``.

    ## Observation Space
    A ``Dict`` of 1-D float32 Boxes in the robot frame (see :mod:`crowdenv.envs.observation`):

    | key | logical shape | content |
    |---|---|---|
    | robot | (6,) | vx, vy [m/s], goal dx, dy [m], radius [m], preferred speed [m/s] |
    | pedestrians | (K, 5) | K nearest within sensing range: dx, dy [m], vx, vy [m/s], radius [m] |
    | pedestrian_mask | (K,) | 1 for a real pedestrian, 0 for padding |
    | history | (K, 8, 2) | their positions over the last 2.8 s, 0.4 s apart, current last [m] |
    | history_mask | (K, 8) | 1 where observed, 0 where padded (by the earliest observed position) |
    | predictions | (K, 12, S, 2) | S forecast samples per future step, 0.4 s apart [m] |
    | map | (B,) | -v1: range to the nearest obstacle along B beams, capped [m] |

    The ``map`` entry (``map.enabled``; B = ``map.lidar_beams``) is a 2-D lidar over the scene
    map only (not the people): beam i at ``2 pi i / B`` from the robot frame's x axis, each
    reading capped at ``map.lidar_range``.

    Pedestrian velocities are backward differences over 0.4 s (what a robot could observe).

    ## Rewards
    CrowdNav-style, constants in the scenario file: ``success`` (+1) on reaching the goal,
    ``collision`` (-0.25) on contact, ``out_of_bounds`` (-0.25) on leaving the scene; otherwise
    ``(d_min - 0.2) * 0.5 * dt`` when the nearest pedestrian surface is closer than 0.2 m; plus
    ``progress * (previous goal distance - goal distance)`` every step (potential-based shaping).

    ## Episode End
    Terminated on success (the robot's path passes within its radius of the goal), collision
    (pymunk contact with a pedestrian, a wall or a map obstacle: kind ``obstacle``) or leaving
    the bounds; truncated at the time
    limit (40 s). ``info`` flags why (``is_success``, ``collision``, ``timeout``,
    ``out_of_bounds``); the final step's ``info["episode_metrics"]`` summarises the episode.

    ## Version History
    * v0: initial release.
    * v1: the scene's static obstacles (``map.enabled``): in the simulator, the start and goal
      sampling and the observation's ``map`` entry; a contact is a collision of kind ``obstacle``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        scene: str = "eth",
        render_mode: str | None = None,
        config: dict[str, Any] | None = None,
        version: int = 0,
        **overrides: Any,
    ) -> None:
        """The id ``version``'s layer (:data:`VERSION_LAYERS`), then ``config``, then the keyword
        ``overrides`` are deep-merged onto the scene's scenario (one rule, later wins;
        ``predictor="none"`` is short for ``predictor={"type": "none"}`` in both)."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        if version not in VERSION_LAYERS:
            raise ValueError(f"version: expected one of {sorted(VERSION_LAYERS)}, got {version!r}")
        self.cfg: ScenarioConfig = load_scenario(scene, VERSION_LAYERS[version], config, overrides)
        self.render_mode = render_mode
        self.observation_space = build_space(self.cfg)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.forecaster = make_forecaster(self.cfg.predictor, self.cfg.scene)
        # a plug-in's samples must lie within the observation's clip (built-ins are trusted)
        self._checked_forecaster = (
            None if is_builtin_predictor(self.cfg.predictor.type) else self.cfg.predictor.type)
        self._online = (
            OnlineForecastMetrics(
                self.cfg.predictor.horizon, max_components=self.cfg.predictor.online_max_components
            )
            if self.forecaster is not None and self.cfg.predictor.online_metrics
            else None
        )
        self._online_step = -1
        self._worlds: dict[str, CrowdWorld] = {}
        self._map_checks: dict[str, MapChecks] = {}  # per recording (its extent)
        self.map_checks: MapChecks | None = None  # the current recording's, with map.enabled
        self.world: CrowdWorld | None = None
        self.goal = np.zeros(2)
        self._stats = EpisodeStats(self.cfg.intrusion_distance)
        self._social = SocialStats()
        self._scene_step = -1
        self._forecast = np.zeros((0, self.cfg.predictor.horizon, 1, 2), dtype=np.float32)
        self._steps = 0
        self._done = True
        self._forecast_rng = np.random.default_rng(0)

    # --- set-up ----------------------------------------------------------------------------
    def _avoidance(self) -> AvoidanceParams | None:
        p = self.cfg.pedestrians
        if p.model == "replay":
            return None
        return AvoidanceParams(
            interaction_radius=p.interaction_radius,
            rejoin_time=p.rejoin_time,
            max_speed=p.max_speed,
            time_horizon=p.time_horizon,
            neighbour_distance=p.neighbour_distance,
            robot_margin=p.robot_margin,
            weight=p.avoidance_weight,
            rejoin_tolerance=p.rejoin_tolerance,
            displace_arrivals=p.displace_arrivals,
        )

    def _world_for(self, recording: str) -> CrowdWorld:
        world = self._worlds.get(recording)
        if world is None:
            world = CrowdWorld(
                _replay(recording),
                robot_radius=self.cfg.robot.radius,
                pedestrian_radius=self.cfg.pedestrian_radius,
                robot_max_speed=self.cfg.robot.max_speed,
                walls=self.cfg.walls,
                reactive=self._avoidance(),
                scene_map=MapChecks.scene_map(self.cfg) if self.cfg.map.enabled else None,
            )
            ratio = self.cfg.control_period / world.substep
            if abs(ratio - round(ratio)) > 1e-6:
                raise ValueError("control_period: not a multiple of the physics substep")
            self._worlds[recording] = world
        return world

    def _bounds(self) -> tuple[float, float, float, float]:
        assert self.world is not None
        x0, y0, x1, y1 = self.world.replay.bounds
        m = self.cfg.bounds_margin
        return x0 - m, y0 - m, x1 + m, y1 + m

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode. ``options``: ``window`` ("train"/"eval"), ``recording``,
        ``start_time`` [s], ``start`` and ``goal`` (x, y) [m]."""
        self._begin(seed, options)
        self._refresh_forecast()
        return self._observe(), self._info(False, False, False, False)

    def _begin(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """``reset`` up to the forecast: the episode's world, robot and bookkeeping (the
        forecast of the first scene is :meth:`_refresh_forecast`'s, left to the caller)."""
        super().reset(seed=seed)
        options = dict(options or {})
        for key in options:
            if key not in RESET_OPTIONS:
                raise ValueError(f"unknown reset option {key!r}; expected one of {RESET_OPTIONS}")
        recording, t0 = choose_window(
            self.cfg, self.np_random, options.get("window", self.cfg.window), options.get("recording")
        )
        if "start_time" in options:
            t0 = float(options["start_time"])
        self.world = self._world_for(recording)
        self.map_checks = self._checks_for(recording) if self.cfg.map.enabled else None
        k0 = int(round(t0 / ANNOTATION_DT))
        if not 0 <= k0 < self.world.replay.num_steps - 1:
            raise ValueError(f"options['start_time']: {t0} s is outside recording {recording!r}")
        start, goal = sample_start_goal(self.cfg, self.world.replay, k0, self.np_random, self.map_checks)
        if "start" in options:
            start = self._point(options["start"], "start")
        if "goal" in options:
            goal = self._point(options["goal"], "goal")
        self.goal = goal
        self._start = start
        d = goal - start
        self.world.reset(k0, (float(start[0]), float(start[1])), math.atan2(d[1], d[0]))
        self._t0 = self.world.time
        # the forecaster's noise comes from its own generator, derived from np_random
        self._forecast_rng = np.random.default_rng(self.np_random.integers(2**63))
        if self._online is not None:
            self._online.reset(int(self.np_random.integers(2**31)))
        self._online_step = -1
        self._stats = EpisodeStats(self.cfg.intrusion_distance)
        self._social = SocialStats()
        self._intangible_contacts = 0
        self._deviation_max = 0.0  # [m] largest distance of a pedestrian from its recording
        self._deviation_sum = 0.0  # [m] over (step, deviated pedestrian) pairs
        self._deviation_count = 0
        self._steps = 0
        self._done = False
        self._goal_distance = float(np.linalg.norm(d))
        self._scene_step = -1
        self._update_now()
        self._path: list[np.ndarray] = [self.world.robot_position]

    def _checks_for(self, recording: str) -> MapChecks:
        checks = self._map_checks.get(recording)
        if checks is None:
            checks = self._map_checks[recording] = MapChecks(self.cfg, self._bounds())
        return checks

    def _point(self, value: Any, name: str) -> np.ndarray:
        """An explicit start or goal: a finite (x, y) [m] inside the scene's bounds and, with the
        map, outside every obstacle (else ``ValueError`` naming the point and the reason)."""
        p = np.asarray(value, dtype=np.float64)
        if p.shape != (2,) or not np.isfinite(p).all():
            raise ValueError(f"options[{name!r}]: expected a finite (x, y) in metres, got {value!r}")
        x0, y0, x1, y1 = self._bounds()
        if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
            raise ValueError(f"options[{name!r}]: {p.tolist()} is outside the scene's extent "
                             f"[{x0:.2f}, {y0:.2f}, {x1:.2f}, {y1:.2f}] m")
        reason = self.map_checks.why_not(p) if self.map_checks is not None else None
        if reason is not None:
            raise ValueError(f"options[{name!r}]: {p.tolist()}: {reason}")
        return p

    # --- dynamics --------------------------------------------------------------------------
    def _heading(self) -> float:
        """[rad] the robot frame's x axis: body angle (unicycle) or direction to the goal."""
        assert self.world is not None
        if self.cfg.robot.kinematics == "unicycle":
            return float(self.world.robot.angle)
        p = self.world.robot.position
        return math.atan2(self.goal[1] - p.y, self.goal[0] - p.x)

    def _check_action(self, action: Any) -> np.ndarray:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be numeric with shape (2,), got {action!r}") from None
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return np.minimum(np.maximum(a, -1.0), 1.0)

    def step(
        self, action: Any
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        outcome = self._advance(action)
        self._refresh_forecast()
        self._update_online(score=True)
        return self._conclude(outcome)

    def _advance(self, action: Any) -> _Outcome:
        """``step`` up to the forecast: the action, the physics, the episode's end and the
        current scene (its forecast is :meth:`_refresh_forecast`'s, left to the caller)."""
        if self.world is None or self._done:
            raise RuntimeError("call reset() before step() (the episode has ended)")
        a = self._check_action(action)
        world, robot, cfg = self.world, self.cfg.robot, self.cfg
        before = self._origin
        heading = self._heading()
        if robot.kinematics == "holonomic":
            v = a * robot.max_speed
            speed = math.hypot(v[0], v[1])
            if speed > robot.max_speed:
                v *= robot.max_speed / speed
            c, s = math.cos(heading), math.sin(heading)
            world.command(c * v[0] - s * v[1], s * v[0] + c * v[1])
            contacts = world.advance(cfg.control_period)
        else:
            world.command(0.0, 0.0, float(a[1]) * robot.max_angular_speed)
            contacts = world.advance(cfg.control_period, unicycle_speed=float(a[0]) * robot.max_speed)
        after = world.robot_position
        self._steps += 1
        self._path.append(after)

        collision_kind = None
        if contacts.wall:  # a map obstacle (-v1), or a configured wall: the robot's fault (v0)
            collision_kind = "obstacle" if self.map_checks is not None else "robot"
        intangible = self.cfg.arrivals.intangible_time
        ordered = sorted(contacts.states, key=contact_order)  # not pymunk's history-dependent order
        for state in ordered:
            if intangible > 0 and track_age(world.replay, state.column, state.time) <= intangible + 1e-9:
                self._intangible_contacts += 1  # counted, not a collision
                continue
            if collision_kind is None:
                collision_kind = classify(world.replay, state)
        collision = collision_kind is not None
        success = _segment_point_distance(before, after, self.goal) <= robot.radius
        x0, y0, x1, y1 = self._bounds()
        out_of_bounds = not (x0 <= after[0] <= x1 and y0 <= after[1] <= y1)
        terminated = collision or success or out_of_bounds
        truncated = not terminated and self._steps >= cfg.max_steps
        success = success and not collision

        goal_distance = math.hypot(self.goal[0] - after[0], self.goal[1] - after[1])
        self._update_now(after)
        self._done = terminated or truncated
        return _Outcome(before, after, ordered, collision_kind, terminated, truncated, success,
                        out_of_bounds, goal_distance)

    def _update_online(self, score: bool) -> None:
        """The online metrics after a step: reveal the futures now known (and at the episode's
        end drop the rest); ``score`` False leaves the scoring of what matured to the caller
        (:func:`crowdenv.envs.forecast_metrics.score_together`)."""
        if self._online is None:
            return
        assert self.world is not None
        self._online.reveal(self._now_step, self.world.track, score=score)
        if self._done:
            self._online.finish(score=score)

    def _conclude(
        self, outcome: _Outcome
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """``step`` after the forecast and the online metrics: reward, info and observation."""
        assert self.world is not None
        world, cfg = self.world, self.cfg
        before, after, ordered = outcome.before, outcome.after, outcome.ordered
        collision_kind, terminated, truncated = (
            outcome.collision_kind, outcome.terminated, outcome.truncated)
        success, out_of_bounds, goal_distance = (
            outcome.success, outcome.out_of_bounds, outcome.goal_distance)
        collision = collision_kind is not None
        self._stats.record(math.hypot(after[0] - before[0], after[1] - before[1]), self._nearest)
        self._social.record(
            after, world.robot_velocity, self._now_pos, world.pedestrian_velocities(self._now_cols),
            cfg.robot.radius + cfg.pedestrian_radius, self._nearest,
        )
        reward = step_reward(
            cfg.reward,
            progress=self._goal_distance - goal_distance,
            collision=collision,
            success=success,
            out_of_bounds=out_of_bounds,
            nearest=self._nearest,
            dt=cfg.control_period,
        )
        self._goal_distance = goal_distance

        info = self._info(success, collision, truncated, out_of_bounds)
        if ordered:
            replay = world.replay
            info["collided_with"] = [int(replay.ped_ids[state.column]) for state in ordered]
        if collision:
            # "robot", "pedestrian", "just_appeared" or "obstacle" (a wall or map obstacle)
            info["collision_kind"] = collision_kind
        if self._done:
            info["episode_metrics"] = self._stats.summary(
                success=success,
                collision=collision,
                timeout=truncated,
                out_of_bounds=out_of_bounds and not collision,
                elapsed=world.time - self._t0,
            )
            metrics = info["episode_metrics"]
            metrics.update(episode_flags(collision_kind))
            if self.map_checks is not None:
                metrics["collision_obstacle"] = float(collision_kind == "obstacle")
            metrics["intangible_contacts"] = float(self._intangible_contacts)
            metrics.update(
                self._social.summary(
                    np.array(self._path), self._start, self.goal, success, cfg.control_period
                )
            )
            if world.reactive is not None:
                metrics["deviation_max"] = self._deviation_max
                metrics["deviation_mean"] = (
                    self._deviation_sum / self._deviation_count if self._deviation_count else 0.0
                )
            if self._online is not None:
                metrics.update(self._online.values())
        return self._observe(), float(reward), terminated, truncated, info

    def _info(self, success: bool, collision: bool, timeout: bool, oob: bool) -> dict[str, Any]:
        assert self.world is not None
        info = {
            "is_success": bool(success),
            "collision": bool(collision),
            "timeout": bool(timeout),
            "out_of_bounds": bool(oob),
            "min_distance": self._nearest,  # [m] surface to nearest pedestrian (inf if none)
            "goal_distance": self._goal_distance,  # [m] centre to goal
            "time": self.world.time,  # [s] in the recording
        }
        if self._online is not None:
            info.update(self._online.values())  # running forecast metrics of this episode
        if self.world.reactive is not None:
            info["deviation_max"] = self._now_deviation  # [m] farthest pedestrian from its recording
            info["simulated_pedestrians"] = int(self.world.simulated.sum())
        return info

    # --- observation -----------------------------------------------------------------------
    def _update_now(self, robot_position: np.ndarray | None = None) -> None:
        """Cache who is where at the current time, and the nearest surface distance [m]."""
        assert self.world is not None
        self._origin = self.world.robot_position if robot_position is None else robot_position
        self._now_cols, self._now_pos = self.world.track.state_at(self.world.time)
        if self.world.reactive is not None:
            self._record_deviation()
        rel = self._now_pos - self._origin
        self._now_d2 = np.einsum("ij,ij->i", rel, rel)
        if len(rel) == 0:
            self._nearest = math.inf
        else:
            gap = self.cfg.robot.radius + self.cfg.pedestrian_radius
            self._nearest = float(math.sqrt(self._now_d2.min()) - gap)
        self._now_step = int(math.floor(self.world.time / ANNOTATION_DT + 1e-9))

    @property
    def _forecast_due(self) -> bool:
        """Whether the current scene has no forecast yet (a new annotation step)."""
        return self.forecaster is not None and self._now_step != self._scene_step

    def _refresh_forecast(self) -> None:
        """Forecast the current scene if it is new (one ``predict`` call)."""
        if self._forecast_due:
            self._refresh_scene(self._now_step)

    def _record_deviation(self) -> None:
        """Reactive mode: how far everyone now present is from their recording [m] (only the
        columns the simulation has overwritten can be off it)."""
        assert self.world is not None
        moved = self.world.modified[self._now_cols]
        if not moved.any():
            self._now_deviation = 0.0
            return
        _, recorded = self.world.replay.state_at(self.world.time)
        off = self._now_pos[moved] - recorded[moved]
        dev = np.sqrt(np.einsum("ij,ij->i", off, off))
        self._now_deviation = float(dev.max())
        self._deviation_max = max(self._deviation_max, self._now_deviation)
        dev = dev[dev > self.cfg.pedestrians.rejoin_tolerance]
        self._deviation_sum += float(dev.sum())
        self._deviation_count += len(dev)

    def _refresh_scene(self, k: int) -> None:
        """Histories of everyone present at annotation step ``k``, and one batched forecast."""
        request = self._scene_request(k)
        if request is not None:
            assert self.forecaster is not None
            hist, observed = request
            self._scene_forecast(self.forecaster.predict(
                hist, self.cfg.predictor.num_samples, self._forecast_rng, observed=observed))

    def _scene_request(self, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The scene at annotation step ``k``: the forecaster's inputs (histories, observed
        frames) of everyone present, or None where no ``predict`` is needed (nobody present,
        or the ground-truth oracle: the forecast is then set here)."""
        columns = self._scene_columns(k)
        if columns is None:
            return None
        hist, self._scene_observed = self._forecaster_inputs(columns, k)
        return hist, self._scene_observed

    def _scene_columns(self, k: int) -> np.ndarray | None:
        """The replay columns of everyone present at annotation step ``k``, now the scene, or
        None where no ``predict`` is needed (nobody present, or the ground-truth oracle: the
        forecast is then set here)."""
        assert self.world is not None and self.forecaster is not None
        replay = self.world.track  # where everyone actually was
        columns = np.flatnonzero(replay.present[k])
        self._scene_cols = columns
        self._scene_step = k
        p = self.cfg.predictor
        if len(columns) and isinstance(self.forecaster, GroundTruthForecaster):
            self._forecast = self.forecaster.from_replay(replay, columns, k, p.num_samples)
        elif len(columns):
            return columns
        else:
            self._forecast = np.zeros((0, p.horizon, p.num_samples, 2), dtype=np.float32)
        return None

    def _scene_forecast(self, samples: np.ndarray) -> None:
        """The forecaster's samples (n, T, S, 2) [m] of the scene :meth:`_scene_request` asked for."""
        assert self.world is not None
        replay, k, columns = self.world.track, self._scene_step, self._scene_cols
        p = self.cfg.predictor
        self._forecast = samples
        if p.truth_for_observed:  # the diagnostic oracle (predictor.truth_for_observed)
            told = np.isin(self._scene_observed, p.truth_for_observed)
            if told.any():
                self._forecast = np.array(self._forecast)  # the memo's arrays are read-only
                truth = GroundTruthForecaster(p.horizon).from_replay(
                    replay, columns[told], k, p.num_samples)
                if p.truth_weight < 1.0:  # each sample's error scaled by 1 - w
                    truth += np.float32(1.0 - p.truth_weight) * (self._forecast[told] - truth)
                self._forecast[told] = truth

    def _forecaster_inputs(self, columns: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """What a forecaster gets for replay ``columns`` at annotation step ``k``: histories (n,
        OBS_LEN, 2) [m] and the frames actually observed (n,). Tracks shorter than OBS_LEN frames
        are continued backwards at their first observed velocity (padding with the first position
        reads as "stood still, then walked" and doubled Social-Implicit's ADE on such agents); the
        observation's own history keeps the first-position padding and its mask."""
        assert self.world is not None
        hist, valid = self.world.track.history(columns, k, OBS_LEN, pad="extrapolate")
        return hist, valid.sum(axis=1)

    def _observed_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """The observation's pedestrians, nearest first: (indices into the present ones, their
        replay columns)."""
        o = self.cfg.observation
        chosen = nearest_within(self._now_d2, o.max_pedestrians, o.sensing_range)
        return chosen, self._now_cols[chosen]

    def ground_truth_forecast(self, cfg: ScenarioConfig | None = None) -> dict[str, np.ndarray]:
        """The observation's forecast entries (``predictions``, with ``predictor.summary`` also
        their mean and covariance) filled with the recorded futures of the pedestrians the current
        observation holds, exactly as ``predictor.type: ground_truth`` fills them, whatever this
        env's own predictor. Shaped by ``cfg`` (default this env's; e.g. one with
        ``predictor.num_samples = 1``). An oracle for experts (``agents.imitation``); never
        observed."""
        return self._entries_for_observed(
            "ground_truth_forecast", cfg,
            lambda cols, p: GroundTruthForecaster(p.horizon).from_replay(
                self.world.track, cols, self._now_step, p.num_samples))

    def observed_forecast(
        self, forecaster: Forecaster, rng: np.random.Generator, cfg: ScenarioConfig | None = None
    ) -> dict[str, np.ndarray]:
        """The observation's forecast entries as ``forecaster`` fills them for the pedestrians the
        current observation holds, from the histories the env's own forecaster gets (padded the
        same way), whatever this env's own predictor; shaped by ``cfg`` (default this env's).
        For experts that plan on other clouds than the policy sees (``agents.imitation``)."""

        def samples(cols: np.ndarray, p: PredictorConfig) -> np.ndarray:
            hist, observed = self._forecaster_inputs(cols, self._now_step)
            return forecaster.predict(hist, p.num_samples, rng, observed=observed)

        return self._entries_for_observed("observed_forecast", cfg, samples)

    def _entries_for_observed(
        self, caller: str, cfg: ScenarioConfig | None,
        samples: Callable[[np.ndarray, PredictorConfig], np.ndarray],
    ) -> dict[str, np.ndarray]:
        """Forecast entries shaped by ``cfg`` (default this env's) from ``samples(columns,
        predictor config)`` (n, T, S, 2) [m] of the observation's n >= 1 pedestrians."""
        if self.world is None:
            raise RuntimeError(f"{caller}: call reset() first")
        cfg = self.cfg if cfg is None else cfg
        p = cfg.predictor
        _, cols = self._observed_columns()
        if len(cols):
            out = samples(cols, p)
        else:
            out = np.zeros((0, p.horizon, p.num_samples, 2), dtype=np.float32)
        return forecast_entries(cfg, out, self._origin, rotation(self._heading()))

    def _observe(self) -> dict[str, np.ndarray]:
        cfg, o = self.cfg, self.cfg.observation
        origin = self._origin
        rot = rotation(self._heading())
        chosen, cols = self._observed_columns()
        hist, hist_valid = self.world.track.history(cols, self._now_step, o.history_steps)
        obs = {"robot": robot_entry(cfg, self.world.robot_velocity, self.goal - origin, rot)}
        if self.map_checks is not None:
            obs["map"] = self.map_checks.ranges(origin, self._heading())
        offsets = self._now_pos[chosen] - origin
        obs.update(pedestrian_entries(cfg, offsets, hist, hist_valid, origin, rot, ANNOTATION_DT))
        if self.forecaster is not None:
            seen = self._forecast[np.searchsorted(self._scene_cols, cols)]
            if self._online is not None and self._online_step != self._scene_step:
                # score the forecasts of the pedestrians the robot observes, once revealed
                self._online.add(self._scene_step, cols, seen)
                self._online_step = self._scene_step
            obs.update(forecast_entries(cfg, seen, origin, rot, self._checked_forecaster))
        return obs

    # --- rendering -------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """Plain arrays describing the current scene in world coordinates [m] (for drawing)."""
        assert self.world is not None
        world, replay = self.world, self.world.track
        columns, pos = self._now_cols, self._now_pos
        hist, valid = replay.history(columns, self._now_step, self.cfg.observation.history_steps)
        snap: dict[str, Any] = {
            "time": world.time,
            "bounds": self._bounds(),
            "walls": self.cfg.walls,
            "obstacles": [] if self.map_checks is None else list(self.map_checks.map.polygons),
            "robot_position": world.robot_position,
            "robot_heading": self._heading(),
            "robot_radius": self.cfg.robot.radius,
            "robot_path": np.array(self._path),
            "goal": self.goal.copy(),
            "pedestrian_ids": replay.ped_ids[columns],
            "pedestrian_positions": pos,
            "pedestrian_radius": self.cfg.pedestrian_radius,
            "histories": hist,
            "history_valid": valid,
        }
        if self.forecaster is not None:
            snap["forecast_ids"] = replay.ped_ids[self._scene_cols]
            snap["forecast"] = self._forecast
        return snap

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.world is None:
            raise RuntimeError("call reset() before render()")
        from crowdenv.rendering.topdown import draw_scene

        return draw_scene(self.snapshot())


def _segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    """Distance [m] from point ``p`` to the segment ``a``-``b``."""
    abx, aby = b[0] - a[0], b[1] - a[1]
    apx, apy = p[0] - a[0], p[1] - a[1]
    denom = abx * abx + aby * aby
    t = 0.0 if denom == 0.0 else min(1.0, max(0.0, (apx * abx + apy * aby) / denom))
    return math.hypot(a[0] + t * abx - p[0], a[1] + t * aby - p[1])
