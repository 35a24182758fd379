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
