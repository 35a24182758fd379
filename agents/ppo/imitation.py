"""Expert warm start: behaviour cloning with DAgger-style relabelling, before PPO fine-tuning.

The expert (a planner of :mod:`agents.planners`) labels every state the data collection visits
with the action it would take there; :class:`ExpertLabel` computes that label inside each env
worker (``info["expert_action"]``). Round 0 follows the expert; round ``i`` follows it with
probability ``beta ** i`` per step and the learner otherwise (DAgger: the learner's own states get
the expert's labels). After every round the policy's mean action is fitted to all labels so far
(mean squared error, Adam), or, for a policy over the MPC's candidate velocities
(:mod:`agents.ppo.candidate_actions`), its logits to the expert's candidate index (cross-entropy: a
classification). The ``imitation`` library was not used: its releases pin
stable-baselines3 2.2 and gymnasium 0.29, this project runs SB3 2.9 and gymnasium 1.x.

Experts: ``privileged`` (everyone's recorded future: an upper bound, see
:mod:`agents.planners.privileged`), ``mpc`` (the MPC on the env's own forecast clouds, which the
env must therefore produce) or ``mpc_ground_truth`` (the MPC on the recorded futures of the
pedestrians in the observation, what ``mpc:ground_truth`` of ``agents/evaluate.py`` drives with:
a teacher that knows what the forecasts try to predict, and no more) or ``mpc_constant_velocity``
(the MPC on constant-velocity clouds of the observed pedestrians, ``predictor.noise_std``, as
``mpc:constant_velocity``; its samples come from a generator of its own, seeded at each seeded
reset, so the env's streams are untouched).
"""

from __future__ import annotations

import csv
import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.ppo.candidate_actions import candidate_actions, nearest_candidate, straight_ahead
from agents.ppo.pipeline import make_env

EXPERTS = ("privileged", "mpc", "mpc_ground_truth", "mpc_constant_velocity")
#: a learner action counts as agreeing with the expert's when the executed velocities differ by at
#: most this much (a fraction of max_speed) (``pretrain.csv``'s ``agreement`` columns)
AGREEMENT_TOLERANCE = 0.3


class ExpertLabel(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds ``info["expert_action"]`` (2,) in [-1, 1]: the expert's action for the observation
    just returned. Wrap the raw env (before any observation pipeline): the ``mpc`` expert reads
    the raw ``predictions``; ``mpc_ground_truth`` replaces them by the env's
    :meth:`~crowdenv.envs.crowd_nav.CrowdNavEnv.ground_truth_forecast` first, and
    ``mpc_constant_velocity`` by :meth:`~crowdenv.envs.crowd_nav.CrowdNavEnv.observed_forecast`
    of a constant-velocity forecaster."""

    def __init__(self, env: gym.Env, expert: str) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, expert=expert)
        gym.Wrapper.__init__(self, env)
        from agents.planners import MpcPolicy, PrivilegedPolicy

        if expert not in EXPERTS:
            raise ValueError(f"expert: expected one of {EXPERTS}, got {expert!r}")
        unwrapped = env.unwrapped
        #: the expert's own clouds, replacing the observation's (None: it plans on those)
        self._clouds: Callable[[], dict[str, np.ndarray]] | None = None
        self._rng = np.random.default_rng(0)  # the expert's own draws; reseeded by seeded resets
        if expert == "mpc":
            if unwrapped.cfg.predictor.type == "none":
                raise ValueError("expert 'mpc' needs forecast clouds: the env's predictor is 'none'")
            self._policy: Any = MpcPolicy(unwrapped.cfg)
        elif expert == "mpc_ground_truth":  # any env predictor: the truth replaces its clouds
            cfg = unwrapped.cfg  # one sample carries the truth, as in mpc:ground_truth
            truth_cfg = dataclasses.replace(
                cfg, predictor=dataclasses.replace(cfg.predictor, num_samples=1))
            self._policy = MpcPolicy(truth_cfg)
            self._clouds = lambda: unwrapped.ground_truth_forecast(truth_cfg)
        elif expert == "mpc_constant_velocity":  # any env predictor: its own CV clouds
            from predictor.constant_velocity import ConstantVelocityPredictor

            p = unwrapped.cfg.predictor
            cv = ConstantVelocityPredictor(noise_std=p.noise_std, horizon=p.horizon)
            self._policy = MpcPolicy(unwrapped.cfg)
            self._clouds = lambda: unwrapped.observed_forecast(cv, self._rng)
        else:
            self._policy = PrivilegedPolicy(env)

    def _label(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        if self._clouds is not None:
            obs = {**obs, **self._clouds()}
        info["expert_action"] = self._policy.predict(obs)[0]
        return info

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        if kwargs.get("seed") is not None:
            self._rng = np.random.default_rng([int(kwargs["seed"]), 0xC7])  # same seed, same labels
        return obs, self._label(obs, info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._label(obs, info)


def make_labelled_env(
    env_id: str, pipeline: Mapping[str, Any], expert: str, window: str | None = "train",
    memo_forecasts: bool = False, forecaster_path: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> gym.Env:
    """:func:`agents.ppo.pipeline.make_env` with :class:`ExpertLabel` under the observation pipeline
    (``overrides``: scenario keywords merged last)."""
    return make_env(env_id, pipeline, window, memo_forecasts, forecaster_path,
                    inner_wrapper=lambda env: ExpertLabel(env, expert), **dict(overrides or {}))


def labelled_env_factory(
    env_id: str, pipeline: Mapping[str, Any], expert: str, window: str | None = "train",
    memo_forecasts: bool = False, forecaster_path: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Callable[[], gym.Env]:
    """A picklable constructor of :func:`make_labelled_env` (for vector envs)."""

    def _make() -> gym.Env:
        return make_labelled_env(env_id, pipeline, expert, window, memo_forecasts, forecaster_path,
                                 overrides)

    return _make


@dataclass(frozen=True)
class PretrainConfig:
    """Warm-start settings (``--pretrain-*`` flags of ``agents/train_ppo.py``)."""

    expert: str = "privileged"
    rounds: int = 4  # data-collection rounds (round 0 follows the expert)
    steps_per_round: int = 20_000  # env steps per round, all envs together
    beta: float = 0.5  # round i follows the expert with probability beta ** i per step
    epochs: int = 8  # passes over the aggregated data after each round
    batch_size: int = 256
    learning_rate: float = 1e-3
    log_std: float = -1.0  # the policy's log std after cloning (PPO's exploration from there)

    def __post_init__(self) -> None:
        if self.expert not in EXPERTS:
            raise ValueError(f"pretrain expert: expected one of {EXPERTS}, got {self.expert!r}")
        if self.rounds < 1 or self.steps_per_round < 1 or self.epochs < 1 or self.batch_size < 1:
            raise ValueError("pretrain rounds, steps_per_round, epochs and batch_size must be >= 1")
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"pretrain beta: must be in [0, 1], got {self.beta}")


class Dataset:
    """Aggregated (observation, expert action) pairs, observations as flat float32 dict entries."""

    def __init__(self) -> None:
        self.obs: dict[str, list[np.ndarray]] = {}
        self.actions: list[np.ndarray] = []

    def add(self, obs: Mapping[str, np.ndarray], actions: np.ndarray) -> None:
        """Append a batch; ``actions`` float (N, 2) targets or int (N,) candidate indices."""
        for key, value in obs.items():
            self.obs.setdefault(key, []).append(np.asarray(value, dtype=np.float32).copy())
        a = np.asarray(actions)
        self.actions.append(a.astype(np.int64 if np.issubdtype(a.dtype, np.integer) else np.float32))

    def arrays(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        return ({k: np.concatenate(v) for k, v in self.obs.items()}, np.concatenate(self.actions))

    def __len__(self) -> int:
        return sum(len(a) for a in self.actions)


def collect(
    vec: Any, policy: Any, steps: int, beta: float, rng: np.random.Generator, dataset: Dataset,
    obs: Mapping[str, np.ndarray], labels: np.ndarray,
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, float]]:
    """Step the vector env ``steps`` times (all envs together, rounded up to whole vector steps)
    following the expert with probability ``beta`` per env and step, else ``policy``'s
    deterministic action; every visited observation goes into ``dataset`` with its expert
    label (as the policy's action, :func:`policy_targets`). Returns the last observations and
    labels, the finished episodes' outcome rates and how often the learner's own action agreed
    with the expert's on these states (before fitting them: a held-out measure; ``agreement``
    over all steps, ``agreement_avoiding`` over the steps where the expert did not go straight
    at the goal at full speed, ``avoiding`` their share; NaN when ``beta`` is 1: the expert
    drives and the learner is not asked). A ``Discrete`` action space (candidate
    actions) gets candidate indices as targets."""
    n = vec.num_envs
    discrete = isinstance(vec.action_space, gym.spaces.Discrete)
    outcomes = {"episodes": 0.0, "success": 0.0, "collision": 0.0}
    agree = avoid = agree_avoid = total = 0
    straight = straight_ahead()  # any other expert label is an avoidance
    for _ in range(-(-steps // n)):
        targets = policy_targets(obs, labels, discrete=discrete)
        dataset.add(obs, targets)
        follow = rng.random(n) < beta  # drawn in every round: the same stream whatever beta
        if beta >= 1.0:  # the expert drives every step (round 0): no learner action needed
            actions = targets
        else:
            learner, _ = policy.predict(obs, deterministic=True)
            learner = np.asarray(learner).reshape(targets.shape)
            close = np.linalg.norm(executed_actions(obs, learner, discrete=discrete) - labels,
                                   axis=1) <= AGREEMENT_TOLERANCE
            avoiding = np.linalg.norm(labels - straight, axis=1) > 1e-3
            total += n
            agree += int(close.sum())
            avoid += int(avoiding.sum())
            agree_avoid += int((close & avoiding).sum())
            actions = np.where(follow.reshape(-1, *[1] * (targets.ndim - 1)), targets, learner)
        obs, _, dones, infos = vec.step(actions)
        labels = np.stack([
            (vec.reset_infos[i] if dones[i] else infos[i])["expert_action"] for i in range(n)
        ]).astype(np.float32)
        for i in np.flatnonzero(dones):
            metrics = infos[i].get("episode_metrics")
            if metrics is not None:
                outcomes["episodes"] += 1
                outcomes["success"] += float(metrics["success"])
                outcomes["collision"] += float(metrics["collision"])
    outcomes["agreement"] = agree / total if total else float("nan")
    outcomes["avoiding"] = avoid / total if total else float("nan")
    outcomes["agreement_avoiding"] = agree_avoid / avoid if avoid else float("nan")
    return obs, labels, outcomes


def executed_actions(obs: Mapping[str, np.ndarray], actions: np.ndarray, *, discrete: bool = False
                     ) -> np.ndarray:
    """(N, 2) in [-1, 1]: what the env executes for the policy's ``actions``: a candidate
    index's velocity, or the action clipped."""
    if discrete:
        return candidate_actions()[np.asarray(actions, dtype=np.int64).reshape(-1)]
    return np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)


def policy_targets(obs: Mapping[str, np.ndarray], labels: np.ndarray, *, discrete: bool = False
                   ) -> np.ndarray:
    """The policy actions that execute the expert's ``labels``: the labels themselves, or with
    ``discrete`` (candidate actions) the indices of the candidate velocities closest to them."""
    if discrete:
        return nearest_candidate(labels)
    return labels


def fit(policy: Any, dataset: Dataset, cfg: PretrainConfig, rng: np.random.Generator,
        progress: Callable[[int], None] | None = None) -> float:
    """``cfg.epochs`` passes of mean-squared-error regression of the policy's mean action onto
    the expert labels, or of cross-entropy of a categorical policy's logits against the labels'
    candidate indices; returns the last epoch's mean loss."""
    import torch
    import torch.nn.functional as F

    obs, actions = dataset.arrays()
    params = [p for name, p in policy.named_parameters() if is_actor_parameter(name)]
    optimiser = torch.optim.Adam(params, lr=cfg.learning_rate)
    n = len(actions)
    tensors = {k: torch.as_tensor(v) for k, v in obs.items()}
    target = torch.as_tensor(actions)
    discrete = not torch.is_floating_point(target)
    policy.set_training_mode(True)
    loss_value = float("nan")
    for _ in range(cfg.epochs):
        order = torch.as_tensor(rng.permutation(n))
        total = 0.0
        for start in range(0, n, cfg.batch_size):
            idx = order[start:start + cfg.batch_size]
            batch = {k: v[idx] for k, v in tensors.items()}
            dist = policy.get_distribution(batch).distribution
            if discrete:
                loss = F.cross_entropy(dist.logits, target[idx])
            else:
                loss = torch.mean((dist.mean - target[idx]) ** 2)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(idx)
        loss_value = total / n
        if progress is not None:
            progress(1)
    policy.set_training_mode(False)
    return loss_value


def is_actor_parameter(name: str) -> bool:
    """Parameters of the action path (with separate extractors the critic's are left alone)."""
    return not (name.startswith(("vf_features_extractor", "mlp_extractor.value_net", "value_net"))
                or name == "log_std")


def pretrain(
    model: Any, vec: Any, cfg: PretrainConfig, seed: int, out: Path, log: Callable[[str], None] = print,
    progress_bar: bool = True,
) -> list[dict[str, Any]]:
    """Behaviour cloning with DAgger rounds on ``vec`` (envs wrapped by :class:`ExpertLabel`);
    writes ``pretrain.csv`` (one row per round) to ``out``, sets the policy's log std to
    ``cfg.log_std`` (Gaussian policies; a categorical one keeps its fitted logits) and returns
    the rows."""
    import torch
    from tqdm.auto import tqdm

    rng = np.random.default_rng(seed)
    dataset = Dataset()
    vec.seed(seed)
    obs = vec.reset()
    labels = np.stack([info["expert_action"] for info in vec.reset_infos]).astype(np.float32)
    rows = []
    bar = tqdm(total=cfg.rounds * cfg.epochs, desc="pretrain (BC/DAgger epochs)", disable=not progress_bar)
    for r in range(cfg.rounds):
        beta = cfg.beta ** r
        start = time.perf_counter()
        obs, labels, outcomes = collect(
            vec, model.policy, cfg.steps_per_round, beta, rng, dataset, obs, labels
        )
        collect_s = time.perf_counter() - start
        loss = fit(model.policy, dataset, cfg, rng, progress=bar.update)
        fit_s = time.perf_counter() - start - collect_s
        episodes = outcomes["episodes"]
        row = {
            "round": r, "beta": beta, "samples": len(dataset), "bc_loss": loss,
            "episodes": int(episodes),
            "success": outcomes["success"] / episodes if episodes else float("nan"),
            "collision": outcomes["collision"] / episodes if episodes else float("nan"),
            "agreement": round(outcomes["agreement"], 4), "avoiding": round(outcomes["avoiding"], 4),
            "agreement_avoiding": round(outcomes["agreement_avoiding"], 4),
            "collect_s": round(collect_s, 2), "fit_s": round(fit_s, 2),
        }
        rows.append(row)
        agreement = ("expert-driven" if np.isnan(row["agreement"]) else
                     f"learner agreed with the expert on {row['agreement']:.2f} of the new states, "
                     f"{row['agreement_avoiding']:.2f} where it avoided")
        log(f"pretrain round {r}: beta {beta:.3f}, {len(dataset)} samples, bc loss {loss:.4f}, "
            f"collection success {row['success']:.2f} collision {row['collision']:.2f} "
            f"({int(episodes)} episodes); {agreement}; "
            f"{cfg.steps_per_round / collect_s:.0f} labelled env steps/s, "
            f"{cfg.epochs * len(dataset) / fit_s:.0f} BC samples/s")
    bar.close()
    if hasattr(model.policy, "log_std"):
        with torch.no_grad():
            model.policy.log_std.fill_(cfg.log_std)
    with open(out / "pretrain.csv", "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return rows
