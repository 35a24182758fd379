"""The -v1 ids (the scene maps on): sampling, explicit starts and goals, obstacle collisions, the
map observation, reactive pedestrians kept out of obstacles, and replay left as recorded."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import crowdenv
from crowdenv.ids import SCENE_ENV_IDS_BY_VERSION
from crowdenv.maps import load_map

pytestmark = pytest.mark.usefixtures("real_data")
V1 = SCENE_ENV_IDS_BY_VERSION[1]
SCENES = sorted(V1)


def _check_resets(scene: str, resets: int) -> None:
    env = gym.make(V1[scene], predictor="none")
    u = env.unwrapped
    clearance = u.cfg.robot.radius + u.cfg.map.obstacle_clearance
    starts, goals = [], []
    for seed in range(resets):
        env.reset(seed=seed, options={"window": "train" if seed % 2 else "eval"})
        assert u.map_checks.reachable(u._start, u.goal), f"seed {seed}: goal not reachable"
        starts.append(u._start)
        goals.append(u.goal)
    points = np.concatenate([starts, goals])
    m = load_map(scene)
    assert not m.contains(points).any()
    assert (m.distance(points) >= clearance).all()


@pytest.mark.parametrize("scene", SCENES)
def test_starts_and_goals_keep_clear_and_goals_are_reachable(scene: str) -> None:
    _check_resets(scene, 50)


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_a_thousand_resets_keep_clear_and_reach(scene: str) -> None:
    _check_resets(scene, 1000)


def test_v1_is_v0_with_the_map_on() -> None:
    v0 = gym.make("CrowdNav-Zara1-v0", predictor="none").unwrapped
    v1 = gym.make("CrowdNav-Zara1-v1", predictor="none").unwrapped
    on = gym.make("CrowdNav-Zara1-v0", predictor="none", map={"enabled": True}).unwrapped
    assert not v0.cfg.map.enabled and v1.cfg.map.enabled and on.cfg == v1.cfg
    assert "map" in v1.observation_space.spaces and "map" not in v0.observation_space.spaces
    assert v1.observation_space["map"].shape == (v1.cfg.map.lidar_beams,)
    assert set(crowdenv.ENV_IDS) >= set(V1.values())


@pytest.mark.parametrize("env_id", ["CrowdNav-ETH-v0", "CrowdNav-ETH-v1"])
def test_explicit_points_outside_the_extent_are_rejected(env_id: str) -> None:
    env = gym.make(env_id, predictor="none")
    with pytest.raises(ValueError, match=r"options\['start'\]: \[1000000.0, 1000000.0\] is outside"):
        env.reset(seed=0, options={"start": (1e6, 1e6)})
    with pytest.raises(ValueError, match=r"options\['goal'\].*outside the scene's extent"):
        env.reset(seed=0, options={"goal": (-1e3, 0.0)})


def test_explicit_points_inside_an_obstacle_are_rejected() -> None:
    m = load_map("zara1")
    ring = max(m.polygons, key=len)
    inside = ring.mean(axis=0)
    assert m.contains(inside[None])[0]
    env = gym.make(V1["zara1"], predictor="none")
    with pytest.raises(ValueError, match=r"options\['goal'\]: \[.*\]: it lies inside an obstacle"):
        env.reset(seed=0, options={"goal": inside})
    v0 = gym.make("CrowdNav-Zara1-v0", predictor="none")
    v0.reset(seed=0, options={"goal": inside})  # v0 has no map: accepted


def _drive_into_wall(scene: str) -> dict:
    """Start 1 m from the nearest obstacle surface, drive straight at it; the last step's info."""
    m = load_map(scene)
    env = gym.make(V1[scene], predictor="none", sampling={"clearance": 0.0})
    u = env.unwrapped
    u.reset(seed=0)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = u._bounds()
    while True:  # a free point 1.0-1.1 m from an obstacle and 2 m inside the bounds
        p = rng.uniform([x0 + 2, y0 + 2], [x1 - 2, y1 - 2])
        if not m.contains(p[None])[0] and 1.0 <= m.distance(p[None])[0] <= 1.1:
            break
    near = m.segments_near(p, 1.2)
    a, d = near[:, 0], near[:, 1] - near[:, 0]
    t = np.clip(((p - a) * d).sum(1) / (d * d).sum(1), 0, 1)
    closest = a + t[:, None] * d
    target = closest[np.argmin(np.linalg.norm(closest - p, axis=1))]
    for start_time in np.arange(0.0, 400.0, 7.3):  # a moment when nobody is near the way
        u.reset(seed=0, options={"start": p, "goal": p + (p - target), "start_time": float(start_time)})
        _, pos = u.world.replay.state_at(u.world.time)
        if not len(pos) or np.linalg.norm(pos - p, axis=1).min() > 3.0:
            break
    heading = u._heading()
    direction = (target - p) / np.linalg.norm(target - p)
    c, s = math.cos(heading), math.sin(heading)
    action = np.array([c * direction[0] + s * direction[1], -s * direction[0] + c * direction[1]])
    for _ in range(10):
        _, _, terminated, _, info = u.step(action.astype(np.float32))
        if terminated:
            return info
    raise AssertionError("the robot drove for 4 s without touching the obstacle 1 m away")


@pytest.mark.parametrize("scene", ["eth", "zara1"])
def test_driving_straight_into_a_wall_is_an_obstacle_collision(scene: str) -> None:
    info = _drive_into_wall(scene)
    assert info["collision"] and info["collision_kind"] == "obstacle"
    assert info["episode_metrics"]["collision_obstacle"] == 1.0
    assert info["episode_metrics"]["collision_robot_fault"] == 0.0


def test_the_map_observation_reads_the_ranges() -> None:
    env = gym.make(V1["hotel"], predictor="none")
    obs, _ = env.reset(seed=3)
    u = env.unwrapped
    beams = u.cfg.map.lidar_beams
    angles = u._heading() + 2 * np.pi * np.arange(beams) / beams
    expected = load_map("hotel").ranges(u.world.robot_position, angles, u.cfg.map.lidar_range)
    np.testing.assert_allclose(obs["map"], expected, rtol=1e-6)
    assert (obs["map"] >= u.cfg.robot.radius + u.cfg.map.obstacle_clearance - 1e-6).all()


def test_replay_is_unchanged_by_the_map() -> None:
    env = gym.make(V1["zara1"], predictor="none")
    env.reset(seed=1)
    u = env.unwrapped
    assert u.world.track is u.world.replay  # replay mode: everyone walks the recording


def _reactive_episodes(scene: str, episodes: int) -> int:
    """Goal-seeking episodes in the reactive mode; how often a pedestrian was inside an obstacle
    (and at least one pedestrian was simulated)."""
    m = load_map(scene)
    env = gym.make(V1[scene], predictor="none", pedestrians={"model": "reactive"})
    u = env.unwrapped
    inside = simulated = 0
    for seed in range(episodes):
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(np.array([1.0, 0.0], dtype=np.float32))
            done = terminated or truncated
            _, pos = u.world.track.state_at(u.world.time)
            inside += int(m.contains(pos).sum())
            simulated += int(u.world.simulated.sum())
        assert not m.contains(u.world.track.positions[:, u.world.modified].reshape(-1, 2)).any()
    assert simulated > 0
    return inside


def test_reactive_pedestrians_stay_out_of_obstacles() -> None:
    assert _reactive_episodes("zara1", 5) == 0


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
def test_reactive_pedestrians_stay_out_of_obstacles_over_200_episodes(scene: str) -> None:
    assert _reactive_episodes(scene, 40) == 0  # 40 per scene, 200 in all


def test_a_simulated_pedestrian_never_steps_into_an_obstacle() -> None:
    """The rule itself: a chosen move crossing an obstacle boundary, or ending inside one, becomes
    a wait at the current position (velocity 0); a free move is kept."""
    from crowdenv.data.trajectories import Recording
    from crowdenv.maps import SceneMap
    from crowdenv.sim import AvoidanceParams, CrowdWorld, PedestrianReplay

    box = SceneMap("box", (np.array([[-1.0, 0.5], [10.0, 0.5], [10.0, 0.7], [-1.0, 0.7]]),), (-2, -2, 12, 2))
    steps = np.repeat(np.arange(10), 2)
    ids = np.tile([1, 2], 10)
    xy = np.stack([np.repeat(np.arange(10) * 0.4, 2), np.tile([0.0, -1.0], 10)], axis=1)
    replay = PedestrianReplay.from_recording(Recording("synthetic", steps, ids, xy))
    params = AvoidanceParams(interaction_radius=4.0, rejoin_time=1.2, max_speed=2.0, time_horizon=3.0,
                             neighbour_distance=3.0, robot_margin=0.2, weight=1.0, rejoin_tolerance=0.01)
    world = CrowdWorld(replay, reactive=params, scene_map=box)
    world.reset(0, (8.0, -1.8))
    world.simulated[:] = True
    p = world.track.positions
    p[1, 0] = (0.4, 1.0)  # jumps over the wall
    p[1, 1] = (0.4, -0.9)  # a free move
    world._ped_velocity[:] = [(1.0, 2.5), (1.0, 0.25)]
    world._keep_out_of_obstacles(0)
    np.testing.assert_array_equal(p[1, 0], p[0, 0])
    np.testing.assert_array_equal(world._ped_velocity[0], [0.0, 0.0])
    np.testing.assert_array_equal(p[1, 1], [0.4, -0.9])
