"""The pymunk world: replayed pedestrians (kinematic circles) around a robot (dynamic circle).

In the reactive mode (``reactive=AvoidanceParams(...)``) the pedestrians near the robot are
simulated instead of replayed (:mod:`crowdenv.sim.avoidance`); everyone else replays exactly.
No Gymnasium, rendering or torch here. Contacts are detected by pymunk collision handlers on
collision types; nothing in this module draws random numbers, so a run is a pure function of its
inputs and bit-for-bit repeatable.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

from crowdenv.data.trajectories import ANNOTATION_DT
from crowdenv.maps import SceneMap
from crowdenv.sim.avoidance import AvoidanceParams, decide_interval
from crowdenv.sim.replay import PedestrianReplay

ROBOT, PEDESTRIAN, WALL = 1, 2, 3  # pymunk collision types


@dataclass(frozen=True)
class ContactState:
    """The two bodies when a robot-pedestrian contact began (world frame)."""

    column: int  # replay column of the pedestrian
    time: float  # [s] in the recording
    robot_position: tuple[float, float]  # [m]
    robot_velocity: tuple[float, float]  # [m/s]
    pedestrian_position: tuple[float, float]  # [m]
    pedestrian_velocity: tuple[float, float]  # [m/s]


@dataclass
class Contacts:
    """Contacts that began during the last :meth:`CrowdWorld.advance` call."""

    pedestrians: list[int] = field(default_factory=list)  # replay column indices
    wall: bool = False
    states: list[ContactState] = field(default_factory=list)  # one per entry of ``pedestrians``

    def clear(self) -> None:
        self.pedestrians.clear()
        self.states.clear()
        self.wall = False

    @property
    def any(self) -> bool:
        return bool(self.pedestrians) or self.wall


class CrowdWorld:
    """A robot among replayed pedestrians.

    Time ``t`` [s] counts from the replay's first frame. Pedestrians present at annotation steps
    ``k`` and ``k+1`` are in the space during ``[k, k+1) * 0.4 s``, placed exactly at the
    recorded position at step ``k`` and moved with the constant velocity that reaches the
    recorded position at ``k+1``. The robot is velocity-controlled: :meth:`advance` holds a
    commanded velocity [m/s] (and angular velocity [rad/s]) for a duration, in substeps short
    enough that no body moves more than ``max_substep_travel`` relative to another.

    ``track`` holds where everyone actually is at each annotation step: the replay itself in
    replay mode; in reactive mode a copy whose columns are overwritten, one step ahead, for the
    pedestrians being simulated (restored at :meth:`reset`). A pedestrian is simulated during
    the interval starting at step ``k`` when it is within ``interaction_radius`` of the robot at
    ``k`` or still more than ``rejoin_tolerance`` away from its recording; its velocity is
    chosen once per interval (:func:`crowdenv.sim.avoidance.choose_velocities`, the robot's
    velocity of that moment taken as constant) from the preferred velocity
    ``recorded velocity + (recorded - own position) / rejoin_time``, which steers it back to its
    recording. The others move exactly along their recordings.
    """

    def __init__(
        self,
        replay: PedestrianReplay,
        *,
        robot_radius: float = 0.3,  # [m]
        pedestrian_radius: float = 0.3,  # [m]
        robot_max_speed: float = 1.0,  # [m/s]
        walls: tuple[tuple[float, float, float, float], ...] = (),  # [m]
        max_substep_travel: float | None = None,  # [m]; default min(radius)
        reactive: AvoidanceParams | None = None,
        scene_map: SceneMap | None = None,
    ) -> None:
        self.replay = replay
        #: the static obstacles: static pymunk segments the robot collides with (a ``wall``
        #: contact); simulated pedestrians never step into them; replayed ones are untouched
        self.scene_map = scene_map
        self.reactive = reactive
        self.robot_radius = robot_radius
        self.pedestrian_radius = pedestrian_radius
        travel = max_substep_travel or min(robot_radius, pedestrian_radius)
        if reactive is None:
            self.track = replay
            relative_speed = robot_max_speed + replay.max_speed()
        else:
            self.track = dataclasses.replace(replay, positions=replay.positions.copy())
            relative_speed = robot_max_speed + max(replay.max_speed(), reactive.max_speed)
        #: (P, 2) [m/s] velocity of every pedestrian over the current interval (reactive mode)
        self._ped_velocity = np.zeros((len(replay.ped_ids), 2))
        #: (P,) bool: simulated during the current interval (reactive mode)
        self.simulated = np.zeros(len(replay.ped_ids), dtype=bool)
        #: (P,) bool: track columns overwritten since the last reset (reactive mode)
        self.modified = np.zeros(len(replay.ped_ids), dtype=bool)
        #: physics substeps per 0.4 s annotation step
        self.substeps_per_frame = max(1, math.ceil(relative_speed * ANNOTATION_DT / travel))
        self.substep = ANNOTATION_DT / self.substeps_per_frame  # [s]
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.contacts = Contacts()
        self.space.on_collision(ROBOT, PEDESTRIAN, begin=self._on_pedestrian)
        self.space.on_collision(ROBOT, WALL, begin=self._on_wall)
        for x0, y0, x1, y1 in walls:
            seg = pymunk.Segment(self.space.static_body, (x0, y0), (x1, y1), 0.0)
            seg.collision_type = WALL
            self.space.add(seg)
        if scene_map is not None:
            for (x0, y0), (x1, y1) in scene_map.segments:
                seg = pymunk.Segment(self.space.static_body, (x0, y0), (x1, y1), 0.0)
                seg.collision_type = WALL
                self.space.add(seg)
        self.robot = pymunk.Body(1.0, float("inf"))  # no rotation from contacts
        self._robot_shape = pymunk.Circle(self.robot, robot_radius)
        self._robot_shape.collision_type = ROBOT
        self.space.add(self.robot, self._robot_shape)
        self.robot_max_speed = robot_max_speed
        self._bodies: dict[int, pymunk.Body] = {}  # replay column -> body in the space
        self._pool: list[pymunk.Body] = []  # removed bodies, reused
        self._command = (0.0, 0.0, 0.0)
        self.step_index = 0  # annotation step the current ped velocities belong to
        self._substep_count = 0  # substeps since step_index began
        self.time = 0.0

    # --- callbacks -------------------------------------------------------------------------
    def _on_pedestrian(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        ped_shape = arbiter.shapes[1] if arbiter.shapes[0] is self._robot_shape else arbiter.shapes[0]
        column = ped_shape.ped_column  # type: ignore[attr-defined]
        self.contacts.pedestrians.append(column)
        body, robot = ped_shape.body, self.robot
        self.contacts.states.append(
            ContactState(
                column,
                (self.step_index + self._substep_count / self.substeps_per_frame) * ANNOTATION_DT,
                (robot.position.x, robot.position.y),
                (robot.velocity.x, robot.velocity.y),
                (body.position.x, body.position.y),
                (body.velocity.x, body.velocity.y),
            )
        )
        arbiter.process_collision = False  # detect only: the episode ends on contact

    def _on_wall(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.contacts.wall = True

    # --- state -----------------------------------------------------------------------------
    def reset(self, step: int, robot_position: tuple[float, float], heading: float = 0.0) -> None:
        """Put the clock at annotation ``step`` and the robot at rest at ``robot_position`` [m]."""
        for body in list(self._bodies.values()):
            self.space.remove(body, *body.shapes)
            self._pool.append(body)
        self._bodies.clear()
        if self.modified.any():
            cols = np.flatnonzero(self.modified)
            self.track.positions[:, cols] = self.replay.positions[:, cols]
            self.modified[:] = False
        self.simulated[:] = False
        self.step_index = step
        self._substep_count = 0
        self.time = step * ANNOTATION_DT
        self.robot.position = robot_position
        self.robot.velocity = (0.0, 0.0)
        self.robot.angle = heading
        self.robot.angular_velocity = 0.0
        self._command = (0.0, 0.0, 0.0)
        self._sync_pedestrians(step)
        self.space.reindex_shapes_for_body(self.robot)
        self.contacts.clear()

    def _sync_pedestrians(self, k: int) -> None:
        """Add, move and remove pedestrian bodies for the interval starting at step ``k``.

        Only pedestrians that could touch the robot during the interval are put in the space
        (centre distance at most both radii plus both bodies' travel over 0.4 s), which keeps
        contact detection exact while sparing pymunk the far-away crowd.
        """
        rp = self.replay
        moving = rp.moving_mask[k]
        cols = np.flatnonzero(moving)
        if self.reactive is None:
            p0, v = rp.positions[k], rp.velocity[k]
            speed = rp.speed[k, cols]
        else:
            p0, v = self.track.positions[k], self._decide(k, cols)
            speed = np.sqrt((v[cols] * v[cols]).sum(axis=1))
        if len(cols):
            rel = p0[cols] - self.robot_position
            reach = (
                self.robot_radius
                + self.pedestrian_radius
                + (self.robot_max_speed + speed) * ANNOTATION_DT
                + 1e-3
            )
            wanted = set(cols[(rel * rel).sum(axis=1) <= reach * reach].tolist())
        else:
            wanted = set()
        for j in [j for j in self._bodies if j not in wanted]:
            body = self._bodies.pop(j)
            self.space.remove(body, *body.shapes)
            self._pool.append(body)
        for j in wanted:
            body = self._bodies.get(j)
            if body is None:
                body = self._pool.pop() if self._pool else self._new_pedestrian_body()
                next(iter(body.shapes)).ped_column = j  # type: ignore[attr-defined]
                body.position = (float(p0[j, 0]), float(p0[j, 1]))
                self._bodies[j] = body
                self.space.add(body, *body.shapes)
            else:
                body.position = (float(p0[j, 0]), float(p0[j, 1]))
            body.velocity = (float(v[j, 0]), float(v[j, 1]))

    def _decide(self, k: int, cols: np.ndarray) -> np.ndarray:
        """Reactive mode: choose the velocities of interval ``k`` for the pedestrians moving in it
        (``cols``), write the simulated ones' positions at ``k + 1`` into ``track``, and return
        the (P, 2) velocity array [m/s] (:func:`crowdenv.sim.avoidance.decide_interval`)."""
        rp, q = self.replay, self.reactive
        assert q is not None
        positions = self.track.positions
        decide_interval(
            k, cols, positions[k], positions[k + 1], rp.positions[k], rp.positions[k + 1],
            rp.velocity[k], rp.speed[k], rp.first_steps, self.modified, self.simulated,
            self._ped_velocity, self.robot_position, self.robot_velocity, self.pedestrian_radius,
            self.robot_radius, q.interaction_radius, q.rejoin_time, q.max_speed, q.time_horizon,
            q.neighbour_distance, q.robot_margin, q.weight, q.rejoin_tolerance, q.displace_arrivals,
            ANNOTATION_DT,
        )
        if self.scene_map is not None and self.simulated.any():
            self._keep_out_of_obstacles(k)
        return self._ped_velocity

    def _keep_out_of_obstacles(self, k: int) -> None:
        """Reactive mode: a simulated pedestrian whose chosen move from step ``k`` to ``k + 1``
        would cross an obstacle boundary (or end inside one) waits where it is instead."""
        assert self.scene_map is not None
        cols = np.flatnonzero(self.simulated)
        positions = self.track.positions
        a, b = positions[k, cols], positions[k + 1, cols]
        blocked = self.scene_map.crosses(a, b) | self.scene_map.contains(b)
        if blocked.any():
            stuck = cols[blocked]
            positions[k + 1, stuck] = positions[k, stuck]
            self._ped_velocity[stuck] = 0.0

    def pedestrian_velocities(self, cols: np.ndarray) -> np.ndarray:
        """(n, 2) [m/s] velocities of pedestrians ``cols`` over the current interval."""
        if self.reactive is None:
            return self.replay.velocity[min(self.step_index, self.replay.num_steps - 1), cols]
        return self._ped_velocity[cols]

    def _new_pedestrian_body(self) -> pymunk.Body:
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        shape = pymunk.Circle(body, self.pedestrian_radius)
        shape.collision_type = PEDESTRIAN
        body._crowd_shape = shape  # type: ignore[attr-defined]  # keep the shape alive in the pool
        return body

    def command(self, vx: float, vy: float, omega: float = 0.0) -> None:
        """Hold the robot's velocity (vx, vy) [m/s] and angular velocity [rad/s]."""
        self._command = (vx, vy, omega)

    def advance(self, duration: float, unicycle_speed: float | None = None) -> Contacts:
        """Run the physics for ``duration`` [s] (a multiple of the substep).

        With ``unicycle_speed`` [m/s] the robot drives along its heading, turning at the
        commanded angular velocity; otherwise it moves with the commanded (vx, vy).
        """
        n = int(round(duration / self.substep))
        if abs(n * self.substep - duration) > 1e-9:
            raise ValueError(f"duration {duration} s is not a multiple of the substep {self.substep} s")
        self.contacts.clear()
        vx, vy, omega = self._command
        robot = self.robot
        h = self.substep
        for _ in range(n):
            if unicycle_speed is not None:
                a = robot.angle
                robot.velocity = (unicycle_speed * math.cos(a), unicycle_speed * math.sin(a))
                robot.angular_velocity = omega
            else:
                robot.velocity = (vx, vy)
            self.space.step(h)
            self._substep_count += 1
            if self._substep_count == self.substeps_per_frame:
                self._substep_count = 0
                self.step_index += 1
                self._sync_pedestrians(self.step_index)
        self.time = (self.step_index + self._substep_count / self.substeps_per_frame) * ANNOTATION_DT
        return self.contacts

    # --- queries ---------------------------------------------------------------------------
    @property
    def robot_position(self) -> np.ndarray:
        p = self.robot.position
        return np.array([p.x, p.y])

    @property
    def robot_velocity(self) -> np.ndarray:
        v = self.robot.velocity
        return np.array([v.x, v.y])

    def pedestrian_columns(self) -> list[int]:
        """Replay columns of the pedestrian bodies now in the space (those near the robot)."""
        return list(self._bodies)

    def pedestrian_body_positions(self) -> np.ndarray:
        """(n, 2) positions [m] of the pedestrian bodies, in :meth:`pedestrian_columns` order."""
        return np.array([tuple(b.position) for b in self._bodies.values()]).reshape(-1, 2)
