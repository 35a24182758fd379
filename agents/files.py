"""Where the agents' files live, and reading and writing them: shipped folders, YAML, portable paths."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import yaml

AGENTS_DIR = Path(__file__).resolve().parent
POLICIES_DIR = AGENTS_DIR / "policies"  #: shipped policy folders ``<scene>_<forecaster>_seed<k>``
HYPERPARAMS_DIR = AGENTS_DIR / "hyperparams"  #: the training recipes, keyed by env id
#: the folder holding the ``agents`` and ``predictor`` packages (the checkout, or site-packages):
#: shipped paths (forecaster weights, policies) are stored relative to it
PACKAGE_ROOT = AGENTS_DIR.parent
RUNS_DIR = Path("runs")  #: default output folder, relative to the working directory


def load_yaml(path: str | Path) -> Any:
    with open(path, encoding="utf-8") as f:
        return yaml.safe_load(f)


def save_yaml(data: Any, path: str | Path) -> None:
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(data, f, sort_keys=False)


def portable(path: str | Path) -> str:
    """``path`` relative to :data:`PACKAGE_ROOT` when it lies inside it (else relative to the
    working directory when inside that, else unchanged): no machine path in stored configs."""
    p = Path(path).resolve()
    for base in (PACKAGE_ROOT, Path.cwd().resolve()):
        try:
            return p.relative_to(base).as_posix()
        except ValueError:
            continue
    return str(path)


def resolve_portable(path: str | Path) -> Path:
    """Inverse of :func:`portable`: relative paths are looked up under :data:`PACKAGE_ROOT`,
    then the working directory."""
    p = Path(path)
    if p.is_absolute():
        return p
    inside = PACKAGE_ROOT / p
    return inside if inside.exists() else p


def shipped_weights(scene: str) -> Path:
    """``predictor/weights/<scene>.pt`` of the installed ``predictor`` package."""
    import predictor

    return Path(predictor.__file__).resolve().parent / "weights" / f"{scene}.pt"


def weights_fingerprint(predictor: str, scene: str) -> dict[str, Any] | None:
    """Path and sha256 of the Social-Implicit weights the env loads for ``scene`` (else None)."""
    if predictor != "social_implicit":
        return None
    path = shipped_weights(scene)
    rel = portable(path)
    if not path.is_file():
        return {"path": rel, "sha256": None}
    return {"path": rel, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


def recipe(name: str, env_id: str, forecaster: str, *, folder: Path = HYPERPARAMS_DIR,
           required: bool = True) -> dict[str, Any]:
    """The recipe ``name``'s tuning for ``env_id`` and a policy observing ``forecaster``: its
    entry in ``<folder>/<name>.yml`` (keyed by env id, then forecaster). Missing: a clear error
    naming what is missing, or ``{}`` with ``required=False``."""
    path = folder / f"{name}.yml"
    table = load_yaml(path) or {} if path.is_file() else None
    entry = None if table is None else (table.get(env_id.split(":")[-1]) or {}).get(forecaster)
    if entry is not None:
        return dict(entry)
    if not required:
        return {}
    if table is None:
        known = sorted(p.stem for p in folder.glob("*.yml"))
        raise ValueError(f"recipe {name!r}: no {path.name} in {folder} (files: {known})")
    raise ValueError(f"recipe {name!r}: no entry for {env_id} with forecaster {forecaster!r}")
