"""The one ``KEY=VALUE`` parser of the command lines and specs, and the one deep merge.

``parse_settings(["reward.collision=-1", "reward.discomfort_scale=0"])`` gives nested overrides
(values read as YAML); :func:`merge` is the env's own deep merge
(:func:`crowdenv.envs.config.merge`), reused for hyperparameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import yaml

from crowdenv.envs.config import merge

__all__ = ["merge", "merge_settings", "parse_settings"]


def merge_settings(base: Mapping[str, Any], overrides: Mapping[str, Any], option: str) -> dict[str, Any]:
    """``overrides`` deep-merged onto ``base`` (:func:`merge`, strict: every key must exist), after
    checking that no mapping lands on a plain value; errors name ``option`` and the key."""

    def check(node: Mapping[str, Any], new: Mapping[str, Any], prefix: str) -> None:
        for key, value in new.items():
            if isinstance(value, Mapping) and key in node:
                if not isinstance(node[key], Mapping):
                    raise ValueError(f"{option}: {prefix + key!r} is not a mapping")
                check(node[key], value, f"{prefix}{key}.")

    check(base, overrides, "")
    try:
        return merge(base, overrides)
    except ValueError as err:
        raise ValueError(f"{option}: {err}") from None


def parse_settings(items: list[str] | None, option: str = "--env-set", *, nested: bool = True,
                   presets: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """``KEY=VALUE`` items -> a mapping (values read as YAML; ``nested``: ``KEY.SUBKEY=VALUE``
    builds nested mappings, else a dot is an error). An item that names one of ``presets``
    gives that preset's settings; later items override earlier ones. A clear error names
    ``option`` and the malformed item."""
    presets = presets or {}
    out: dict[str, Any] = {}
    for item in items or []:
        if item in presets:
            out.update({k: list(v) if isinstance(v, tuple) else v for k, v in presets[item].items()})
            continue
        key, sep, value = item.partition("=")
        parts = key.split(".")
        if not sep or not key or any(not part for part in parts) or (not nested and len(parts) > 1):
            expected = "KEY=VALUE or KEY.SUBKEY=VALUE" if nested else "KEY=VALUE"
            named = f" or a preset ({', '.join(presets)})" if presets else ""
            raise ValueError(f"{option} {item!r}: expected {expected}{named}")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"{option} {item!r}: {part!r} is set to a value already")
        node[parts[-1]] = yaml.safe_load(value)
    return out
