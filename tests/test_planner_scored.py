"""Planner-scored policies: the MPC's per-candidate terms in the observation
(agents/ppo/planner_features.py) and a categorical policy that starts as the MPC
(agents/ppo/planner_scored.py)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.planners.mpc import MpcParams, MpcPlanner
from agents.ppo.candidate_actions import candidate_actions
from agents.ppo.pipeline import make_env, pipeline_for
from agents.ppo.planner_features import CHOICE_KEY, COST_FEATURES, COSTS_KEY, PlannerFeatures, cost_features
from agents.ppo.planner_scored import (
    INIT_WEIGHTS,
    WEIGHT_SCALE,
    PlannerScoredPolicy,
    init_weights_for_planner,
)

CHOSEN = COST_FEATURES.index("chosen")


def test_cost_features_of_a_known_encounter() -> None:
    """One pedestrian standing 1 m straight ahead of the robot: candidates into it carry risk and
    chance and are infeasible, the goal-ward ones make progress, and "chosen" marks the plan."""
    p = MpcParams()
    planner = MpcPlanner(p, robot_radius=0.3, pedestrian_radius=0.3, max_speed=1.0)
    knots = np.broadcast_to(np.array([1.0, 0.0]), (1, p.horizon_steps + 1, 4, 2)).copy()
    v = planner.plan(np.array([5.0, 0.0]), knots, np.ones((1, p.horizon_steps + 1), dtype=bool))
    x = cost_features(planner.last_scores, planner.last_choice, planner.horizon)
    fan = candidate_actions()
    assert x.shape == (len(fan), len(COST_FEATURES)) and x.dtype == np.float32
    assert np.all(np.abs(x) <= 1.0)
    assert x[:, CHOSEN].sum() == 1.0 and int(np.argmax(x[:, CHOSEN])) == planner.last_choice
    np.testing.assert_allclose(fan[planner.last_choice], v, atol=1e-6)
    # full speed at the pedestrian: the best progress (-1: 1 m closer to the goal in 1 s) and a
    # contact when the gap is down to 0.3 + 0.3 + 0.1 m, at 0.3 s
    straight = int(np.argmax(fan[:, 0]))
    progress, risk, chance, feasible, ttc = (x[straight, COST_FEATURES.index(k)] for k in
                                             ("progress", "risk", "chance", "feasible", "time_to_contact"))
    assert progress == pytest.approx(-1.0, abs=1e-6) and chance == 1.0 and feasible == 0.0
    assert risk == pytest.approx(math.exp(-0.3 / p.risk_tau), rel=1e-3)
    assert ttc == pytest.approx(0.3 / (p.horizon_steps * planner.dt), rel=1e-3)
    assert x[0, COST_FEATURES.index("progress")] == 0.0  # standing still: no progress, no contact
    assert x[0, COST_FEATURES.index("risk")] == 0.0 and x[0, COST_FEATURES.index("feasible")] == 1.0
    assert x[planner.last_choice, COST_FEATURES.index("feasible")] == 1.0


def test_planner_costs_need_candidate_actions() -> None:
    with pytest.raises(ValueError, match="planner_costs: needs actions 'candidates'"):
        pipeline_for("social_implicit", planner_costs=True)
    pl = pipeline_for("none", actions="candidates", planner_costs=True)
    assert pl["planner_costs"] == "velocity" and COSTS_KEY in pl["keys"] and CHOICE_KEY in pl["keys"]
    pl = pipeline_for("social_implicit", actions="candidates", planner_costs=True)
    assert pl["planner_costs"] == "samples"
    assert "planner_costs" not in pipeline_for("none", actions="candidates")  # stored pipelines unchanged
    assert "planner" not in pipeline_for("none", actions="candidates", planner_costs=True, planner={})
    with pytest.raises(ValueError, match="runs no MPC"):
        pipeline_for("none", actions="candidates", planner={"safety_margin": 0.2})


@pytest.mark.usefixtures("real_data")
def test_pipeline_planner_settings_reach_the_wrappers_mpc() -> None:
    """A pipeline's ``planner`` settings are the MPC's inside the planner-features wrapper;
    settings that would change the candidates are refused."""
    from agents.specs import planner_settings as parse_planner_set

    settings = parse_planner_set(["safety_margin=0.2", "chance_threshold=0"])
    scored = pipeline_for("none", actions="candidates", planner_costs=True, planner=settings)
    env = make_env("CrowdNav-ETH-v0", scored)
    costs = env
    while not isinstance(costs, PlannerFeatures):
        costs = costs.env
    assert costs._policy.planner.params == MpcParams(safety_margin=0.2, chance_threshold=0.0)
    env.close()
    with pytest.raises(ValueError, match="planner.headings: the candidate velocities are fixed"):
        make_env("CrowdNav-ETH-v0", {**scored, "planner": {"headings": 36}})
    with pytest.raises(ValueError, match="--planner-set 'safety_margin': expected KEY=VALUE"):
        parse_planner_set(["safety_margin"])


@pytest.mark.usefixtures("real_data")
def test_planner_costs_env_passes_the_checkers_and_marks_the_mpc_action(check_wrapped_env) -> None:  # noqa: ANN001
    from agents.planners import MpcPolicy

    pipe = pipeline_for("constant_velocity", actions="candidates", planner_costs=True)
    env = make_env("CrowdNav-ETH-v0", pipe, "train")
    check_wrapped_env(env)
    # the "chosen" row is what the MPC does on the same (unscaled) observation
    raw = gym.make("CrowdNav-ETH-v0", config={"predictor": {"type": "constant_velocity"}, "window": "train"})
    mpc = MpcPolicy(raw.unwrapped.cfg, source="samples")
    obs, _ = env.reset(seed=4)
    raw_obs, _ = raw.reset(seed=4)
    for _ in range(15):
        assert env.observation_space.contains(obs)
        x = obs[COSTS_KEY].reshape(-1, len(COST_FEATURES))
        choice = int(np.argmax(x[:, CHOSEN]))
        np.testing.assert_allclose(candidate_actions()[choice], mpc.act(raw_obs), atol=1e-6)
        np.testing.assert_array_equal(obs[CHOICE_KEY], x[choice])
        obs, _, term, trunc, _ = env.step(choice)
        raw_obs, _, raw_term, raw_trunc, _ = raw.step(candidate_actions()[choice])
        assert (term, trunc) == (raw_term, raw_trunc)
        if term or trunc:
            break
    bare = gym.make("CrowdNav-ETH-v0", config={"predictor": {"type": "none"}})
    with pytest.raises(ValueError, match="needs forecast clouds"):
        PlannerFeatures(bare, "samples")
    with pytest.raises(ValueError, match="source"):
        PlannerFeatures(bare, "oracle")


def _policy(space: gym.spaces.Dict, action_space: gym.spaces.Space) -> PlannerScoredPolicy:
    from agents.ppo.encoder import PedestrianEncoder

    return PlannerScoredPolicy(space, action_space, lambda _: 3e-4, net_arch=[32, 32],
                                  features_extractor_class=PedestrianEncoder, share_features_extractor=False)


def _space(n_candidates: int = 97) -> gym.spaces.Dict:
    box = gym.spaces.Box
    return gym.spaces.Dict({
        "robot": box(-10, 10, (6,), np.float32), "pedestrians": box(-10, 10, (10,), np.float32),
        "pedestrian_mask": box(0, 1, (2,), np.float32),
        COSTS_KEY: box(-1, 1, (n_candidates * len(COST_FEATURES),), np.float32),
        CHOICE_KEY: box(-1, 1, (len(COST_FEATURES),), np.float32),
    })


def _costs(progress: np.ndarray, choices: np.ndarray) -> torch.Tensor:
    """(B, C * F) cost rows: every candidate allowed and without risk, the given progress, the
    given MPC picks."""
    b, c = progress.shape
    x = np.zeros((b, c, len(COST_FEATURES)), dtype=np.float32)
    x[..., COST_FEATURES.index("progress")] = progress
    x[..., COST_FEATURES.index("feasible")] = 1.0
    x[np.arange(b), choices, CHOSEN] = 1.0
    return torch.as_tensor(x.reshape(b, -1))


def test_untrained_scored_policy_is_the_mpc() -> None:
    """Known answers: before training the policy's logits are the MPC's score in INIT_WEIGHTS
    (up to the near-zero initial bias), so its most likely candidate is the MPC's pick, taken with
    probability e^3 / (e^3 + 96) when all candidates score alike; gradients reach the new
    weights, which the optimizer holds."""
    torch.manual_seed(0)
    space = _space()
    policy = _policy(space, gym.spaces.Discrete(97))
    # the picked candidate's terms join the robot features of both encoders
    for encoder in (policy.pi_features_extractor, policy.vf_features_extractor):
        assert encoder.robot_keys == ("robot", CHOICE_KEY)
        assert encoder.robot_net[0].in_features == 6 + len(COST_FEATURES)
    rng = np.random.default_rng(0)
    obs = {k: torch.as_tensor(np.stack([s.sample() for _ in range(8)])) for k, s in space.spaces.items()}
    choices = rng.integers(0, 97, size=8)
    obs[COSTS_KEY] = _costs(np.zeros((8, 97)), choices)
    probs = policy.get_distribution(obs).distribution.probs
    np.testing.assert_array_equal(probs.argmax(1).numpy(), choices)
    chosen = math.exp(INIT_WEIGHTS["chosen"])
    np.testing.assert_allclose(probs[torch.arange(8), torch.as_tensor(choices)].detach().numpy(),
                               chosen / (chosen + 96), atol=0.01)
    # the MPC's pick is its best progress: the policy agrees, and ranks the others by progress
    # (up to the initial bias of order 0.01 logits)
    progress = -rng.uniform(0.0, 1.0, size=(8, 97))
    best = progress.argmin(1)
    obs[COSTS_KEY] = _costs(progress, best)
    probs = policy.get_distribution(obs).distribution.probs.detach().numpy()
    np.testing.assert_array_equal(probs.argmax(1), best)
    for p_row, g_row in zip(probs, progress, strict=True):
        rank_p, rank_g = np.argsort(np.argsort(-p_row)), np.argsort(np.argsort(g_row))
        assert np.corrcoef(rank_p, rank_g)[0, 1] > 0.99
    actions, values, log_prob = policy(obs, deterministic=True)
    np.testing.assert_array_equal(actions.numpy(), best)
    v, lp, entropy = policy.evaluate_actions(obs, actions)
    torch.testing.assert_close(lp, log_prob)
    (-lp.mean()).backward()
    assert policy.cost_weights.grad is not None and policy.weight_net.weight.grad is not None
    held = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert id(policy.cost_weights) in held and id(policy.weight_net.weight) in held
    # stored divided by weight_scale, restored by SB3's save/load through the constructor
    stored = policy.cost_weights[CHOSEN].detach().item()
    assert policy.weight_scale * stored == pytest.approx(INIT_WEIGHTS["chosen"])
    kwargs = policy._get_constructor_parameters()
    assert kwargs["init_weights"] == INIT_WEIGHTS and kwargs["weight_scale"] == policy.weight_scale


def test_initial_weights_follow_the_planners_risk_weight() -> None:
    """With ``--planner-set risk_weight=2`` the initial score is -4 x (progress + 2 risk), i.e.
    -4 x the MPC's own score with that setting, for every candidate of a known encounter."""
    assert init_weights_for_planner(None, None) == INIT_WEIGHTS
    assert init_weights_for_planner(None, {"safety_margin": 0.2}) == INIT_WEIGHTS
    w = init_weights_for_planner(None, {"risk_weight": 2.0})
    assert w["risk"] == pytest.approx(-8.0) and w["progress"] == INIT_WEIGHTS["progress"]
    assert {k: v for k, v in w.items() if k != "risk"} == {
        k: v for k, v in INIT_WEIGHTS.items() if k != "risk"}
    p = MpcParams(risk_weight=2.0)
    planner = MpcPlanner(p, robot_radius=0.3, pedestrian_radius=0.3, max_speed=1.0)
    knots = np.broadcast_to(np.array([1.5, 0.2]), (1, p.horizon_steps + 1, 4, 2)).copy()
    planner.plan(np.array([5.0, 0.0]), knots, np.ones((1, p.horizon_steps + 1), dtype=bool))
    x = cost_features(planner.last_scores, planner.last_choice, planner.horizon)
    progress, risk = (x[:, COST_FEATURES.index(k)] for k in ("progress", "risk"))
    score = w["progress"] * progress + w["risk"] * risk
    assert np.ptp(planner.last_scores["risk"]) > 0  # the risk term matters in this encounter
    np.testing.assert_allclose(score, -4.0 * planner.last_scores["score"], rtol=1e-5, atol=1e-5)
    from agents.train_ppo import planner_scored_settings

    hp = {"planner_scored": {"init_weights": INIT_WEIGHTS, "weight_scale": WEIGHT_SCALE}}
    tuned = planner_scored_settings(hp, pipeline_for("none", actions="candidates", planner_costs=True,
                                                 planner={"risk_weight": 2.0}))
    assert tuned == {"init_weights": w, "weight_scale": WEIGHT_SCALE}
    plain = planner_scored_settings(hp, pipeline_for("none", actions="candidates", planner_costs=True))
    assert plain == hp["planner_scored"]


def test_scored_policy_refuses_what_it_cannot_score() -> None:
    with pytest.raises(ValueError, match="Discrete"):
        _policy(_space(), gym.spaces.Box(-1, 1, (2,), np.float32))
    with pytest.raises(ValueError, match="candidates"):
        _policy(_space(96), gym.spaces.Discrete(97))
    space = _space()
    with pytest.raises(ValueError, match="unknown terms"):
        PlannerScoredPolicy(space, gym.spaces.Discrete(97), lambda _: 3e-4, init_weights={"speed": 1.0})
    with pytest.raises(ValueError, match="weight_scale"):
        PlannerScoredPolicy(space, gym.spaces.Discrete(97), lambda _: 3e-4, weight_scale=0.0)
    del space.spaces[COSTS_KEY]
    with pytest.raises(KeyError, match=COSTS_KEY):
        _policy(space, gym.spaces.Discrete(97))


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_scored_policy_trains_ships_and_evaluates_as_the_mpc(tmp_path, capsys) -> None:  # noqa: ANN001
    """``--actions candidates --planner-costs on --planner-set ...`` end to end: no warm start by default,
    the run starts as the MPC with those settings, the shipped folder rebuilds the pipeline in
    ``evaluate.py`` (its ``ship.py`` note in the label) and, untrained (0 PPO updates), drives
    exactly the episodes of ``mpc:constant_velocity:0@<the settings>``."""
    from agents import train_ppo
    from agents.evaluate import episode_results
    from agents.files import load_yaml
    from agents.specs import policy_label
    from agents.tools.ship import ship

    run = train_ppo.main(["--recipe", "behaviour_cloning",
                          "--timesteps", "256", "--n-envs", "1", "--predictor", "none",
                          "--actions", "candidates", "--planner-costs", "on", "--critic-warmup", "1",
                          "--planner-set", "safety_margin=0.3",
                          "--eval-freq", "256", "--eval-episodes", "1", "--out", str(tmp_path / "run"),
                          "--no-progress", "--hyperparams", str(_hyperparams(tmp_path))])
    cfg = load_yaml(run / "config.yml")
    assert cfg["pipeline"]["planner_costs"] == "velocity" and cfg["policy"].endswith("PlannerScoredPolicy")
    assert cfg["pipeline"]["planner"] == {"safety_margin": 0.3}
    assert cfg["pretrain"] is None  # --pretrain auto: a scored policy needs no warm start
    assert cfg["planner_scored"] == {"init_weights": INIT_WEIGHTS, "weight_scale": WEIGHT_SCALE}
    assert cfg["critic_warmup"] == 1  # the actor stayed frozen: the policy is still the MPC
    from agents.specs import build

    build(str(run), "eth")  # a run folder: its best checkpoint, and a note saying so
    assert "evaluating best_model.zip" in capsys.readouterr().err
    with pytest.raises(ValueError, match="note"):
        ship(run, "final", name="bad", root=tmp_path, note="a | b")  # would split a table row
    with pytest.raises(ValueError, match="recipe 'nope'"):
        ship(run, "final", root=tmp_path, recipe_name="nope")
    folder = ship(run, "final", root=tmp_path, note="an earlier forecaster", recipe_name="planner_scored")
    assert folder.name == "eth_none_seed0" and load_yaml(folder / "config.yml")["recipe"] == "planner_scored"
    label = policy_label(str(folder))
    assert label.startswith(
        "PPO (none, seed 0, planner-scored, safety_margin 0.3, 256 steps")
    assert label.endswith(", an earlier forecaster)")  # ship.py --note
    ours = episode_results(str(folder), "eth", [0, 1])
    mpc = episode_results("mpc:constant_velocity:0@safety_margin=0.3", "eth", [0, 1])
    for a, b in zip(ours, mpc, strict=True):
        assert (a["success"], a["collision"], a["steps"]) == (b["success"], b["collision"], b["steps"])


def _hyperparams(tmp_path) -> str:  # noqa: ANN001
    """ppo.yml with rollouts of 256 steps, so that 256 steps are one (frozen) rollout."""
    from agents.files import load_yaml, save_yaml
    from agents.train_ppo import HYPERPARAMS

    table = load_yaml(HYPERPARAMS)
    table["default"].update(n_steps=256, batch_size=64)
    path = tmp_path / "ppo.yml"
    save_yaml(table, path)
    return path
