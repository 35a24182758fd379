"""Sampling-based model-predictive control over forecast sample clouds.

Every control step the planner scores a set of candidate constant robot velocities (``speeds`` x
``headings`` around the goal direction, plus standing still) held over the forecast horizon:

* **collision risk**: for each pedestrian and each of its S forecast samples, the first contact
  time with the candidate (:func:`agents.planners.collision.first_contact`, exact between the
  0.4 s forecast steps); a contact at time t counts ``exp(-t / risk_tau)`` (near contacts matter
  most: the plan is redone every step). Per pedestrian the risk is the mean over its samples,
  and pedestrians combine as independent: ``risk = 1 - prod_k (1 - risk_k)``;
* **chance constraint**: the probability of any contact within ``chance_horizon`` [s]
  (same combination, undiscounted) must not exceed ``chance_threshold``; if no candidate meets
  it, the one that puts the expected first bare contact (without the margin) off longest is taken
  (ties: the better score);
* **progress**: the closest the candidate comes to the goal within ``progress_horizon`` [s],
  minus the current distance, over ``max_speed * progress_horizon`` (in [-1, 0]);
* score = progress + ``risk_weight`` * risk; the best candidate is applied for one step.

With ``contingency`` (contingency planning; needs ``second_speeds``) a first velocity is held for
``switch_steps`` forecast steps, and then, separately for every forecast sample s taken as the
future (sample s of every pedestrian together), the second-stage velocity that is best against
that future: the risk, the chance of contact and the time to contact of a first velocity are
the means over the samples of their best second-stage values. The planner counts on replanning
once it sees which future comes true, so a wide cloud no longer blocks a first step that every
one of its samples leaves a way out of.

:class:`MpcPolicy` reads the observation's ``predictions`` (K, T, S, 2) robot-frame samples, or,
with ``source="velocity"`` (``mpc:none``), extrapolates the observed velocities of
``pedestrians`` (one sample each). Holonomic robots only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np

from agents.planners.collision import first_contact
from crowdenv.data.trajectories import ANNOTATION_DT
from crowdenv.envs.config import ScenarioConfig


@dataclass(frozen=True)
class MpcParams:
    """Planner settings (chosen on ETH's training windows, see docs/planners.md)."""

    speeds: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)  # fractions of max_speed
    headings: int = 24  # directions, evenly spaced, the first straight at the goal
    horizon_steps: int = 12  # forecast steps (0.4 s each) the contacts are checked over
    safety_margin: float = 0.1  # [m] added to the sum of the radii
    risk_tau: float = 5.0  # [s] time constant of the contact discount
    risk_weight: float = 8.0  # weight of the risk against progress (in [-1, 0])
    chance_threshold: float = 0.1  # max probability of contact within chance_horizon
    chance_horizon: float = 2.0  # [s]
    progress_horizon: float = 1.0  # [s]
    #: second-stage candidates (speeds x headings, plus standing still) the robot may switch to after
    #: the first step; empty = constant velocities over the whole horizon
    second_speeds: tuple[float, ...] = ()
    second_headings: int = 12
    switch_steps: int = 1  #: forecast steps the first velocity is held before the second stage
    #: choose the second stage per forecast sample (contingency planning, see the module)
    contingency: bool = False

    def __post_init__(self) -> None:
        if not self.speeds or min(self.speeds) <= 0 or max(self.speeds) > 1:
            raise ValueError(f"speeds: fractions of max_speed in (0, 1] needed, got {self.speeds}")
        for key in ("headings", "horizon_steps", "switch_steps"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key}: must be >= 1, got {getattr(self, key)}")
        for key in ("risk_tau", "chance_horizon", "progress_horizon"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key}: must be > 0 [s], got {getattr(self, key)}")
        if not 0 <= self.chance_threshold <= 1:
            raise ValueError(f"chance_threshold: must be in [0, 1], got {self.chance_threshold}")
        if self.second_speeds and (min(self.second_speeds) <= 0 or max(self.second_speeds) > 1):
            raise ValueError(f"second_speeds: fractions of max_speed in (0, 1] needed, "
                             f"got {self.second_speeds}")
        if self.safety_margin < 0 or self.risk_weight < 0:
            raise ValueError("safety_margin and risk_weight must be >= 0")
        if self.second_speeds and self.switch_steps >= self.horizon_steps:
            raise ValueError(f"switch_steps: must be < horizon_steps ({self.horizon_steps}), "
                             f"got {self.switch_steps}")
        if self.contingency and not self.second_speeds:
            raise ValueError("contingency: needs a second stage (second_speeds)")


def velocity_set(speeds: tuple[float, ...], headings: int, max_speed: float) -> np.ndarray:
    """(1 + len(speeds) * headings, 2) [m/s] in the robot frame (x towards the goal): standing
    still first, then ``speeds`` (fractions of ``max_speed``) x ``headings``."""
    angles = 2 * np.pi * np.arange(headings) / headings
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    ring = (np.asarray(speeds)[:, None, None] * max_speed * dirs[None]).reshape(-1, 2)
    return np.concatenate([np.zeros((1, 2)), ring])


def candidate_velocities(params: MpcParams, max_speed: float) -> np.ndarray:
    """(C, 2) [m/s]: the first-step velocities (:func:`velocity_set` of ``speeds`` x ``headings``)."""
    return velocity_set(params.speeds, params.headings, max_speed)


def candidate_paths(
    params: MpcParams, max_speed: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate robot paths: (first velocities (C, 2) [m/s], positions at the knots ``j * dt``
    (C, horizon_steps + 1, 2) [m], velocity after the first ``switch_steps`` steps (C, 2) [m/s]).
    Constant velocities, or every first velocity followed by every second-stage velocity (the
    first velocity's index is the row // the second set's size)."""
    first = candidate_velocities(params, max_speed)
    n = params.horizon_steps + 1
    t = np.arange(n) * dt
    if not params.second_speeds:
        return first, first[:, None, :] * t[None, :, None], first.copy()
    second = velocity_set(params.second_speeds, params.second_headings, max_speed)
    v1 = np.repeat(first, len(second), axis=0)
    v2 = np.tile(second, (len(first), 1))
    switch = params.switch_steps * dt  # [s]
    after = np.maximum(t - switch, 0.0)
    paths = v1[:, None, :] * np.minimum(t, switch)[None, :, None] + v2[:, None, :] * after[None, :, None]
    return v1, paths, v2


class MpcPlanner:
    """Chooses a robot velocity [m/s] from sample clouds (robot frame, robot at the origin)."""

    def __init__(
        self, params: MpcParams, robot_radius: float, pedestrian_radius: float, max_speed: float,
        dt: float = ANNOTATION_DT, contact: Callable[..., np.ndarray] = first_contact,
    ) -> None:
        """``contact``: the first-contact function (numba by default; the benchmark swaps in
        :func:`agents.planners.collision.first_contact_numpy`)."""
        self.params = params
        self.contact = contact
        self.max_speed = max_speed  # [m/s]
        self.reach = robot_radius + pedestrian_radius + params.safety_margin  # [m]
        self.dt = dt  # [s] between forecast steps
        self.velocities, self.paths, self.second = candidate_paths(params, max_speed, dt)
        if params.contingency:  # the candidates are the first velocities; paths hold every branch
            self.velocities = candidate_velocities(params, max_speed)
            self.second = velocity_set(params.second_speeds, params.second_headings, max_speed)
        self.last_scores: dict[str, np.ndarray] = {}
        self.last_choice = 0  #: index into ``velocities`` of the last plan
        self.horizon = params.horizon_steps * dt  #: [s] the contacts are checked over

    def progress(self, goal: np.ndarray) -> np.ndarray:
        """(C,) closest approach to ``goal`` within the progress horizon on the candidate's first
        velocity held, minus the distance now, over the distance the robot can cover (in [-1, 0]).
        The second stage only offers ways out of contacts: crediting its progress made the
        planner wait ("stop now, go next step") and time out."""
        horizon = self.params.progress_horizon
        closest = _closest(goal, np.zeros(2), self.velocities, horizon)
        return (closest - np.linalg.norm(goal)) / (self.max_speed * horizon)

    def plan(self, goal: np.ndarray, knots: np.ndarray, valid: np.ndarray,
             ranges: np.ndarray | None = None, robot_radius: float = 0.0,
             blocked: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """Velocity (2,) [m/s] for ``goal`` (2,) [m] and pedestrian knots (K, T+1, S, 2) [m]
        (knot 0 now, then one per forecast step), ``valid`` (K, T+1). With the observation's
        map ``ranges`` (B,) [m], candidates whose first velocity held over ``chance_horizon`` would
        bring the robot (``robot_radius`` [m], plus the safety margin) onto an obstacle are
        rejected; ``blocked`` (paths
        (C, n, 2) -> (C,) bool) replaces that test with an exact one (the privileged planner's)."""
        p = self.params
        knots = knots[:, : p.horizon_steps + 1]
        valid = valid[:, : p.horizon_steps + 1]
        progress = self.progress(np.asarray(goal, dtype=np.float64))
        horizon = self.horizon
        if knots.shape[0] == 0:
            risk = chance = np.zeros(len(self.velocities))
            time_to_contact = np.full(len(self.velocities), horizon)
        elif p.contingency:
            contact = self._branches(knots, valid, self.reach)  # (C, C2, K, S)
            weight = np.exp(-contact / p.risk_tau)  # 0 where no contact
            risk = (1.0 - np.prod(1.0 - weight, axis=2)).min(axis=1).mean(axis=1)
            chance = (contact <= p.chance_horizon).any(axis=2).min(axis=1).mean(axis=1)
            time_to_contact = _contingency_time(contact, horizon)
        else:
            paths = self.paths[:, : knots.shape[1]]
            contact = self.contact(paths, knots, valid, self.dt, self.reach)  # (C, K, S)
            weight = np.exp(-contact / p.risk_tau)  # 0 where no contact
            risk = 1.0 - np.prod(1.0 - weight.mean(axis=2), axis=1)
            near = (contact <= p.chance_horizon).mean(axis=2)
            chance = 1.0 - np.prod(1.0 - near, axis=1)
            # expected time to the first contact with anyone (sample s of every pedestrian
            # taken together), capped at the horizon
            time_to_contact = np.minimum(contact.min(axis=1), horizon).mean(axis=1)
        score = progress + p.risk_weight * risk
        feasible = chance <= p.chance_threshold
        hits = None
        if ranges is not None or blocked is not None:  # the first velocity held over chance_horizon
            steps = int(math.ceil(p.chance_horizon / self.dt - 1e-9))
            held = self.velocities[:, None, :] * (np.arange(steps + 1) * self.dt)[None, :, None]
            reach = robot_radius + p.safety_margin
            hits = blocked(held) if blocked is not None else obstacle_hits(held, ranges, reach)
            feasible &= ~hits
        if feasible.any():
            best = int(np.argmin(np.where(feasible, score, np.inf)))
        else:  # no safe candidate: put the bare contact (no safety margin) off as long as possible
            if knots.shape[0] and p.safety_margin > 0:
                bare_reach = self.reach - p.safety_margin
                if p.contingency:
                    time_to_contact = _contingency_time(self._branches(knots, valid, bare_reach),
                                                     horizon)
                else:
                    bare = self.contact(self.paths[:, : knots.shape[1]], knots, valid, self.dt,
                                        bare_reach)
                    time_to_contact = np.minimum(bare.min(axis=1), horizon).mean(axis=1)
            if hits is not None:  # onto an obstacle: the last resort
                time_to_contact = np.where(hits, -1.0, time_to_contact)
            best = int(np.lexsort((score, -np.round(time_to_contact, 6)))[0])
        self.last_scores = {"progress": progress, "risk": risk, "chance": chance, "score": score,
                            "feasible": feasible, "time_to_contact": time_to_contact}
        self.last_choice = best
        return self.velocities[best].copy()

    def _branches(self, knots: np.ndarray, valid: np.ndarray, reach: float) -> np.ndarray:
        """(C, C2, K, S) [s] first-contact times of every first velocity's every second-stage
        branch (``contingency``) with every pedestrian sample, at ``reach`` [m]."""
        contact = self.contact(self.paths[:, : knots.shape[1]], knots, valid, self.dt, reach)
        return contact.reshape(len(self.velocities), len(self.second), *contact.shape[1:])


def map_outline(ranges: np.ndarray) -> np.ndarray:
    """(m, 2, 2) [m] robot-frame segments of what the map ``ranges`` (B,) [m] (beam i at
    ``2 pi i / B``: the observation's ``map`` entry) show: each beam's hit point, joined to the
    next beam's when that one hits too (readings at the cap are no hit)."""
    b = len(ranges)
    beam = 2.0 * np.pi * np.arange(b) / b
    points = np.stack([ranges * np.cos(beam), ranges * np.sin(beam)], axis=1)
    hit = ranges < ranges.max() if ranges.min() < ranges.max() else np.zeros(b, dtype=bool)
    nxt = np.roll(np.arange(b), -1)
    joined = hit & hit[nxt]
    dots = np.stack([points[hit], points[hit]], axis=1)
    chords = np.stack([points[joined], points[nxt][joined]], axis=1)
    return np.concatenate([dots, chords])


def obstacle_hits(paths: np.ndarray, ranges: np.ndarray, radius: float) -> np.ndarray:
    """(C,) bool: a knot of the robot-frame ``paths`` (C, n, 2) [m] after the first (the robot,
    at the origin) comes within ``radius`` [m] of the :func:`map_outline` of ``ranges`` (or, for a
    robot already closer, closer than it is now), or lies beyond the free range along its
    direction less ``radius`` (the lesser of its two neighbouring beams' readings)."""
    b = len(ranges)
    angle = np.mod(np.arctan2(paths[..., 1], paths[..., 0]), 2.0 * np.pi) * (b / (2.0 * np.pi))
    lo = np.floor(angle).astype(np.int64) % b
    free = np.minimum(ranges[lo], ranges[(lo + 1) % b])
    dist = np.hypot(paths[..., 0], paths[..., 1])
    beyond = ((dist > 0.0) & (dist > free - radius)).any(axis=1)
    outline = map_outline(ranges)
    if not len(outline):
        return beyond
    a, d = outline[:, 0], outline[:, 1] - outline[:, 0]
    length2 = np.where((d * d).sum(axis=1) > 0.0, (d * d).sum(axis=1), 1.0)
    ap = paths[:, :, None, :] - a[None, None]  # (C, n, m, 2)
    t = np.clip((ap * d).sum(axis=-1) / length2, 0.0, 1.0)
    off = ap - t[..., None] * d
    gap2 = (off * off).sum(axis=-1).min(axis=2)  # (C, n) squared distance to the outline
    limit2 = min(radius * radius, float(gap2[:, 0].min()))  # the robot may stay as close as it is
    near = (gap2[:, 1:] < limit2 - 1e-12).any(axis=1)
    return beyond | near


def _contingency_time(contact: np.ndarray, horizon: float) -> np.ndarray:
    """(C,) [s]: over the samples, the mean of the latest first contact with anyone (capped at
    ``horizon``) that a second-stage branch reaches, from (C, C2, K, S) contact times."""
    return np.minimum(contact.min(axis=2), horizon).max(axis=1).mean(axis=1)


def _closest(goal: np.ndarray, start: np.ndarray, v: np.ndarray, duration: float) -> np.ndarray:
    """(C,) closest distance [m] to ``goal`` of ``start + v t``, t in [0, duration] [s]."""
    rel = goal - start  # (2,) or (C, 2)
    vv = np.einsum("ij,ij->i", v, v)
    dot = np.einsum("ij,ij->i", v, np.broadcast_to(rel, v.shape))
    t = np.clip(np.divide(dot, vv, out=np.zeros(len(v)), where=vv > 0), 0.0, duration)
    return np.linalg.norm(rel - v * t[:, None], axis=1)


def observation_knots(
    obs: dict[str, np.ndarray], cfg: ScenarioConfig, source: Literal["samples", "velocity"]
) -> tuple[np.ndarray, np.ndarray]:
    """Pedestrian knots (n, T+1, S, 2) [m] (robot frame; knot 0 the observed position) and their
    validity (n, T+1) from one observation: the forecast samples, or the observed velocities
    extrapolated (``velocity``: one sample)."""
    o, pcfg = cfg.observation, cfg.predictor
    mask = np.asarray(obs["pedestrian_mask"]).reshape(o.max_pedestrians) > 0.5
    peds = np.asarray(obs["pedestrians"], dtype=np.float64).reshape(o.max_pedestrians, 5)[mask]
    now = peds[:, None, None, 0:2]  # (n, 1, 1, 2)
    if source == "samples":
        if "predictions" not in obs:
            raise KeyError("the observation has no 'predictions' (predictor: none); use source='velocity'")
        pred = np.asarray(obs["predictions"], dtype=np.float64).reshape(
            o.max_pedestrians, pcfg.horizon, pcfg.num_samples, 2
        )[mask]
        knots = np.concatenate([np.broadcast_to(now, (len(peds), 1, pcfg.num_samples, 2)), pred], axis=1)
    elif source == "velocity":
        t = np.arange(pcfg.horizon + 1) * ANNOTATION_DT  # [s]
        knots = now + peds[:, None, None, 2:4] * t[None, :, None, None]
    else:
        raise ValueError(f"source must be 'samples' or 'velocity', got {source!r}")
    return knots, np.ones(knots.shape[:2], dtype=bool)


#: named sets of settings a spec or ``--planner-set`` may give by name (``mpc:<f>@contingency``)
PRESETS: dict[str, dict[str, Any]] = {
    "contingency": {"second_speeds": (0.5, 1.0), "second_headings": 12, "switch_steps": 3,
                    "contingency": True},
}
SOURCES = ("samples", "velocity")  #: what an :class:`MpcPolicy` plans on
#: settings that shape the candidate velocities, which candidate actions and planner features index
CANDIDATE_SETTINGS = ("speeds", "headings", "second_speeds", "second_headings")


def mpc_params(settings: Mapping[str, Any] | None, option: str = "planner") -> MpcParams:
    """:class:`MpcParams` with ``settings`` (field name -> value) replacing the defaults; an
    unknown name or a value of the wrong kind is an error naming ``option`` and the key."""
    kinds = {f.name: type(getattr(MpcParams(), f.name)) for f in fields(MpcParams)}
    values: dict[str, Any] = {}
    for key, value in (settings or {}).items():
        if key not in kinds:
            raise ValueError(f"{option}.{key}: not an MPC setting; expected one of {sorted(kinds)}")
        kind = kinds[key]
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is tuple:
            ok = isinstance(value, list | tuple) and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            value = tuple(float(v) for v in value) if ok else value
        elif kind is float:
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            value = float(value) if ok else value
        else:
            ok = isinstance(value, int) and not isinstance(value, bool)
        if not ok:
            raise ValueError(f"{option}.{key}: expected {kind.__name__}, got {value!r}")
        values[key] = value
    try:
        return MpcParams(**values)
    except ValueError as err:
        raise ValueError(f"{option}: {err}") from None


def observation_mpc(env: Any, source: str, option: str,
                    settings: Mapping[str, Any] | None = None) -> MpcPolicy:
    """The :class:`MpcPolicy` a wrapper of ``env`` runs on its observations (``source``:
    :data:`SOURCES`; ``settings``: :func:`mpc_params` overrides of the planner's defaults);
    ``option`` names the wrapper's setting in the errors."""
    if source not in SOURCES:
        raise ValueError(f"{option} source: expected one of {SOURCES}, got {source!r}")
    fixed = sorted(set(settings or {}) & set(CANDIDATE_SETTINGS))
    if fixed:
        raise ValueError(f"{option} planner.{fixed[0]}: the candidate velocities are fixed in a "
                         "policy's pipeline (agents/ppo/candidate_actions.py)")
    cfg = env.unwrapped.cfg
    if source == "samples" and cfg.predictor.type == "none":
        raise ValueError(f"{option} source 'samples' needs forecast clouds: the predictor is 'none'")
    return MpcPolicy(cfg, mpc_params(settings, f"{option} planner"), source=source)  # type: ignore[arg-type]


class MpcPolicy:
    """SB3-style policy: ``predict(obs) -> (action, None)`` with :class:`MpcPlanner` on the
    observation's forecast clouds (``source="samples"``) or extrapolated velocities."""

    def __init__(
        self, cfg: ScenarioConfig, params: MpcParams | None = None,
        source: Literal["samples", "velocity"] = "samples",
    ) -> None:
        if cfg.robot.kinematics != "holonomic":
            raise ValueError("MpcPolicy: robot.kinematics must be 'holonomic'")
        if abs(cfg.control_period - ANNOTATION_DT) > 1e-9:
            raise ValueError(f"MpcPolicy: control_period must be {ANNOTATION_DT} s (one forecast step)")
        self.cfg = cfg
        self.source = source
        self.planner = MpcPlanner(
            params or MpcParams(), cfg.robot.radius, cfg.pedestrian_radius, cfg.robot.max_speed
        )

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Action (2,) in [-1, 1] for one observation."""
        knots, valid = observation_knots(obs, self.cfg, self.source)
        goal = np.asarray(obs["robot"], dtype=np.float64)[2:4]
        ranges = np.asarray(obs["map"], dtype=np.float64) if "map" in obs else None
        v = self.planner.plan(goal, knots, valid, ranges, self.cfg.robot.radius)
        return (v / self.cfg.robot.max_speed).astype(np.float32)

    def predict(
        self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        robot = np.asarray(obs["robot"])
        if robot.ndim == 1:
            return self.act(obs), None
        actions = [self.act({k: np.asarray(v)[i] for k, v in obs.items()}) for i in range(len(robot))]
        return np.stack(actions), None
