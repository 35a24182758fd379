"""Planners over forecasts: the contact check, MPC, the privileged upper bound, the ground-truth
and static forecasters, the online KDE."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import crowdenv  # noqa: F401
from agents.baselines import GoalSeekingPolicy, StandStillPolicy
from agents.planners import MpcParams, MpcPlanner, MpcPolicy, PrivilegedPolicy
from agents.planners.collision import first_contact, first_contact_numpy
from crowdenv.envs.config import load_scenario
from crowdenv.envs.forecasts import GroundTruthForecaster
from predictor.constant_velocity import StaticPredictor

# --- contact check (pure) ---------------------------------------------------------------------


def test_contact_between_forecast_steps_known_answer():
    # robot standing at the origin; a pedestrian crossing from (0, -1.5) to (0, 1.5) in one 0.4 s
    # step: both knots are 1.5 m away (> reach 0.7 m), the contact is inside the interval
    knots = np.array([[[[0.0, -1.5]], [[0.0, 1.5]]]])  # (K=1, T+1=2, S=1, 2)
    t = first_contact(np.zeros((1, 2)), knots, None, 0.4, 0.7)
    assert t[0, 0, 0] == pytest.approx(0.4 * 0.8 / 3.0)  # |(-1.5 + 3u)| = 0.7 at u = 0.8/3
    # the same crossing passing 0.8 m to the side: no contact
    knots[..., 0] = 0.8
    assert np.isinf(first_contact(np.zeros((1, 2)), knots, None, 0.4, 0.7)).all()


def test_contact_moving_robot_and_validity():
    # robot at 1 m/s along x meets a pedestrian standing at (2, 0): contact when x = 2 - 0.7
    knots = np.tile(np.array([2.0, 0.0]), (1, 5, 1, 1))  # (1, 5, 1, 2): 0 .. 1.6 s
    t = first_contact(np.array([[1.0, 0.0]]), knots, None, 0.4, 0.7)
    assert t[0, 0, 0] == pytest.approx(1.3)
    # the pedestrian is there only at knot 3 (t = 1.2 s), when the robot is 0.8 m away: no contact
    valid = np.array([[False, False, False, True, False]])
    assert np.isinf(first_contact(np.array([[1.0, 0.0]]), knots, valid, 0.4, 0.7)[0, 0, 0])
    # ... and at knot 3 with the robot 0.6 m away (faster robot): contact at 1.2 s exactly
    assert first_contact(np.array([[1.2, 0.0]]), knots, valid, 0.4, 0.7)[0, 0, 0] == pytest.approx(1.2)


def test_numba_and_numpy_contact_agree():
    rng = np.random.default_rng(3)
    v = rng.uniform(-1, 1, (30, 2))
    knots = rng.uniform(-4, 4, (6, 1, 1, 2)) + np.cumsum(rng.normal(0, 0.5, (6, 13, 5, 2)), axis=1)
    valid = rng.random((6, 13)) > 0.2
    a = first_contact(v, knots, valid, 0.4, 0.7)
    b = first_contact_numpy(v, knots, valid, 0.4, 0.7)
    assert np.isfinite(a).sum() > 20
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


def test_pruned_contact_kernel_keeps_every_contact():
    """The kernel skips (candidate, pedestrian, interval) triples whose bounding boxes, grown by
    reach, do not meet: far pedestrians, lone valid knots, grazing contacts at exactly reach and
    piecewise-linear robot paths give the numpy reference's times."""
    rng = np.random.default_rng(11)
    for scale in (0.5, 3.0, 30.0):
        t = np.arange(13) * 0.4
        start = rng.uniform(-scale, scale, (8, 1, 1, 2))
        walk = rng.normal(0, 1, (8, 1, 1, 2)) * t[None, :, None, None]
        knots = start + walk + rng.normal(0, 0.3, (8, 13, 20, 2)) * np.sqrt(t)[None, :, None, None]
        valid = rng.random((8, 13)) > 0.4  # gaps and lone valid knots
        paths = np.cumsum(rng.normal(0, 0.4, (25, 13, 2)), axis=1)
        angle = rng.uniform(0, 2 * np.pi, 13)
        knots[0, :, 0] = paths[0] + 0.7 * np.stack([np.cos(angle), np.sin(angle)], axis=1)  # at reach
        for robot in (rng.uniform(-1, 1, (25, 2)), paths):
            a = first_contact(robot, knots, valid, 0.4, 0.7)
            b = first_contact_numpy(robot, knots, valid, 0.4, 0.7)
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
            assert np.array_equal(np.isinf(a), np.isinf(b))
        assert np.isfinite(a[0, 0]).any()  # the grazing pedestrian touches the first path
    # a pedestrian 50 m away is skipped whole: no contact for any candidate or sample
    far = np.full((1, 13, 4, 2), 50.0)
    assert np.isinf(first_contact(rng.uniform(-1, 1, (9, 2)), far, None, 0.4, 0.7)).all()


# --- MPC on a synthetic crossing (pure planner) -----------------------------------------------


def _crossing_observation(cfg, samples: int = 20, noise: float = 0.1) -> dict[str, np.ndarray]:
    """Goal 8 m ahead; a pedestrian 3 m ahead and 3 m to the right walking left at 1 m/s, so that
    it reaches the robot's straight path when a robot going straight at 1 m/s does."""
    k, t = cfg.observation.max_pedestrians, cfg.predictor.horizon
    rng = np.random.default_rng(0)
    pos, vel = np.array([3.0, -3.0]), np.array([0.0, 1.0])
    times = np.arange(1, t + 1) * 0.4
    pred = np.zeros((k, t, samples, 2))
    pred[0] = pos + (vel + rng.normal(0, noise, (1, samples, 2))) * times[:, None, None]
    peds = np.zeros((k, 5))
    peds[0] = [*pos, *vel, cfg.pedestrian_radius]
    mask = np.zeros(k)
    mask[0] = 1
    return {"robot": np.array([0, 0, 8.0, 0, cfg.robot.radius, 1.0], dtype=np.float32),
            "pedestrians": peds.reshape(-1).astype(np.float32), "pedestrian_mask": mask.astype(np.float32),
            "predictions": pred.reshape(-1).astype(np.float32)}


def test_mpc_avoids_a_crossing_pedestrian_that_goal_seeking_hits():
    cfg = load_scenario("eth")
    obs = _crossing_observation(cfg)
    straight = GoalSeekingPolicy(cfg).predict(obs)[0]
    knots = np.concatenate([np.broadcast_to(np.array([3.0, -3.0]), (1, 1, 20, 2)),
                            obs["predictions"].reshape(10, 12, 20, 2)[:1]], axis=1)
    reach = cfg.robot.radius + cfg.pedestrian_radius
    hit = first_contact(straight[None].astype(np.float64) * cfg.robot.max_speed, knots, None, 0.4, reach)
    assert (hit < 4.8).mean() > 0.9  # straight at the goal collides in most samples
    for policy in (MpcPolicy(cfg), MpcPolicy(cfg, source="velocity")):
        action = policy.predict(obs)[0]
        assert action.shape == (2,) and np.linalg.norm(action) <= 1 + 1e-6
        v = action[None].astype(np.float64) * cfg.robot.max_speed
        contact = first_contact(v, knots, None, 0.4, reach)
        assert (contact > MpcParams().chance_horizon).all()  # no sample hits it soon
        assert (contact < 4.8).mean() <= 0.2  # and few ever
        assert action[0] > 0  # and it still makes progress toward the goal
    # a batch of observations gives a batch of actions
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    assert MpcPolicy(cfg).predict(batch)[0].shape == (2, 2)


def test_two_stage_candidate_paths():
    from agents.planners.mpc import candidate_paths

    p = MpcParams(speeds=(1.0,), headings=4, second_speeds=(0.5,), second_headings=2, horizon_steps=3)
    first, paths, second = candidate_paths(p, 1.0, 0.4)
    assert first.shape == (15, 2) and paths.shape == (15, 4, 2) and second.shape == (15, 2)
    # candidate 1 * 3 + 1: first velocity (1, 0), then (0.5, 0): x = 0.4, 0.6, 0.8 at 0.4, 0.8, 1.2 s
    np.testing.assert_allclose(paths[4, :, 0], [0.0, 0.4, 0.6, 0.8])
    planner = MpcPlanner(p, 0.3, 0.3, 1.0)
    v = planner.plan(np.array([5.0, 0.0]), np.zeros((0, 4, 1, 2)), np.zeros((0, 4), dtype=bool))
    np.testing.assert_allclose(v, [1.0, 0.0])  # nobody around: straight at the goal


def test_mpc_params_and_policy_validation():
    with pytest.raises(ValueError, match="speeds"):
        MpcParams(speeds=(0.0, 1.0))
    with pytest.raises(ValueError, match="chance_threshold"):
        MpcParams(chance_threshold=1.5)
    with pytest.raises(ValueError, match="kinematics"):
        MpcPolicy(load_scenario("eth", {"robot": {"kinematics": "unicycle"}}))
    cfg = load_scenario("eth")
    obs = _crossing_observation(cfg)
    del obs["predictions"]
    with pytest.raises(KeyError, match="predictions"):
        MpcPolicy(cfg).predict(obs)
    assert np.array_equal(StandStillPolicy().predict(obs)[0], np.zeros(2, dtype=np.float32))


def test_mpc_settings_replace_the_defaults_and_bad_ones_are_named():
    """``mpc_params``: the given fields replace the defaults (ints read as floats where a float
    is meant, lists as tuples); an unknown name, a wrong kind or a bad value names the key."""
    from agents.planners import mpc_params

    assert mpc_params(None) == MpcParams()
    p = mpc_params({"safety_margin": 0.2, "chance_threshold": 0, "horizon_steps": 9, "speeds": [0.5, 1]})
    assert p == MpcParams(safety_margin=0.2, chance_threshold=0.0, horizon_steps=9, speeds=(0.5, 1.0))
    assert isinstance(p.chance_threshold, float)
    for bad, match in [({"margin": 0.2}, "opt.margin: not an MPC setting"),
                       ({"safety_margin": "wide"}, "opt.safety_margin: expected float"),
                       ({"headings": 2.5}, "opt.headings: expected int"),
                       ({"risk_weight": True}, "opt.risk_weight: expected float"),
                       ({"speeds": 1.0}, "opt.speeds: expected tuple"),
                       ({"chance_threshold": 2.0}, "opt: chance_threshold")]:
        with pytest.raises(ValueError, match=match):
            mpc_params(bad, "opt")


def test_mpc_spec_with_settings(tmp_path):
    """``mpc:<forecaster>[:<option>]@k=v,...``: the settings reach the planner and the row label;
    malformed or unknown ones are errors naming the spec."""
    from agents.specs import mpc_predictor, mpc_settings, policy_label

    spec = "mpc:constant_velocity:0.6@safety_margin=0.2,chance_threshold=0"
    assert mpc_settings(spec) == {"safety_margin": 0.2, "chance_threshold": 0}
    assert mpc_settings("mpc:social_implicit") == {}
    assert mpc_predictor(spec) == {"type": "constant_velocity", "noise_std": 0.6}
    assert policy_label(spec) == ("MPC (constant_velocity, noise 0.6 m/s, safety_margin 0.2, "
                                  "chance_threshold 0)")
    (tmp_path / "eth.pt").write_bytes(b"")
    weights = mpc_predictor(f"mpc:social_implicit:{tmp_path}@risk_weight=4", "eth")["weights"]
    assert weights == str(tmp_path / "eth.pt")
    for bad, match in [("mpc:constant_velocity:0@safety_margin", "'safety_margin': expected KEY=VALUE"),
                       ("mpc:constant_velocity:0@margin=1", "margin: not an MPC setting")]:
        with pytest.raises(ValueError, match=match):
            mpc_predictor(bad)


@pytest.mark.usefixtures("real_data")
def test_mpc_spec_settings_are_the_planners():
    """The built planner holds the spec's settings; the default values spelt out give the
    default planner's episodes."""
    from agents.evaluate import episode_results
    from agents.specs import build

    _, policy = build("mpc:constant_velocity:0@safety_margin=0.3,horizon_steps=9", "eth")
    assert policy.planner.params == MpcParams(safety_margin=0.3, horizon_steps=9)
    same = episode_results("mpc:constant_velocity:0@safety_margin=0.1", "eth", [0, 1])
    assert same == episode_results("mpc:constant_velocity:0", "eth", [0, 1])


# --- forecasters ------------------------------------------------------------------------------


def test_noise_std_zero_is_accepted_and_negative_rejected():
    cfg = load_scenario("eth", {"predictor": {"type": "constant_velocity", "noise_std": 0.0}})
    assert cfg.predictor.noise_std == 0
    with pytest.raises(ValueError, match="noise_std"):
        load_scenario("eth", {"predictor": {"noise_std": -0.1}})


def test_static_predictor_repeats_the_current_position():
    h = np.cumsum(np.ones((3, 8, 2)), axis=1)
    out = StaticPredictor(horizon=12).predict(h, 4, np.random.default_rng(0))
    assert out.shape == (3, 12, 4, 2)
    np.testing.assert_array_equal(out, np.broadcast_to(h[:, -1][:, None, None], out.shape))


class _Replay:
    """A two-pedestrian replay: the second track ends after step 2."""

    num_steps = 6
    positions = np.stack([np.stack([np.arange(6.0), np.zeros(6)], 1),
                          np.stack([np.zeros(6), np.arange(6.0)], 1)], axis=1)  # (6, 2, 2)
    present = np.array([[True, True]] * 3 + [[True, False]] * 3)

    def future(self, idx, k, length):
        from crowdenv.sim.replay import PedestrianReplay

        return PedestrianReplay.future(self, idx, k, length)  # type: ignore[arg-type]


def test_ground_truth_forecaster_holds_the_last_position_of_an_ended_track():
    r = _Replay()
    r.positions[3:, 1] = np.nan
    out = GroundTruthForecaster(horizon=4).from_replay(r, np.array([0, 1]), 1, 2)  # steps 2..5
    assert out.shape == (2, 4, 2, 2)
    np.testing.assert_array_equal(out[0, :, 0, 0], [2, 3, 4, 5])
    np.testing.assert_array_equal(out[1, :, 1, 1], [2, 2, 2, 2])  # ended at step 2: held there
    assert np.isfinite(out).all()


@pytest.mark.usefixtures("real_data")
def test_mpc_ground_truth_forecasts_equal_the_replays_future():
    env = gym.make("CrowdNav-Zara1-v0", predictor={"type": "ground_truth", "num_samples": 1})
    obs, _ = env.reset(seed=3, options={"window": "eval"})
    u, cfg = env.unwrapped, env.unwrapped.cfg
    obs, _, term, trunc, _ = env.step(np.array([0.3, 0.0], dtype=np.float32))
    assert not (term or trunc)
    replay, k = u.world.replay, int(round(u.world.time / 0.4))
    cols, pos = replay.state_at(u.world.time)
    origin = u.world.robot_position
    goal = u.goal - origin
    angle = math.atan2(goal[1], goal[0])
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    peds = obs["pedestrians"].reshape(10, 5)
    pred = obs["predictions"].reshape(10, 12, 1, 2)
    n = int(obs["pedestrian_mask"].sum())
    assert n >= 1
    checked = 0
    for i in range(n):  # match observed pedestrians to replay columns by current position
        j = int(np.argmin(np.linalg.norm((pos - origin) @ rot - peds[i, :2], axis=1)))
        fut, valid = replay.future(np.array([cols[j]]), k, 12)
        if not valid.all():
            continue
        np.testing.assert_allclose(pred[i, :, 0], (fut[0] - origin) @ rot, atol=1e-4)
        checked += 1
    assert checked >= 1
    assert u.cfg.predictor.type == "ground_truth" and cfg.predictor.num_samples == 1


def test_online_kde_is_reported_for_clouds_and_absent_for_deterministic_forecasts():
    from crowdenv.envs.forecast_metrics import OnlineForecastMetrics

    replay = _Replay()
    truth = replay.positions[1:3, 0]  # pedestrian 0 at steps 1, 2
    rng = np.random.default_rng(0)
    values = {}
    for name, spread in (("cloud", 0.2), ("point", 0.0)):
        m = OnlineForecastMetrics(horizon=2)
        samples = truth[None, :, None, :] + spread * rng.standard_normal((1, 2, 20, 2))
        m.add(0, np.array([0]), samples)
        m.reveal(2, replay)  # type: ignore[arg-type]
        m.finish()
        values[name] = m.values()
    assert values["cloud"]["pred_count"] == 1 and np.isfinite(values["cloud"]["pred_kde"])
    assert values["point"]["pred_count"] == 1 and "pred_kde" not in values["point"]


# --- env-level: a real crossing, privileged isolation -----------------------------------------

# Zara1 training-window episode (found with seed 20045): goal-seeking walks into a pedestrian
# crossing its path after about 5 m
CROSSING = {"recording": "crowds_zara01", "start_time": 44.8, "start": (2.07, 4.37), "goal": (11.02, 3.71)}


def _episode(env, policy) -> dict[str, float]:
    obs, _ = env.reset(seed=0, options={"window": "train", **CROSSING})
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            return info["episode_metrics"]


@pytest.mark.usefixtures("real_data")
def test_planners_avoid_a_recorded_crossing_pedestrian_that_goal_seeking_hits():
    from agents.specs import build

    goal_env, goal = build("goal", "zara1")
    assert _episode(goal_env, goal)["collision"]
    for spec in ("mpc:constant_velocity", "mpc:ground_truth", "mpc:constant_velocity:0", "privileged"):
        env, policy = build(spec, "zara1")
        m = _episode(env, policy)
        assert m["success"] and not m["collision"], spec


class _NoFuture(dict):
    """An observation that fails the test if its forecasts are read."""

    def __getitem__(self, key):
        if key in ("predictions", "prediction_mean", "prediction_cov"):
            raise AssertionError(f"the privileged planner read the observation's {key!r}")
        return super().__getitem__(key)


@pytest.mark.usefixtures("real_data")
def test_privileged_never_reads_the_future_through_the_observation():
    env = gym.make("CrowdNav-ETH-v0", predictor={"type": "constant_velocity"})
    policy = PrivilegedPolicy(env)
    obs, _ = env.reset(seed=5, options={"window": "eval"})
    for _ in range(10):
        reference = policy.predict(None)[0]
        garbage = {k: np.full_like(v, 1e3) for k, v in obs.items()}
        for o in (obs, garbage, _NoFuture(obs)):
            np.testing.assert_array_equal(policy.predict(o)[0], reference)
        obs, _, term, trunc, _ = env.step(reference)
        if term or trunc:
            break


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_evaluate_builds_planner_rows_with_paired_tests(tmp_path):
    from agents.evaluate import main
    from agents.specs import mpc_predictor

    specs = ["stand_still", "mpc:constant_velocity", "mpc:constant_velocity:0", "privileged"]
    rows = main(["--scenes", "hotel", "--episodes", "3", "--out", str(tmp_path), "--policies", *specs])
    labels = [r["policy"] for r in rows]
    assert labels == ["stand-still", "MPC (constant_velocity)", "MPC (constant_velocity, noise 0 m/s)",
                      "privileged (upper bound)"]
    assert rows[0]["success"] == 0.0  # the inert robot never reaches a goal 8 m away
    md = (tmp_path / "results.md").read_text()
    assert "| p (collision) |" in md and "upper bound" in md
    assert mpc_predictor("mpc:ground_truth") == {"type": "ground_truth", "num_samples": 1}
    with pytest.raises(ValueError, match="forecaster"):
        mpc_predictor("mpc:oracle")
    with pytest.raises(ValueError, match="is mpc:constant_velocity:0"):  # the MPC on observed velocities
        mpc_predictor("mpc:none")
    with pytest.raises(SystemExit):
        main(["--policies", "mpc:static:0.3", "--episodes", "1"])


def test_mpc_spec_with_a_weights_folder(tmp_path):
    """``mpc:social_implicit:<folder>`` loads ``<folder>/<scene>.pt`` instead of the shipped
    file; a missing folder or file is an error naming it."""
    from agents.specs import mpc_predictor, policy_label

    (tmp_path / "eth.pt").write_bytes(b"")
    spec = f"mpc:social_implicit:{tmp_path}"
    assert mpc_predictor(spec) == {"type": "social_implicit"}
    assert mpc_predictor(spec, "eth") == {"type": "social_implicit", "weights": str(tmp_path / "eth.pt")}
    assert policy_label(spec) == f"MPC (social_implicit, weights {tmp_path})"
    with pytest.raises(ValueError, match="hotel.pt"):
        mpc_predictor(spec, "hotel")
    with pytest.raises(ValueError, match="does not exist"):
        mpc_predictor(f"mpc:social_implicit:{tmp_path / 'missing'}")
    with pytest.raises(ValueError, match="noise level"):
        mpc_predictor("mpc:static:0.3")


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_mpc_on_a_weights_folder_with_the_shipped_file_runs_the_same_episodes(tmp_path):
    """A folder holding a copy of the shipped weights gives the shipped planner's episodes; one
    whose file lacks the recentring (an older file's form) gives other forecasts, so it is read."""
    import json
    import shutil
    from pathlib import Path

    import torch

    import predictor
    from agents.evaluate import main

    shipped = Path(predictor.__file__).with_name("weights") / "hotel.pt"
    same, other = tmp_path / "same", tmp_path / "other"
    same.mkdir()
    other.mkdir()
    shutil.copy(shipped, same / "hotel.pt")
    ck = torch.load(shipped, map_location="cpu", weights_only=True)
    meta = json.loads(ck["meta"])
    del meta["recentre_weight"]
    torch.save({**ck, "meta": json.dumps(meta)}, other / "hotel.pt")
    rows = main(["--scenes", "hotel", "--episodes", "2", "--out", str(tmp_path / "out"), "--policies",
                 "mpc:social_implicit", f"mpc:social_implicit:{same}", f"mpc:social_implicit:{other}"])
    assert [r["policy"] for r in rows] == ["MPC (social_implicit)", f"MPC (social_implicit, weights {same})",
                                           f"MPC (social_implicit, weights {other})"]
    assert rows[0]["per_episode"] == rows[1]["per_episode"]
    assert rows[0]["pred_ade"] == rows[1]["pred_ade"]  # the same forecasts, not only outcomes
    assert rows[2]["pred_ade"] != rows[0]["pred_ade"]


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_evaluate_on_the_training_windows(tmp_path):
    """``--window train`` runs the same seeds on the training windows: other episodes, labelled
    as such in the row, the JSON and the markdown caption."""
    import json

    from agents.evaluate import main

    args = ["--scenes", "hotel", "--episodes", "3", "--policies", "goal"]
    train = main([*args, "--window", "train", "--out", str(tmp_path / "train")])
    evaluation = main([*args, "--out", str(tmp_path / "eval")])
    assert train[0]["window"] == "train" and evaluation[0]["window"] == "eval"
    assert train[0]["path_length"] != evaluation[0]["path_length"]
    assert json.loads((tmp_path / "train" / "results.json").read_text())["window"] == "train"
    assert "(training windows, seeds 0..2)" in (tmp_path / "train" / "results.md").read_text()


@pytest.mark.slow
@pytest.mark.usefixtures("real_data", "local_ray")
def test_tune_mpc_on_ray_gives_the_figures_of_one_process(monkeypatch):
    """``tune_mpc --ray`` runs the same episodes as Ray tasks (here 3 chunks of 2): the same
    episodes in seed order, so the same figures."""
    from agents.tools import tune_mpc
    from agents.tools.tune_mpc import outcomes, score

    monkeypatch.setattr(tune_mpc, "CHUNK_EPISODES", 2)
    p = MpcParams(safety_margin=0.2)
    serial = outcomes(["mpc:constant_velocity:0"], "eth", p, 10_000, 6)
    assert outcomes(["mpc:constant_velocity:0"], "eth", p, 10_000, 6, use_ray=True) == serial
    spec = ["mpc:constant_velocity:0"]
    assert score(spec, "eth", p, 6, 10_000, use_ray=True) == score(spec, "eth", p, 6, 10_000)


@pytest.mark.usefixtures("real_data")
def test_tune_mpc_confirmation_is_paired_and_agrees_with_the_scores():
    """``confirm``: the same settings on both sides differ in no episode (p = 1); other settings
    give the success rates ``score`` gives on the same seeds."""
    from agents.tools.tune_mpc import confirm, score

    same = confirm(["mpc:constant_velocity:0"], "eth", MpcParams(), MpcParams(), 5, 20_000)
    assert same == [{"spec": "mpc:constant_velocity:0", "start": same[0]["start"], "chosen": same[0]["start"],
                     "won": 0, "lost": 0, "p": 1.0}]
    wide = MpcParams(safety_margin=0.4)
    row = confirm(["mpc:constant_velocity:0"], "eth", MpcParams(), wide, 5, 20_000)[0]
    assert row["start"] == score(["mpc:constant_velocity:0"], "eth", MpcParams(), 5, 20_000)[0]
    assert row["chosen"] == score(["mpc:constant_velocity:0"], "eth", wide, 5, 20_000)[0]
    assert row["chosen"] - row["start"] == pytest.approx((row["won"] - row["lost"]) / 5)
