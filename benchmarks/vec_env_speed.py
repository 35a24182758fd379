"""Env steps per second of PPO's rollout loop with each training vector env (``--vec-env``).

    python benchmarks/vec_env_speed.py [--env CrowdNav-ETH-v0] [--n-envs 2] [--repeats 2] [--no-policy]

The loop of a PPO rollout without the buffer: the policy of ``agents/hyperparams/ppo.yml``
(pedestrian encoder, actor and critic) picks the actions of all envs at once, the vector env
steps them. The envs are ``agents/train_ppo.py``'s (training windows, Social-Implicit clouds,
the forecast memo), warmed up first so the memo is filled as in a long run. Each kind (split,
local, subproc, and batched: the native vector env, :mod:`agents.ppo.batched_vec_env`) is timed
``--repeats`` times, interleaved; the figure is the median, and the ratio is against SB3's
``SubprocVecEnv`` (``subproc``, the reference) measured in the same run; ``batched`` is also
given against the kind ``--vec-env auto`` is here. Every kind but ``batched`` must return the
same robot observations: the script checks their checksums agree (``batched``'s Social-Implicit
samples agree to 1e-4 m only, so the policy's actions, and then the episodes, drift apart).
``--no-policy`` times the vector env alone: seeded uniform random actions instead of the policy.
The last line says which kind ``--vec-env auto`` (``train_ppo.py``'s default) is on this machine.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402


def _time_kind(kind: str, env_id: str, n_envs: int, warmup: int, steps: int, policy: bool = True
               ) -> tuple[float, str]:
    """(env steps/s over ``steps`` vector steps after ``warmup``, checksum of the observations);
    ``policy`` False: random actions instead of the policy's."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import obs_as_tensor

    from agents.ppo.batched_vec_env import BATCHED, BatchedVecEnv
    from agents.ppo.pipeline import env_factory, pipeline_for
    from agents.ppo.split_vec_env import build_vec_env
    from agents.train_ppo import HYPERPARAMS, load_hyperparams, ppo_arguments

    hp = load_hyperparams(env_id, HYPERPARAMS)
    pipeline = pipeline_for("social_implicit")
    factories = [env_factory(f"crowdenv:{env_id}", pipeline, "train", True) for _ in range(n_envs)]
    if kind == BATCHED:
        vec = BatchedVecEnv(f"crowdenv:{env_id}", n_envs, pipeline, "train", True)
    else:
        vec = build_vec_env(factories, kind)
    model = PPO(hp["policy"], vec, seed=0, device="cpu", **ppo_arguments(hp))
    vec.seed(0)
    obs = vec.reset()
    digest = hashlib.sha256()
    low, high = vec.action_space.low, vec.action_space.high
    rng = np.random.default_rng(0)
    t0 = 0.0
    for i in range(warmup + steps):
        if i == warmup:
            t0 = time.perf_counter()
        if policy:
            with torch.no_grad():
                actions, _, _ = model.policy(obs_as_tensor(obs, "cpu"))
            action = np.clip(actions.numpy(), low, high)
        else:
            action = rng.uniform(low, high, (n_envs, *low.shape)).astype(np.float32)
        obs, _, _, _ = vec.step(action)
        digest.update(obs["robot"].tobytes())
    elapsed = time.perf_counter() - t0
    vec.close()
    return steps * n_envs / elapsed, digest.hexdigest()


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="CrowdNav-ETH-v0")
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=1500, help="vector steps before timing (fills the memo)")
    ap.add_argument("--steps", type=int, default=1500, help="timed vector steps")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--no-policy", action="store_true", help="random actions: the vector env alone")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    from agents.ppo.batched_vec_env import BATCHED
    from agents.ppo.split_vec_env import VEC_ENV_KINDS, vec_env_kind

    kinds = (*VEC_ENV_KINDS, BATCHED)
    rates: dict[str, list[float]] = {kind: [] for kind in kinds}
    sums: set[str] = set()
    for _ in range(a.repeats):
        for kind in kinds:
            rate, digest = _time_kind(kind, a.env, a.n_envs, a.warmup, a.steps, not a.no_policy)
            rates[kind].append(rate)
            if kind != BATCHED:
                sums.add(digest)
    if len(sums) != 1:
        raise SystemExit(f"the vector envs returned different observations: {sorted(sums)}")
    ref = float(np.median(rates["subproc"]))
    result = {"env": a.env, "n_envs": a.n_envs, "cpus": os.cpu_count(), "policy": not a.no_policy,
              "auto": vec_env_kind("auto", a.n_envs), "reference": "subproc",
              "env_steps_per_s": {k: round(float(np.median(v)), 1) for k, v in rates.items()},
              "all_runs": {k: [round(x, 1) for x in v] for k, v in rates.items()},
              "ratio_vs_subproc": {k: round(float(np.median(v)) / ref, 3) for k, v in rates.items()}}
    auto = vec_env_kind("auto", a.n_envs)
    if auto in rates:
        result["batched_vs_auto"] = round(float(np.median(rates[BATCHED]) / np.median(rates[auto])), 3)
    for kind in kinds:
        print(f"{kind:8s} {result['env_steps_per_s'][kind]:7.1f} env steps/s  "
              f"{result['ratio_vs_subproc'][kind]:.2f}x subproc  (runs: {result['all_runs'][kind]})")
    print(f"--vec-env auto is {result['auto']} here ({result['cpus']} CPUs, {a.n_envs} envs)")
    if "batched_vs_auto" in result:
        print(f"batched: {result['batched_vs_auto']:.2f}x auto ({auto})")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
