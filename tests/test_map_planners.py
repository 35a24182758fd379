"""The planners and ORCA against a wall seen through the observation's map ranges (known answers)."""

from __future__ import annotations

import numpy as np

from agents.baselines import OrcaPolicy
from agents.planners import MpcParams, MpcPlanner
from agents.planners.mpc import obstacle_hits
from crowdenv.envs.config import load_scenario
from crowdenv.maps import SceneMap

BEAMS = 16
#: a wall across the robot frame's x axis 1.5 m ahead, from y = -5 to 5 m
WALL = SceneMap("wall", (np.array([[1.5, -5.0], [1.7, -5.0], [1.7, 5.0], [1.5, 5.0]]),),
                (-9.0, -9.0, 9.0, 9.0))


def _ranges() -> np.ndarray:
    return WALL.ranges(np.zeros(2), 2 * np.pi * np.arange(BEAMS) / BEAMS, 8.0)


def test_obstacle_hits_known_answers() -> None:
    r = _ranges()
    np.testing.assert_allclose(r[0], 1.5)
    paths = np.array([
        [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.5, 0.0]],  # straight at the wall: reaches it
        [[0.0, 0.0], [0.3, 0.0], [0.6, 0.0], [0.9, 0.0]],  # stops 0.6 m short (radius 0.3)
        [[0.0, 0.0], [-0.5, 0.0], [-1.0, 0.0], [-1.5, 0.0]],  # away from it
        [[0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [0.0, 3.0]],  # along it
    ])
    assert obstacle_hits(paths, r, 0.3).tolist() == [True, False, False, False]


def test_mpc_never_chooses_a_velocity_into_the_wall() -> None:
    planner = MpcPlanner(MpcParams(), 0.3, 0.3, 1.0)
    empty = np.zeros((0, 13, 1, 2))
    valid = np.zeros((0, 13), dtype=bool)
    goal = np.array([5.0, 0.0])  # behind the wall
    blind = planner.plan(goal, empty, valid)
    assert blind[0] == 1.0  # without the map: straight at the goal, full speed
    v = planner.plan(goal, empty, valid, _ranges(), 0.3)
    assert not np.allclose(v, blind)
    held = v[None, None, :] * (np.arange(6) * 0.4)[None, :, None]  # over the 2 s chance horizon
    assert not obstacle_hits(held, _ranges(), 0.3)[0]
    assert v[0] > 0.0  # still makes progress towards the goal


def test_orca_keeps_off_the_wall() -> None:
    cfg = load_scenario("eth", {"predictor": {"type": "none"}, "map": {"enabled": True}})
    policy = OrcaPolicy(cfg)
    robot = np.array([0.0, 0.0, 5.0, 0.0, 0.3, 1.0])  # at rest, goal 5 m ahead behind the wall
    peds, mask = np.zeros(50), np.zeros(10)
    assert policy.velocity(robot, peds, mask)[0] == 1.0  # no map: straight on
    v = policy.velocity(robot, peds, mask, _ranges())
    assert v[0] * 0.4 < 1.5 - 0.3  # keeps its radius off the wall over the step
    action, _ = policy.predict({"robot": robot, "pedestrians": peds, "pedestrian_mask": mask,
                                "map": _ranges().astype(np.float32)})
    np.testing.assert_allclose(action, np.array(v) / cfg.robot.max_speed, rtol=1e-6)


def test_a_ppo_pipeline_on_v1_observes_the_scaled_ranges(real_data: None) -> None:
    from agents.ppo.pipeline import make_env, pipeline_for

    pipe = pipeline_for("none", scene_map=True)
    assert "map" in pipe["keys"] and "map" not in pipeline_for("none")["keys"]
    env = make_env("CrowdNav-Zara1-v1", pipe)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs) and 0.0 < obs["map"].max() <= 1.0
