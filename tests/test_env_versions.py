"""Every registered id's behaviour is frozen: fixed-seed episodes under fixed actions hash to a pinned value.

A change to the dynamics, the reward, the observation or the forecaster in the observation changes
the hash. Then give the id a new version (``-v1``), pin its hash here and say why in CHANGELOG.md.
Values are rounded to 1e-4 before hashing, so the last bits that BLAS kernels change across CPUs
do not count. ``python tests/test_env_versions.py`` prints the current hashes.
"""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest

import crowdenv

#: env id -> sha256 of its fixed episodes (see :func:`behaviour_hash`)
PINNED: dict[str, str] = {
    "CrowdNav-ETH-v0": "1a2a78309047d11d29b99b07eba1b575de4e393bdd7e31c87043033834d32330",
    "CrowdNav-Hotel-v0": "79bf167f875b29f1aafd3be73f1b675b01fb8ff1c2990983b7864ee3807e3a93",
    "CrowdNav-Univ-v0": "b690f69e7c55382d06e8448f0c7ecb335b65264c3507b489ffb6f1454838b92f",
    "CrowdNav-Zara1-v0": "2dc19136072cd551f85426430a3dddebe2579622594864acf76a3a225b7a1f63",
    "CrowdNav-Zara2-v0": "6722fd79304188c095b4bff9717bfa60eb2b8a64af15a0e022a5d9c20c949199",
    "CrowdNav-ETH-v1": "f1cd8e17c20db10db4dafb88ab418f61c02482817d72c58e97de12bb79b37fff",
    "CrowdNav-Hotel-v1": "e1d841e2016c4955bf500cb401e32830296b1ec5cb5c84d7e832b749c9049dda",
    "CrowdNav-Univ-v1": "37cb470db08d82626265c597d537a675c007015d38bd3d1905b6dc51372cc238",
    "CrowdNav-Zara1-v1": "84eec0b1a66408a7217b3116880588d3007275fee7ed42f0c8723570cc9d66a7",
    "CrowdNav-Zara2-v1": "79788b50516e9fdf0b59f51d271088736c38d1315c988218c453f7f5ba642f9b",
}
SEEDS = (0, 1)
STEPS = 60  # per episode [steps of 0.4 s]; an episode that ends sooner is reset with the next seed
DECIMALS = 4

pytestmark = pytest.mark.usefixtures("real_data")


def fixed_action(step: int) -> np.ndarray:
    """The action of step ``step``: a slow sweep of directions at 80 % speed."""
    angle = 0.25 * step
    return np.array([0.8 * np.cos(angle), 0.8 * np.sin(angle)], dtype=np.float32)


def _feed(digest: hashlib._Hash, value: object) -> None:
    if isinstance(value, dict):
        for key in sorted(value):
            digest.update(key.encode())
            _feed(digest, value[key])
        return
    array = np.round(np.asarray(value, dtype=np.float64), DECIMALS) + 0.0  # + 0.0: no -0.0
    digest.update(str(array.shape).encode())
    digest.update(array.tobytes())


def behaviour_hash(env_id: str, **kwargs: object) -> str:
    """sha256 over the observations, rewards, terminations and truncations of the fixed episodes."""
    env = gym.make(env_id, **kwargs)
    digest = hashlib.sha256()
    for seed in SEEDS:
        obs, _ = env.reset(seed=seed, options={"window": "eval"})
        _feed(digest, obs)
        for step in range(STEPS):
            obs, reward, terminated, truncated, _ = env.step(fixed_action(step))
            _feed(digest, obs)
            _feed(digest, [reward, float(terminated), float(truncated)])
            if terminated or truncated:
                break
    env.close()
    return digest.hexdigest()


@pytest.mark.parametrize("env_id", sorted(crowdenv.ENV_IDS))
def test_env_behaviour_is_frozen(env_id: str) -> None:
    assert env_id in PINNED, f"{env_id} has no pinned behaviour hash: add it (and a CHANGELOG entry)"
    assert behaviour_hash(env_id) == PINNED[env_id], (
        f"{env_id} no longer behaves as its version promises: a change to dynamics, reward, "
        "observation or forecasts needs a new env version and a CHANGELOG entry"
    )


if __name__ == "__main__":
    for env_id in sorted(crowdenv.ENV_IDS):
        print(f'    "{env_id}": "{behaviour_hash(env_id)}",')


def test_a_v0_id_is_made_without_the_out_of_date_notice() -> None:
    import warnings

    from crowdenv.registration import register_envs

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        register_envs()  # installs the filter again after catch_warnings reset them
        gym.make("CrowdNav-ETH-v0", predictor="none").close()
    assert not [w for w in caught if "out of date" in str(w.message)]
