"""The PPO policy's pedestrian encoder, the expert warm start (BC/DAgger) and shipping a run."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.ppo.encoder import PedestrianEncoder
from agents.ppo.imitation import Dataset, PretrainConfig, collect, fit
from agents.ppo.pipeline import pipeline_for

K = 10


def _space(forecasts: bool, choice: bool = False) -> gym.spaces.Dict:
    box = lambda n: gym.spaces.Box(-50.0, 50.0, (n,), np.float32)  # noqa: E731
    entries = {"robot": box(6), "pedestrians": box(K * 5), "pedestrian_mask": box(K)}
    if forecasts:
        entries["prediction_mean"] = box(K * 24)
        entries["prediction_cov"] = box(K * 36)
    if choice:
        entries["planner_choice"] = box(7)
    return gym.spaces.Dict(entries)


def _batch(space: gym.spaces.Dict, n_peds: list[int], seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    out = {k: torch.randn((len(n_peds), s.shape[0]), generator=g) for k, s in space.spaces.items()}
    mask = torch.zeros(len(n_peds), K)
    for i, n in enumerate(n_peds):
        mask[i, :n] = 1.0
    out["pedestrian_mask"] = mask
    return out


def toy_env(observation_space: gym.spaces.Space, action_space: gym.spaces.Space) -> type[gym.Env]:
    """A one-step env class with random observations (for fitting policies on made-up data)."""

    class Toy(gym.Env):
        def __init__(self) -> None:
            self.observation_space = observation_space
            self.action_space = action_space

        def reset(self, *, seed=None, options=None):  # noqa: ANN001, ANN202
            super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action):  # noqa: ANN001, ANN202
            return self.observation_space.sample(), 0.0, True, False, {}

    return Toy


def _permute(obs: dict[str, torch.Tensor], order: list[int]) -> dict[str, torch.Tensor]:
    out = dict(obs)
    for key in ("pedestrians", "prediction_mean", "prediction_cov", "pedestrian_mask"):
        if key in obs:
            b = obs[key].shape[0]
            out[key] = obs[key].reshape(b, K, -1)[:, order].reshape(b, -1)
    return out


@pytest.mark.parametrize("forecasts", [True, False])
def test_encoder_is_invariant_to_the_order_of_the_slots(forecasts: bool) -> None:
    torch.manual_seed(0)
    space = _space(forecasts)
    enc = PedestrianEncoder(space)
    obs = _batch(space, [3, 10, 7])
    order = [9, 2, 0, 5, 1, 8, 3, 7, 4, 6]
    a, b = enc(obs), enc(_permute(obs, order))
    assert a.shape == (3, enc.features_dim)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_encoder_ignores_empty_slots_and_handles_an_empty_scene() -> None:
    torch.manual_seed(0)
    space = _space(True)
    enc = PedestrianEncoder(space)
    obs = _batch(space, [4, 0])
    changed = {k: v.clone() for k, v in obs.items()}
    changed["pedestrians"].reshape(2, K, 5)[:, 4:] = 123.0  # behind the mask
    changed["prediction_mean"].reshape(2, K, 24)[:, 4:] = -7.0
    a, b = enc(obs), enc(changed)
    assert torch.isfinite(a).all()
    torch.testing.assert_close(a, b)
    # an empty scene: only the robot's embedding and the learned "nobody" token count
    assert torch.equal(a[1, 2 * 64:], torch.zeros(64))


def test_encoder_without_forecasts_reads_no_forecast_input() -> None:
    with_f, without = PedestrianEncoder(_space(True)), PedestrianEncoder(_space(False))
    assert with_f.slot_keys == ("pedestrians", "prediction_mean", "prediction_cov")
    assert without.slot_keys == ("pedestrians",)
    assert with_f.features_dim == without.features_dim
    scored = PedestrianEncoder(_space(True, choice=True))
    assert scored.robot_keys == ("robot", "planner_choice") and scored.robot_net[0].in_features == 13
    assert with_f.robot_keys == ("robot",)


def test_encoder_names_a_missing_key() -> None:
    space = _space(False)
    del space.spaces["pedestrian_mask"]
    with pytest.raises(KeyError, match="pedestrian_mask"):
        PedestrianEncoder(space)


def test_pretrain_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="expert"):
        PretrainConfig(expert="oracle")
    with pytest.raises(ValueError, match="beta"):
        PretrainConfig(beta=1.5)
    with pytest.raises(ValueError, match="rounds"):
        PretrainConfig(rounds=0)


def test_fit_regresses_the_mean_action_onto_the_labels() -> None:
    """A known answer: labels that are a fixed function of the observation are learnt (the loss
    falls by far), and only the actor's parameters move."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import DummyVecEnv

    Toy = toy_env(_space(True), gym.spaces.Box(-1.0, 1.0, (2,), np.float32))
    torch.manual_seed(0)
    model = PPO("MultiInputPolicy", DummyVecEnv([Toy]), device="cpu", seed=0,
                policy_kwargs={"features_extractor_class": PedestrianEncoder,
                               "share_features_extractor": False})
    rng = np.random.default_rng(0)
    data = Dataset()
    obs = {k: rng.uniform(-1, 1, (2048, s.shape[0])).astype(np.float32)
           for k, s in _space(True).spaces.items()}
    obs["pedestrian_mask"] = (obs["pedestrian_mask"] > 0).astype(np.float32)
    labels = np.tanh(obs["robot"][:, :2] * 2.0)  # the robot's own features decide
    data.add(obs, labels)
    critic = {k: v.clone() for k, v in model.policy.state_dict().items() if "value" in k or "vf_" in k}
    first = fit(model.policy, data, PretrainConfig(epochs=1), rng)
    last = fit(model.policy, data, PretrainConfig(epochs=30), rng)
    assert last < 0.2 * first, (first, last)
    after = model.policy.state_dict()
    assert critic and all(torch.equal(after[k], v) for k, v in critic.items())


@pytest.mark.usefixtures("real_data")
def test_dagger_collection_labels_every_visited_state() -> None:
    """Round 0 follows the expert: the executed actions are the labels, every step is stored, and
    a learner round (beta = 0) stores the expert's labels of the learner's own states."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.ppo.imitation import labelled_env_factory

    pipe = pipeline_for("constant_velocity")
    vec = DummyVecEnv([labelled_env_factory("CrowdNav-ETH-v0", pipe, "mpc", "train") for _ in range(2)])
    model = PPO("MultiInputPolicy", vec, device="cpu", seed=0,
                policy_kwargs={"features_extractor_class": PedestrianEncoder,
                               "share_features_extractor": False})
    vec.seed(0)
    obs = vec.reset()
    labels = np.stack([i["expert_action"] for i in vec.reset_infos]).astype(np.float32)
    data = Dataset()
    rng = np.random.default_rng(0)
    obs, labels, outcomes = collect(vec, model.policy, 300, 1.0, rng, data, obs, labels)
    assert len(data) == 300 and outcomes["episodes"] >= 1
    stored_obs, stored_actions = data.arrays()
    assert stored_obs["robot"].shape == (300, 6) and np.all(np.abs(stored_actions) <= 1.0 + 1e-6)
    obs, labels, _ = collect(vec, model.policy, 100, 0.0, rng, data, obs, labels)
    assert len(data) == 400
    vec.close()


def test_dotted_overrides_are_nested_and_checked() -> None:
    from agents.settings import parse_settings as parse_dotted_set

    assert parse_dotted_set(["reward.collision=-1.0", "reward.discomfort_scale=0", "time_limit=20"]) == {
        "reward": {"collision": -1.0, "discomfort_scale": 0}, "time_limit": 20}
    assert parse_dotted_set(None) == {}
    for bad in ("reward.collision", "=3", "reward..x=1"):
        with pytest.raises(ValueError, match="--env-set"):
            parse_dotted_set([bad])
    with pytest.raises(ValueError, match="'time_limit'"):
        parse_dotted_set(["time_limit=3", "time_limit.x=1"])


def test_hp_set_overrides_the_resolved_hyperparameters_and_names_bad_keys() -> None:
    from agents.train_ppo import load_hyperparams, override_hyperparams, parse_args

    hp = load_hyperparams("CrowdNav-ETH-v0", recipe="behaviour_cloning")
    assert override_hyperparams(hp, None) == hp
    out = override_hyperparams(hp, ["learning_rate=lin_1.0e-4", "planner_scored.weight_scale=60",
                                    "planner_scored.init_weights.chosen=6"])
    assert out["learning_rate"] == "lin_1.0e-4" and out["planner_scored"]["weight_scale"] == 60
    assert out["planner_scored"]["init_weights"] == {**hp["planner_scored"]["init_weights"], "chosen": 6}
    assert hp["learning_rate"] == "lin_3.0e-4" and hp["planner_scored"]["weight_scale"] == 20.0  # untouched
    for bad, named in (("learnin_rate=1", "'learnin_rate'"), ("learning_rate.x=1", "'learning_rate'"),
                       ("planner_scored.foo=1", "'planner_scored.foo'"), ("lr", "--hp-set")):
        with pytest.raises(ValueError, match=named):
            override_hyperparams(hp, [bad])
    items = ["n_epochs=3", "gamma=0.9"]
    assert parse_args(["--hp-set", items[0], "--hp-set", items[1]]).hp_set == items


def test_hyperparameters_name_the_encoder_and_the_warm_start() -> None:
    from agents.train_ppo import load_hyperparams, parse_args, pretrain_config, resolve_policy_kwargs

    hp = load_hyperparams("CrowdNav-ETH-v0", recipe="behaviour_cloning")
    kwargs = resolve_policy_kwargs(hp)["policy_kwargs"]
    assert kwargs["features_extractor_class"] is PedestrianEncoder
    assert "features_extractor" not in kwargs
    with pytest.raises(ValueError, match="features_extractor"):
        resolve_policy_kwargs({"policy_kwargs": {"features_extractor": "transformer"}})
    cfg = pretrain_config(hp, parse_args(["--expert", "privileged", "--pretrain-rounds", "3"]))
    assert cfg is not None and cfg.expert == "privileged" and cfg.rounds == 3
    assert pretrain_config(hp, parse_args(["--pretrain", "none"])) is None
    with pytest.raises(ValueError, match="unknown keys"):
        pretrain_config({"pretrain": {"method": "bc", "epoch": 3}}, parse_args([]))


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_policy_trains_ships_and_evaluates(tmp_path) -> None:  # noqa: ANN001
    """A continuous policy end to end: the pipeline is recorded, the shipped folder (without the
    optimizer's state) rebuilds the env in ``evaluate.py``, and the label says what the policy is."""
    from agents import train_ppo
    from agents.evaluate import episode_results
    from agents.files import load_yaml
    from agents.specs import policy_label
    from agents.tools.ship import ship

    run = train_ppo.main(["--recipe", "behaviour_cloning",
                          "--timesteps", "512", "--n-envs", "1", "--predictor", "none",
                          "--pretrain", "none", "--critic-warmup", "1", "--eval-freq", "512",
                          "--eval-episodes", "1", "--out", str(tmp_path / "run"), "--no-progress"])
    cfg = load_yaml(run / "config.yml")
    assert cfg["pipeline"]["keys"] == ["robot", "pedestrians", "pedestrian_mask"]
    folder = ship(run, "final", name="eth_none_seed0", root=tmp_path)
    from stable_baselines3 import PPO

    trained = PPO.load(run / "final_model.zip", device="cpu").policy.state_dict()
    shipped = PPO.load(folder / "model.zip", device="cpu")
    assert not shipped.policy.optimizer.state  # Adam's moments dropped ...
    assert all(torch.equal(v, shipped.policy.state_dict()[k]) for k, v in trained.items())  # ... weights kept
    assert (folder / "model.zip").stat().st_size < 0.6 * (run / "final_model.zip").stat().st_size
    assert policy_label(str(folder)) == "PPO (none, seed 0, 512 steps)"
    results = episode_results(str(folder), "eth", [0, 1])
    assert len(results) == 2
