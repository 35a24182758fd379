"""Log every step of a CrowdNav env to a rerun recording (``.rrd``).

Entity layout (all positions in world coordinates [m], 2-D):

| entity | archetype | content |
|---|---|---|
| world/bounds, world/walls, world/obstacles | LineStrips2D | bounds, walls, the map's obstacles |
| world/pedestrians | Points2D | positions, radii, a stable colour and a label per pedestrian id |
| world/histories | LineStrips2D | each pedestrian's observed last 2.8 s |
| world/predictions/t01 .. t12 | Points2D | the S forecast samples of every pedestrian for that future step |
| world/ground_truth | LineStrips2D | the true futures of the forecast made 4.8 s ago, once revealed |
| world/robot (+ /heading, /path), world/goal | Points2D, Arrows2D, LineStrips2D | the robot |
| world/collisions, events | Points2D, TextLog | where and when the robot touched someone |
| metrics/{step,prediction,episode}/* | Scalars | per step, running forecast metrics, per episode |

Timelines: ``sim_time`` (seconds of simulated time, episodes laid end to end), ``episode`` and
``step``. Open the file with ``rerun file.rrd``.
"""

from __future__ import annotations

import colorsys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from crowdenv.data.trajectories import ANNOTATION_DT


def id_colour(ped_id: int, alpha: int = 255) -> tuple[int, int, int, int]:
    """A stable, well-spread RGBA colour for a pedestrian id."""
    hue = (int(ped_id) * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.65, 0.9)
    return int(r * 255), int(g * 255), int(b * 255), alpha


class RerunRecorder(gym.Wrapper):
    """Record a CrowdNav env to ``path`` (an ``.rrd`` file) or to a given recording stream."""

    def __init__(
        self,
        env: gym.Env,
        path: str | Path | None = None,
        *,
        recording: Any = None,
        application_id: str = "crowdenv",
        max_episodes: int | None = None,
    ) -> None:
        super().__init__(env)
        import rerun as rr

        self._rr = rr
        if recording is None:
            recording = rr.RecordingStream(application_id)
            if path is None:
                raise ValueError("RerunRecorder needs a path or a recording stream")
            recording.save(str(path))
        self.rec = recording
        self.path = Path(path) if path is not None else None
        self.max_episodes = max_episodes
        self.episode = -1
        self._offset = 0.0  # [s] sim_time at which the current episode starts
        self._t0 = 0.0
        self._step = 0
        self._history: list[tuple[int, np.ndarray, np.ndarray]] = []  # (step k, ids, samples)
        self._world_paths: set[str] = set()  # scene entities logged so far (cleared on reset)

    @property
    def _active(self) -> bool:
        return self.max_episodes is None or self.episode < self.max_episodes

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        if self.episode >= 0:
            self._offset += self._last_time - self._t0 + ANNOTATION_DT
        self.episode += 1
        self._step = 0
        self._t0 = info["time"]
        self._last_time = self._t0
        self._history.clear()
        if self._active:
            self._set_time()
            for path in sorted(self._world_paths):  # the last episode's scene, entity by entity
                self.rec.log(path, self._rr.Clear(recursive=False))
            self._log_scene(info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._step += 1
        self._last_time = info["time"]
        if self._active:
            self._set_time()
            self._log_scene(info)
            self._log_step_metrics(reward, info)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self.rec.flush()
        super().close()

    # --- logging ---------------------------------------------------------------------------
    def _set_time(self) -> None:
        self.rec.set_time("sim_time", duration=self._offset + self._last_time - self._t0)
        self.rec.set_time("episode", sequence=self.episode)
        self.rec.set_time("step", sequence=self._step)

    def _world(self, path: str, data: Any) -> None:
        """Log ``data`` to the scene entity ``path`` (remembered, to be cleared on reset)."""
        self._world_paths.add(path)
        self.rec.log(path, data)

    def _log_scene(self, info: dict[str, Any]) -> None:
        rr, rec = self._rr, self.rec
        snap = self.env.unwrapped.snapshot()
        x0, y0, x1, y1 = snap["bounds"]
        self._world(
            "world/bounds",
            rr.LineStrips2D([[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]], colors=[120, 120, 120]),
        )
        if snap["walls"]:
            self._world("world/walls", rr.LineStrips2D([[[a, b], [c, d]] for a, b, c, d in snap["walls"]]))
        if snap.get("obstacles"):
            rings = [np.vstack([ring, ring[:1]]) for ring in snap["obstacles"]]
            self._world("world/obstacles", rr.LineStrips2D(rings, colors=[200, 60, 60]))
        ids = snap["pedestrian_ids"]
        colours = np.array([id_colour(i) for i in ids], dtype=np.uint8).reshape(-1, 4)
        self._world(
            "world/pedestrians",
            rr.Points2D(
                snap["pedestrian_positions"],
                radii=snap["pedestrian_radius"],
                colors=colours,
                labels=[str(int(i)) for i in ids],
            ),
        )
        strips = [h[v] for h, v in zip(snap["histories"], snap["history_valid"], strict=True)]
        self._world("world/histories", rr.LineStrips2D(strips, colors=colours, radii=0.03))
        if "forecast" in snap:
            self._log_forecast(snap)
        pos = snap["robot_position"]
        heading = snap["robot_heading"]
        self._world("world/robot", rr.Points2D([pos], radii=snap["robot_radius"], colors=[220, 60, 40]))
        self._world(
            "world/robot/heading",
            rr.Arrows2D(origins=[pos], vectors=[[0.6 * np.cos(heading), 0.6 * np.sin(heading)]]),
        )
        self._world("world/robot/path", rr.LineStrips2D([snap["robot_path"]], colors=[240, 140, 120]))
        self._world("world/goal", rr.Points2D([snap["goal"]], radii=0.2, colors=[40, 160, 60]))
        if info.get("collision"):
            self._world("world/collisions", rr.Points2D([pos], radii=0.5, colors=[255, 0, 0, 120]))
            who = info.get("collided_with", ["a wall"])
            rec.log(
                "events",
                rr.TextLog(f"collision with {who} at t={info['time']:.1f} s", level=rr.TextLogLevel.WARN),
            )

    def _log_forecast(self, snap: dict[str, Any]) -> None:
        rr = self._rr
        ids, samples = snap["forecast_ids"], snap["forecast"]  # (N,), (N, T, S, 2)
        k = int(round(snap["time"] / ANNOTATION_DT))
        if self._history and self._history[-1][0] == k:
            return
        self._history.append((k, ids, samples))
        n, horizon, s = samples.shape[:3]
        for t in range(horizon):
            alpha = int(200 - 150 * t / max(1, horizon - 1))
            colours = np.repeat(np.array([id_colour(i, alpha) for i in ids], dtype=np.uint8), s, axis=0)
            self._world(
                f"world/predictions/t{t + 1:02d}",
                rr.Points2D(samples[:, t].reshape(-1, 2), radii=0.04, colors=colours.reshape(-1, 4)),
            )
        # the forecast made one horizon ago now has its whole future revealed
        matured = [h for h in self._history if h[0] == k - horizon]
        self._history = [h for h in self._history if h[0] > k - horizon]
        if matured:
            _, old_ids, _ = matured[0]
            replay = self.env.unwrapped.world.track  # what actually happened (reactive mode too)
            cols = np.searchsorted(replay.ped_ids, old_ids)
            steps = np.arange(k - horizon + 1, k + 1)
            truth = replay.positions[steps[None, :], cols[:, None]]
            full = replay.present[steps[None, :], cols[:, None]].all(axis=1)
            self._world(
                "world/ground_truth",
                rr.LineStrips2D(list(truth[full]), colors=[0, 0, 0, 160], radii=0.03),
            )

    def _log_step_metrics(self, reward: float, info: dict[str, Any]) -> None:
        rr, rec = self._rr, self.rec
        rec.log("metrics/step/reward", rr.Scalars(float(reward)))
        if np.isfinite(info["min_distance"]):
            rec.log("metrics/step/min_distance", rr.Scalars(float(info["min_distance"])))
        rec.log("metrics/step/goal_distance", rr.Scalars(float(info["goal_distance"])))
        for key, value in info.items():
            if key.startswith("pred_") and isinstance(value, float) and np.isfinite(value):
                rec.log(f"metrics/prediction/{key[5:]}", rr.Scalars(value))
        for key, value in info.get("episode_metrics", {}).items():
            if np.isfinite(value):
                rec.log(f"metrics/episode/{key}", rr.Scalars(float(value)))
