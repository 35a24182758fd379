"""Shared fixtures. Tests that need the real ETH/UCY files use ``real_data``: they skip on a
developer machine without the data, and fail under CI (``CI=true``), where the data must be there."""

from __future__ import annotations

import os

import pytest

from crowdenv.data import DataNotFoundError, data_path


def _in_ci() -> bool:
    return os.environ.get("CI", "").lower() in {"1", "true", "yes"}


@pytest.fixture(scope="session")
def real_data() -> None:
    """Ensure the real data are reachable (no download attempt)."""
    try:
        data_path("eth_ucy/raw/biwi_eth.txt", download=False)
        data_path("social_implicit_official/eth.pth", download=False)
    except DataNotFoundError as err:
        if _in_ci():
            pytest.fail(f"CI=true but the real data are missing: {err}")
        pytest.skip(f"real data not available: {err}")


@pytest.fixture(scope="module")
def local_ray():  # noqa: ANN201
    """One local Ray with 2 CPUs for the module (starting Ray costs seconds)."""
    ray = pytest.importorskip("ray")
    from agents.ray_tasks import init_ray

    init_ray(None, 2)
    yield ray
    ray.shutdown()


def _check_wrapped_env(env: object) -> None:
    """Gymnasium's and SB3's env checkers with warnings as errors, on an env under wrappers
    (gymnasium's remark that the checked env is a wrapper is no failure)."""
    import warnings

    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)


@pytest.fixture
def check_wrapped_env():  # noqa: ANN201
    """:func:`_check_wrapped_env`, for tests of the agents' wrapper pipelines."""
    return _check_wrapped_env
