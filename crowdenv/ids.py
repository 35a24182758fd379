"""The one definition of the env ids: ``CrowdNav-<Title>-v<N>`` for each ETH/UCY scene.

``-v0``: the recorded crowd in open space; ``-v1``: the same with the scene's static obstacles
(``map.enabled``: ``scenarios/maps/<scene>.yaml``)."""

from __future__ import annotations

from typing import Final

from crowdenv.data.catalog import SCENE_RECORDINGS

#: scene name -> the title used in its env id
SCENE_TITLES: Final[dict[str, str]] = {
    "eth": "ETH",
    "hotel": "Hotel",
    "univ": "Univ",
    "zara1": "Zara1",
    "zara2": "Zara2",
}
#: the env id versions (what each changed: the env's docstring and CHANGELOG.md)
VERSIONS: Final[tuple[int, ...]] = (0, 1)
#: env id -> version
ENV_ID_VERSIONS: Final[dict[str, int]] = {
    f"CrowdNav-{SCENE_TITLES[s]}-v{v}": v for v in VERSIONS for s in SCENE_RECORDINGS
}
#: env id -> scene name (its scenario file is ``scenarios/<scene>.yaml``), every version
ENV_IDS: Final[dict[str, str]] = {
    f"CrowdNav-{SCENE_TITLES[s]}-v{v}": s for v in VERSIONS for s in SCENE_RECORDINGS
}
#: version -> scene name -> env id
SCENE_ENV_IDS_BY_VERSION: Final[dict[int, dict[str, str]]] = {
    v: {s: f"CrowdNav-{SCENE_TITLES[s]}-v{v}" for s in SCENE_RECORDINGS} for v in VERSIONS
}
#: scene name -> its -v0 env id
SCENE_ENV_IDS: Final[dict[str, str]] = SCENE_ENV_IDS_BY_VERSION[0]
