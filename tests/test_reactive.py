"""Reactive pedestrians, collision attribution, arrivals options and the social metrics."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import crowdenv
from crowdenv.envs.attribution import classify, contact_order, episode_flags
from crowdenv.envs.config import load_scenario
from crowdenv.envs.social_metrics import SocialStats
from crowdenv.sim.avoidance import AvoidanceParams, choose_velocities, time_to_collision
from crowdenv.sim.world import ContactState

PARAMS = AvoidanceParams(
    interaction_radius=4.0, rejoin_time=1.2, max_speed=2.0, time_horizon=3.0, neighbour_distance=3.0,
    robot_margin=0.2, weight=1.0, rejoin_tolerance=0.01,
)
REACTIVE = {"model": "reactive"}


# --- avoidance: known answers ----------------------------------------------------------------
def test_time_to_collision_known_answers() -> None:
    rel = np.array([[2.0, 0.0], [2.0, 0.0], [0.5, 0.0], [0.5, 0.0], [2.0, 2.0]])
    vel = np.array([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    t = time_to_collision(rel, vel, 1.0)
    assert t[0] == pytest.approx(1.0)  # head-on: touches after 1 m at 1 m/s
    assert t[1] == math.inf  # moving apart
    assert t[2] == 0.0  # overlapping and approaching
    assert t[3] == math.inf  # overlapping, moving apart
    assert t[4] == math.inf  # passes 2 m to the side


def test_unobstructed_pedestrian_keeps_its_preferred_velocity() -> None:
    v_pref = np.array([[1.2, 0.3]])
    v = choose_velocities(
        np.zeros((1, 2)), v_pref, np.zeros((1, 2)), v_pref, np.array([0]),
        np.array([20.0, 20.0]), np.zeros(2), 0.3, 0.3, PARAMS,
    )
    np.testing.assert_array_equal(v, v_pref)


@pytest.mark.parametrize("distance", [0.85, 1.0, 2.0, 3.5])
def test_pedestrian_walking_at_a_standing_robot_does_not_touch_it(distance: float) -> None:
    """Head-on at a standing robot: the chosen velocity keeps out of contact for 0.4 s and goes
    round the robot (sideways), not waiting in front of it."""
    pos = np.array([[-distance, 0.0]])
    v_pref = np.array([[1.3, 0.0]])
    robot = np.zeros(2)
    v = choose_velocities(pos, v_pref, pos, v_pref, np.array([0]), robot, np.zeros(2), 0.3, 0.3, PARAMS)
    t = time_to_collision(robot - pos, v, 0.6)
    assert t[0] > 0.4
    assert abs(v[0, 1]) > 0.1


# --- attribution and social metrics: known answers -----------------------------------------
class _Replay:
    first_steps = np.array([0, 100])


def _contact(column: int, robot_velocity: tuple[float, float], time: float = 100.0) -> ContactState:
    return ContactState(column, time, (0.0, 0.0), robot_velocity, (0.5, 0.0), (-1.0, 0.0))


def test_collision_attribution_rule() -> None:
    replay = _Replay()
    assert classify(replay, _contact(0, (0.5, 0.0))) == "robot"  # moving towards the pedestrian
    assert classify(replay, _contact(0, (0.0, 0.0))) == "pedestrian"  # standing
    assert classify(replay, _contact(0, (-0.5, 0.3))) == "pedestrian"  # moving away
    assert classify(replay, _contact(1, (0.5, 0.0), time=40.8)) == "just_appeared"  # began at 40 s
    assert classify(replay, _contact(1, (0.5, 0.0), time=41.2)) == "robot"  # 1.2 s later
    assert episode_flags("robot") == {
        "collision_robot_fault": 1.0, "collision_pedestrian_fault": 0.0, "collision_just_appeared": 0.0
    }
    assert sum(episode_flags(None).values()) == 0.0


def test_contacts_of_one_step_are_ordered_by_time_then_column() -> None:
    late, low, high = _contact(5, (0.0, 0.0), time=100.4), _contact(3, (0.0, 0.0)), _contact(4, (0.0, 0.0))
    assert [c.column for c in sorted([late, high, low], key=contact_order)] == [3, 4, 5]


def test_simultaneous_contacts_get_the_same_collision_kind_in_any_reported_order() -> None:
    """ETH, eval seed 202, goal-seeking: two pedestrians touch the robot in the same substep, one
    by the robot's fault (column 234), one by the pedestrian's (235). pymunk's report order
    depends on the env's history of reused bodies; the episode's kind and ``collided_with`` must
    not (the lower column decides)."""
    from agents.specs import build

    outcomes = []
    for reverse in (False, True):
        env, policy = build("goal", "eth")
        obs, _ = env.reset(seed=202, options={"window": "eval"})
        world = env.unwrapped.world
        if reverse:
            def reported_backwards(*args, advance=world.advance, **kwargs):  # type: ignore[no-untyped-def]
                contacts = advance(*args, **kwargs)
                contacts.states.reverse()
                contacts.pedestrians.reverse()
                return contacts

            world.advance = reported_backwards
        done = False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        columns = sorted(state.column for state in world.contacts.states)
        outcomes.append((info["collision_kind"], info["collided_with"]))
        env.close()
    assert columns == [234, 235]
    ids = world.replay.ped_ids
    assert outcomes[0] == outcomes[1] == ("robot", [int(ids[234]), int(ids[235])])


def test_social_metrics_known_answers() -> None:
    stats = SocialStats()
    stats.record(np.zeros(2), np.array([1.0, 0.0]), np.array([[3.0, 0.0]]), np.zeros((1, 2)), 0.6, 2.0)
    stats.record(np.zeros(2), np.array([1.0, 0.0]), np.array([[0.5, 3.0]]), np.zeros((1, 2)), 0.6, 0.3)
    # an L-shaped path: 2 m east, 2 m north, 0.4 s per metre
    path = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]], dtype=float)
    m = stats.summary(path, np.zeros(2), np.array([2.0, 2.0]), True, 0.4)
    assert m["min_ttc"] == pytest.approx(2.4)  # 3 m - 0.6 m at 1 m/s
    assert m["space_compliance"] == 0.5  # one of two steps with someone within 0.5 m
    assert m["spl"] == pytest.approx(math.sqrt(8) / 4)
    assert m["path_irregularity"] == pytest.approx((math.pi / 2) / 4)  # one right angle in 4 m
    jerk = np.linalg.norm(np.diff(path, n=3, axis=0) / 0.4**3, axis=1).mean()
    assert m["jerk"] == pytest.approx(jerk)
    straight = stats.summary(np.array([[0, 0], [1, 0], [2, 0], [3, 0]], float), np.zeros(2),
                             np.array([5.0, 0.0]), False, 0.4)
    assert straight["spl"] == 0.0 and straight["jerk"] == 0.0 and straight["path_irregularity"] == 0.0


def test_config_rejects_unknown_model() -> None:
    with pytest.raises(ValueError, match="pedestrians.model"):
        load_scenario("eth", {"pedestrians": {"model": "social"}})
    with pytest.raises(ValueError, match="pedestrians.interaction_radius"):
        load_scenario("eth", {"pedestrians": {"interaction_radius": 0.0}})


# --- the env in reactive mode ---------------------------------------------------------------
def _stand_still_episode(env: gym.Env, seed: int) -> tuple[list, np.ndarray]:
    """Observations/rewards of a stand-still episode and, per replay column, the smallest
    distance [m] to the robot at any annotation step of the episode."""
    obs, _ = env.reset(seed=seed, options={"window": "eval"})
    world = env.unwrapped.world
    closest = np.full(len(world.replay.ped_ids), np.inf)
    trace = [obs]

    def note() -> None:
        k = world.step_index
        present = world.replay.present[k]
        d = np.linalg.norm(world.track.positions[k, present] - world.robot_position, axis=1)
        closest[present] = np.minimum(closest[present], d)

    note()
    while True:
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        note()
        trace.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            return trace, closest


@pytest.mark.usefixtures("real_data")
def test_pedestrians_outside_the_interaction_radius_stay_on_their_recordings() -> None:
    env = gym.make("CrowdNav-ETH-v0", predictor="none", pedestrians=REACTIVE)
    radius = env.unwrapped.cfg.pedestrians.interaction_radius
    deviated_somewhere = False
    for seed in range(3):
        _, closest = _stand_still_episode(env, seed)
        world = env.unwrapped.world
        k0 = world.step_index - 100
        track = world.track.positions[k0 : world.step_index + 1]
        rec = world.replay.positions[k0 : world.step_index + 1]
        present = world.replay.present[k0 : world.step_index + 1]
        dev = np.where(present, np.linalg.norm(np.nan_to_num(track - rec), axis=-1), 0.0)
        far = closest > radius
        assert dev[:, far].max(initial=0.0) <= 1e-6
        deviated_somewhere |= bool(dev[:, ~far].max(initial=0.0) > 0.05)
    assert deviated_somewhere, "someone near the robot should have stepped aside"


@pytest.mark.usefixtures("real_data")
def test_reactive_same_seed_same_episode_bit_for_bit() -> None:
    def run() -> list:
        env = gym.make("CrowdNav-Zara1-v0", pedestrians=REACTIVE)
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(5)
        out = [obs]
        for _ in range(60):
            obs, r, te, tr, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            out.append((obs, r, te, tr, info["min_distance"], info["deviation_max"]))
            if te or tr:
                obs, _ = env.reset()
                out.append(obs)
        return out

    a, b = run(), run()
    for x, y in zip(a, b, strict=True):
        if isinstance(x, dict):
            assert all(np.array_equal(x[k], y[k]) for k in x)
        else:
            assert all(np.array_equal(p, q) for p, q in zip(x[0].values(), y[0].values(), strict=True))
            assert x[1:] == y[1:]


@pytest.mark.usefixtures("real_data")
def test_stand_still_robot_is_avoided_and_forecasts_use_simulated_positions() -> None:
    env = gym.make("CrowdNav-ETH-v0", pedestrians=REACTIVE)
    collisions = 0
    for seed in range(6):
        trace, _ = _stand_still_episode(env, seed)
        metrics = trace[-1][4]["episode_metrics"]
        collisions += int(metrics["collision"])
        assert "deviation_max" in metrics and "spl" in metrics
    assert collisions == 0
    # the history the forecaster saw is the simulated track, not the recording
    u = env.unwrapped
    k = u._scene_step
    seen, _ = u._forecaster_inputs(u._scene_cols, k)
    np.testing.assert_array_equal(seen[:, -1], u.world.track.positions[k, u._scene_cols])


@pytest.mark.usefixtures("real_data")
@pytest.mark.parametrize("env_id", sorted(crowdenv.ENV_IDS))
def test_reactive_env_checkers(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    # made first: gymnasium warns that a -v0 id has a newer version when it is made
    envs = gym.make(env_id, pedestrians=REACTIVE), gym.make(env_id, pedestrians=REACTIVE)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(envs[0].unwrapped)
        sb3_check_env(envs[1], warn=True)


# --- arrivals options -------------------------------------------------------------------------
@pytest.mark.usefixtures("real_data")
def test_intangible_arrivals_count_contacts_without_ending_the_episode() -> None:
    env = gym.make("CrowdNav-ETH-v0", predictor="none", arrivals={"intangible_time": 1000.0})
    contacts = 0
    for seed in range(4):
        trace, _ = _stand_still_episode(env, seed)
        metrics = trace[-1][4]["episode_metrics"]
        assert metrics["collision"] == 0.0
        contacts += metrics["intangible_contacts"]
    assert contacts > 0


@pytest.mark.usefixtures("real_data")
def test_start_and_goal_keep_clear_of_arrivals() -> None:
    from crowdenv.envs.sampling import arrival_points

    env = gym.make("CrowdNav-ETH-v0", predictor="none", arrivals={"start_goal_clearance": 1.0})
    for seed in range(5):
        env.reset(seed=seed, options={"window": "eval"})
        u = env.unwrapped
        points = arrival_points(u.cfg, u.world.replay, u.world.step_index)
        for p in (u._start, u.goal):
            assert np.linalg.norm(points - p, axis=1).min(initial=np.inf) >= 1.0


def test_evaluate_builds_reactive_envs_with_the_stand_still_baseline() -> None:
    from agents.specs import build

    env, policy = build("stand_still", "eth", pedestrians="reactive", arrivals={"intangible_time": 1.0})
    cfg = env.unwrapped.cfg
    assert cfg.pedestrians.model == "reactive" and cfg.arrivals.intangible_time == 1.0
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    np.testing.assert_array_equal(action, np.zeros(2, dtype=np.float32))
