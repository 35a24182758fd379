"""The simulator: replay fidelity, contacts at the expected step, success and timeout paths."""

from __future__ import annotations

import numpy as np
import pytest

from crowdenv.data import ANNOTATION_DT, load_recording
from crowdenv.envs.crowd_nav import CrowdNavEnv
from crowdenv.sim import CrowdWorld, PedestrianReplay

pytestmark = pytest.mark.usefixtures("real_data")


@pytest.fixture(scope="module")
def replay() -> PedestrianReplay:
    return PedestrianReplay.from_recording(load_recording("biwi_eth"))


def test_replay_grid_matches_the_file(replay: PedestrianReplay) -> None:
    rec = load_recording("biwi_eth")
    col = np.searchsorted(replay.ped_ids, rec.ped_ids)
    assert np.array_equal(replay.positions[rec.steps - rec.first_step, col], rec.xy)
    assert replay.present.sum() == len(rec.xy)


def test_bodies_follow_the_recording(replay: PedestrianReplay) -> None:
    world = CrowdWorld(replay)
    world.robot_max_speed = 1e4  # widens the proximity culling: every pedestrian is in the space
    k0 = int(np.argmax(replay.present.sum(axis=1)))  # the busiest moment
    world.reset(k0, (0.0, 0.0))
    checked = 0
    for _ in range(6 * world.substeps_per_frame):
        cols = world.pedestrian_columns()
        idx, expected = replay.state_at(world.time)
        at_frame = world._substep_count == 0
        moving = np.flatnonzero(replay.moving(world.step_index))
        assert sorted(cols) == sorted(moving.tolist()), "bodies appear and leave with their tracks"
        lookup = dict(zip(idx.tolist(), expected, strict=True))
        got = world.pedestrian_body_positions()
        want = np.array([lookup[c] for c in cols]).reshape(-1, 2)
        np.testing.assert_allclose(got, want, atol=1e-6)
        if at_frame:
            np.testing.assert_allclose(got, replay.positions[world.step_index, cols], atol=1e-6)
        checked += len(cols)
        world.advance(world.substep)
    assert checked > 0


def test_substeps_prevent_tunnelling(replay: PedestrianReplay) -> None:
    world = CrowdWorld(replay)
    fastest = 1.0 + replay.max_speed()
    assert fastest * world.substep <= 0.3 + 1e-9


def _collision_case(replay: PedestrianReplay) -> tuple[int, int, np.ndarray]:
    """A pedestrian walking for 15 steps from some step k; the robot stands where it will be."""
    for j in range(replay.present.shape[1]):
        steps = np.flatnonzero(replay.present[:, j])
        if len(steps) >= 20 and replay.speed[steps[5], j] > 0.8:
            return j, int(steps[2]), replay.positions[steps[2] + 6, j] + np.array([0.0, 0.1])
    raise AssertionError("no walking pedestrian found")


def _first_contact_step(replay: PedestrianReplay, k0: int, point: np.ndarray, gap: float) -> int:
    """Dense-time oracle: the control step (0.4 s) in which some centre first comes within gap."""
    for step in range(1, 40):
        for frac in np.linspace(0.0, 1.0, 401)[1:]:
            _, pos = replay.state_at((k0 + step - 1 + frac) * ANNOTATION_DT)
            if len(pos) and (np.linalg.norm(pos - point, axis=1) < gap).any():
                return step
    raise AssertionError("no contact")


def test_constructed_collision_at_expected_step(replay: PedestrianReplay) -> None:
    j, k0, point = _collision_case(replay)
    env = CrowdNavEnv("eth", predictor="none")
    expected = _first_contact_step(replay, k0, point, 0.6)
    # a goal 2 m away (inside the scene: a point outside its bounds is rejected); the robot stands
    env.reset(seed=0, options={"start_time": k0 * ANNOTATION_DT, "start": point, "goal": point + [0, 2]})
    for step in range(1, 40):
        _, reward, terminated, truncated, info = env.step(np.zeros(2))
        if terminated:
            break
    assert info["collision"] and step == expected
    assert reward == pytest.approx(-0.25, abs=1e-9)
    assert info["episode_metrics"]["collision"] == 1.0
    assert int(replay.ped_ids[j]) in info["collided_with"] or info["collided_with"]


def _quiet_spot(replay: PedestrianReplay, steps: int) -> tuple[int, np.ndarray]:
    """A time and place with nobody within 4 m for ``steps`` annotation steps."""
    xs = np.linspace(replay.bounds[0], replay.bounds[2], 12)
    ys = np.linspace(replay.bounds[1], replay.bounds[3], 12)
    for k in range(10, replay.num_steps - steps - 1, 7):
        window = replay.positions[k : k + steps + 1][replay.present[k : k + steps + 1]]
        for x in xs:
            for y in ys:
                p = np.array([x, y])
                if len(window) == 0 or np.linalg.norm(window - p, axis=1).min() > 4.0:
                    return k, p
    raise AssertionError("no quiet spot")


def test_success_path(replay: PedestrianReplay) -> None:
    from agents.baselines import GoalSeekingPolicy

    env = CrowdNavEnv("eth", predictor="none", bounds_margin=20.0)
    k, p = _quiet_spot(replay, 12)
    goal = p + np.array([2.05, 0.0])
    obs, _ = env.reset(seed=0, options={"start_time": k * ANNOTATION_DT, "start": p, "goal": goal})
    policy = GoalSeekingPolicy(env.cfg)
    total = 0.0
    for step in range(1, 20):
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
        total += reward
        if terminated or truncated:
            break
    assert info["is_success"] and terminated and not truncated
    assert step == 5  # 2.05 m at 1 m/s in 0.4 s steps: within the 0.3 m radius during step 5
    m = info["episode_metrics"]
    assert m["success"] == 1.0 and m["time_to_goal"] == pytest.approx(2.0)
    assert m["path_length"] == pytest.approx(2.0, abs=1e-6)
    assert total == pytest.approx(1.0 + 0.1 * 2.0, abs=1e-6)


def test_timeout_path(replay: PedestrianReplay) -> None:
    env = CrowdNavEnv("eth", predictor="none", time_limit=2.0, bounds_margin=20.0)
    k, p = _quiet_spot(replay, 8)
    env.reset(seed=0, options={"start_time": k * ANNOTATION_DT, "start": p, "goal": p + [9.0, 0.0]})
    for step in range(1, 10):
        _, reward, terminated, truncated, info = env.step(np.zeros(2))
        if terminated or truncated:
            break
    assert step == 5 and truncated and not terminated and info["timeout"]
    assert reward == 0.0
    m = info["episode_metrics"]
    assert m["timeout"] == 1.0 and np.isinf(m["time_to_goal"]) and m["path_length"] == 0.0


def test_out_of_bounds_terminates(replay: PedestrianReplay) -> None:
    env = CrowdNavEnv("eth", predictor="none")
    x0, y0, x1, y1 = replay.bounds
    start = np.array([x0 - 0.8, (y0 + y1) / 2])
    # the goal inside the scene (a point outside its bounds is rejected); the robot backs away from it
    env.reset(seed=0, options={"start": start, "goal": start + [5.0, 0.0]})
    _, reward, terminated, _, info = env.step(np.array([-1.0, 0.0]))
    assert terminated and info["out_of_bounds"] and reward < -0.2


def test_world_is_bit_for_bit_repeatable(replay: PedestrianReplay) -> None:
    def run() -> list[tuple[float, float]]:
        world = CrowdWorld(replay)
        world.reset(300, (3.0, 5.0))
        out = []
        for i in range(40):
            world.command(np.cos(i / 5.0), np.sin(i / 7.0))
            world.advance(ANNOTATION_DT)
            out.append(tuple(world.robot_position))
        return out

    assert run() == run()


def test_walls_block_and_count_as_collision(replay: PedestrianReplay) -> None:
    k, p = _quiet_spot(replay, 8)
    wall = (float(p[0] + 1.0), float(p[1] - 2.0), float(p[0] + 1.0), float(p[1] + 2.0))
    env = CrowdNavEnv("eth", predictor="none", walls=[list(wall)], bounds_margin=20.0)
    env.reset(seed=0, options={"start_time": k * ANNOTATION_DT, "start": p, "goal": p + [3.0, 0.0]})
    for _ in range(10):
        _, _, terminated, _, info = env.step(np.array([1.0, 0.0]))
        if terminated:
            break
    assert info["collision"] and "collided_with" not in info


def test_unicycle_kinematics(replay: PedestrianReplay) -> None:
    env = CrowdNavEnv(
        "eth", predictor="none", bounds_margin=20.0, robot={"kinematics": "unicycle"}
    )
    k, p = _quiet_spot(replay, 10)
    env.reset(seed=0, options={"start_time": k * ANNOTATION_DT, "start": p, "goal": p + [0.0, 9.0]})
    assert env.world.robot.angle == pytest.approx(np.pi / 2)  # starts facing the goal
    obs, *_ = env.step(np.array([1.0, 0.0]))  # straight ahead at 1 m/s for 0.4 s
    np.testing.assert_allclose(env.world.robot_position, p + [0.0, 0.4], atol=1e-9)
    np.testing.assert_allclose(obs["robot"][:2], [1.0, 0.0], atol=1e-6)  # robot frame: forward
    env.step(np.array([0.0, 1.0]))  # turn on the spot at max_angular_speed
    assert env.world.robot.angle == pytest.approx(np.pi / 2 + 1.5708 * 0.4, abs=1e-6)
    np.testing.assert_allclose(env.world.robot_position, p + [0.0, 0.4], atol=1e-9)


def test_history_padding_modes() -> None:
    from crowdenv.data import Recording

    rec = Recording(
        "walk", np.arange(3), np.zeros(3, dtype=np.int64), np.array([[0.0, 0.0], [0.4, 0.0], [0.8, 0.0]])
    )
    rp = PedestrianReplay.from_recording(rec)
    first, valid = rp.history(np.array([0]), 2, 5)
    assert valid.tolist() == [[False, False, True, True, True]]
    np.testing.assert_allclose(first[0, :, 0], [0.0, 0.0, 0.0, 0.4, 0.8])
    back, _ = rp.history(np.array([0]), 2, 5, pad="extrapolate")
    np.testing.assert_allclose(back[0, :, 0], [-0.8, -0.4, 0.0, 0.4, 0.8])
    single, _ = rp.history(np.array([0]), 0, 3, pad="extrapolate")
    np.testing.assert_allclose(single[0, :, 0], [0.0, 0.0, 0.0])
