"""The privileged planner: the MPC of :mod:`agents.planners.mpc` on the true future of everyone.

An **upper bound**, never a policy a robot could run: it reads the replay through a handle to the
env (``env.unwrapped.world.replay``), not the observation, and so knows the recorded positions
of every pedestrian over the horizon, including people outside the sensing range or the K
observed and people who have not appeared yet (their knots are valid only while their track is
present; the simulator moves them linearly between annotation frames, as the contact check
assumes, so the check is exact for the replay).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from agents.planners.mpc import MpcParams, MpcPlanner
from crowdenv.data.trajectories import ANNOTATION_DT
from crowdenv.envs.observation import rotation

RANGE = 15.0  # [m] pedestrians farther than this from the robot at every knot are ignored
#: the MPC's own settings: privileged and ``mpc:ground_truth`` differ only in whom they know about
#: (a second stage, ``MpcParams(second_speeds=...)``, gave the same 0.993 success on 300 ETH
#: training-window episodes)
PRIVILEGED_PARAMS = MpcParams()


class PrivilegedPolicy:
    """SB3-style ``predict``; the observation is ignored (only its batch shape is looked at)."""

    label = "privileged (upper bound)"

    def __init__(self, env: gym.Env, params: MpcParams | None = None) -> None:
        self.env = env.unwrapped
        cfg = self.env.cfg
        if cfg.robot.kinematics != "holonomic":
            raise ValueError("PrivilegedPolicy: robot.kinematics must be 'holonomic'")
        if abs(cfg.control_period - ANNOTATION_DT) > 1e-9:
            raise ValueError(f"PrivilegedPolicy: control_period must be {ANNOTATION_DT} s")
        self.cfg = cfg
        self.planner = MpcPlanner(
            params or PRIVILEGED_PARAMS, cfg.robot.radius, cfg.pedestrian_radius, cfg.robot.max_speed
        )

    def future_knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(goal (2,), knots (n, T+1, 1, 2), valid (n, T+1)) in the robot frame [m], from the replay."""
        world = self.env.world
        replay = world.replay
        k = int(round(world.time / ANNOTATION_DT))
        if abs(world.time - k * ANNOTATION_DT) > 1e-6:
            raise RuntimeError(f"PrivilegedPolicy: called between annotation frames (t = {world.time} s)")
        steps = np.arange(k, k + self.planner.params.horizon_steps + 1)
        inside = steps < replay.num_steps
        steps = np.minimum(steps, replay.num_steps - 1)
        present = replay.present[steps] & inside[:, None]  # (T+1, P)
        origin = world.robot_position
        goal = self.env.goal
        rot = rotation(math.atan2(goal[1] - origin[1], goal[0] - origin[0]))
        pos = np.where(present[..., None], replay.positions[steps], np.inf)  # (T+1, P, 2)
        near = (np.linalg.norm(pos - origin, axis=2) < RANGE).any(axis=0)  # (P,)
        cols = np.flatnonzero(near)
        there = present[:, cols]  # (T+1, n)
        rel = np.where(there[..., None], (replay.positions[steps][:, cols] - origin) @ rot, 0.0)
        knots = rel.transpose(1, 0, 2)[:, :, None, :]  # (n, T+1, 1, 2)
        return (goal - origin) @ rot, np.ascontiguousarray(knots), np.ascontiguousarray(there.T)

    def _blocked(self, paths: np.ndarray) -> np.ndarray:
        """(C,) bool: the robot-frame ``paths`` (C, n, 2) [m] bring the robot onto a map obstacle
        (the exact map: closer than its radius plus the safety margin to a boundary, or across one)."""
        scene_map = self.env.map_checks.map
        origin = self.env.world.robot_position
        goal = self.env.goal
        rot = rotation(math.atan2(goal[1] - origin[1], goal[0] - origin[0]))
        world = paths @ rot.T + origin  # back from the planner's frame
        reach = self.cfg.robot.radius + self.planner.params.safety_margin
        gap = scene_map.distance(world.reshape(-1, 2)).reshape(world.shape[:2])
        near = gap[:, 1:] < min(reach, float(gap[:, 0].min())) - 1e-9  # no closer than it is now
        across = scene_map.crosses(world[:, 1], world[:, -1])
        return near.any(axis=1) | across

    def predict(
        self, obs: Any = None, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        goal, knots, valid = self.future_knots()
        v = self.planner.plan(goal, knots, valid, blocked=self._blocked if self.env.map_checks else None)
        return (v / self.cfg.robot.max_speed).astype(np.float32), None
