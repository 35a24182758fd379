"""crowdenv: robot navigation among the recorded ETH/UCY pedestrians, as Gymnasium envs."""

from importlib.metadata import version

from crowdenv.ids import ENV_IDS
from crowdenv.registration import register_envs

register_envs()

__version__ = version("crowdenv")  # the one definition is pyproject.toml's
__all__ = ["ENV_IDS", "register_envs"]
