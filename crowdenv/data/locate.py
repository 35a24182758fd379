"""Find the public ETH/UCY data and official checkpoints on disk, or download them.

Lookup order for a file given by its relative path (e.g. ``eth_ucy/raw/biwi_eth.txt``):

1. ``$CROWDNAV_DATA_DIR/<relpath>`` when the variable is set (no download is attempted then;
   a missing file is an error naming the path). A relative folder is resolved once, at import,
   against the working directory it was given in, and written back to the environment, so every
   subprocess the project starts (in any working directory) finds the same folder;
2. the user cache directory (``platformdirs.user_cache_dir("crowdenv")``, overridable with
   ``$CROWDNAV_CACHE_DIR``), if the file there matches its SHA-256;
3. a download from the authors' public repository (Social-Implicit's for the data and its
   checkpoints, Social-STGCNN's for its checkpoints; ``$CROWDNAV_DATA_URL`` overrides both base
   URLs) through :mod:`pooch`, which shows a progress bar, checks the SHA-256 from the manifest
   kept in this package and writes atomically (temporary file, then rename); a file that fails
   the check is deleted and never cached.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

DATA_DIR_ENV = "CROWDNAV_DATA_DIR"
CACHE_DIR_ENV = "CROWDNAV_CACHE_DIR"
DATA_URL_ENV = "CROWDNAV_DATA_URL"
UPSTREAM_BASE_URL = "https://raw.githubusercontent.com/abduallahmohamed/Social-Implicit/main/"
#: the Social-STGCNN repository (branch master), the source of ``social_stgcnn_official/``
STGCNN_UPSTREAM_BASE_URL = "https://raw.githubusercontent.com/abduallahmohamed/Social-STGCNN/master/"
#: OpenTraj at the commit the scene geometry (``scene_maps/``: maps, homographies, frames) is from
OPENTRAJ_UPSTREAM_BASE_URL = (
    "https://raw.githubusercontent.com/crowdbotp/OpenTraj/97ec1d5e1b579f26febeaa9083705952deac338a/"
)

_REGISTRY_FILE = Path(__file__).with_name("registry.txt")


def _absolute_folder_variables() -> None:
    """Make ``$CROWDNAV_DATA_DIR`` and ``$CROWDNAV_CACHE_DIR`` absolute in this process's
    environment (and so in every subprocess it starts)."""
    for name in (DATA_DIR_ENV, CACHE_DIR_ENV):
        value = os.environ.get(name)
        if value and not os.path.isabs(value):
            os.environ[name] = os.path.abspath(value)


_absolute_folder_variables()


class DataNotFoundError(FileNotFoundError):
    """A data file is neither on disk nor downloadable; the message says how to get it."""


@lru_cache(maxsize=1)
def registry() -> dict[str, str]:
    """Relative path -> SHA-256 of every known data file (the manifest kept in the project)."""
    entries: dict[str, str] = {}
    for line in _REGISTRY_FILE.read_text().splitlines():
        if line.strip():
            path, digest = line.split()
            entries[path] = digest
    return entries


def upstream_path(relpath: str) -> str:
    """Path of ``relpath`` inside the authors' repository it comes from
    (:func:`upstream_base_url`)."""
    parts = relpath.split("/")
    if parts[0] == "eth_ucy" and parts[1] == "raw":
        return "datasets/raw/all_data/" + parts[-1]
    if parts[0] == "eth_ucy":
        return "datasets/" + "/".join(parts[1:])
    if parts[0] == "sdd":
        return "datasets/" + relpath
    if parts[0] == "social_implicit_official":
        split = Path(parts[-1]).stem
        return f"checkpoint/social-implicit-{split}/val_best.pth"
    if parts[0] == "social_stgcnn_official":
        split = Path(parts[-1]).stem
        return f"checkpoint/social-stgcnn-{split}/val_best.pth"
    if parts[0] == "scene_maps":
        return "datasets/" + "/".join(parts[1:])
    raise KeyError(f"no upstream location known for {relpath!r}")


def upstream_base_url(relpath: str) -> str:
    """Base URL of the repository ``relpath`` is downloaded from (``$CROWDNAV_DATA_URL`` when
    set, for every file)."""
    override = os.environ.get(DATA_URL_ENV)
    if override:
        return override
    if relpath.split("/")[0] == "social_stgcnn_official":
        return STGCNN_UPSTREAM_BASE_URL
    if relpath.split("/")[0] == "scene_maps":
        return OPENTRAJ_UPSTREAM_BASE_URL
    return UPSTREAM_BASE_URL


def cache_dir() -> Path:
    """The directory downloads are cached in."""
    override = os.environ.get(CACHE_DIR_ENV)
    if override:
        return Path(override)
    import platformdirs

    return Path(platformdirs.user_cache_dir("crowdenv"))


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _how_to_get(relpath: str) -> str:
    return (
        f"Set ${DATA_DIR_ENV} to a folder holding '{relpath}' (the layout of the public "
        f"ETH/UCY copy: eth_ucy/raw/, eth_ucy/<split>/<part>/, social_implicit_official/, "
        f"social_stgcnn_official/, scene_maps/), or put the file at '{cache_dir() / relpath}', or allow a "
        f"download from {upstream_base_url(relpath)}{upstream_path(relpath)}."
    )


def data_path(relpath: str, *, download: bool = True, progress: bool = True) -> Path:
    """Absolute path of the data file ``relpath``, downloading it into the cache if needed."""
    known = registry()
    if relpath not in known:
        raise KeyError(f"unknown data file {relpath!r}; known files are listed in {_REGISTRY_FILE}")
    root = os.environ.get(DATA_DIR_ENV)
    if root:
        candidate = Path(root) / relpath
        if not candidate.is_file():
            raise DataNotFoundError(
                f"${DATA_DIR_ENV}={root} but '{candidate}' does not exist. " + _how_to_get(relpath)
            )
        return candidate
    cached = cache_dir() / relpath
    if cached.is_file() and sha256_of(cached) == known[relpath]:
        return cached
    if not download:
        raise DataNotFoundError(f"'{relpath}' is not available locally. " + _how_to_get(relpath))
    return _download(relpath, known[relpath], progress=progress)


def _download(relpath: str, digest: str, *, progress: bool) -> Path:
    import pooch

    base = upstream_base_url(relpath)
    if not base.endswith("/"):
        base += "/"
    url = base + upstream_path(relpath)
    target = cache_dir() / relpath
    try:
        fetched = pooch.retrieve(
            url,
            known_hash=f"sha256:{digest}",
            fname=target.name,
            path=target.parent,
            progressbar=progress,
        )
    except ValueError as err:  # pooch's hash mismatch; the bad file is already removed
        raise DataNotFoundError(
            f"download of '{relpath}' from {url} failed its SHA-256 check: {err}"
        ) from err
    except Exception as err:  # network errors of any kind
        raise DataNotFoundError(
            f"could not download '{relpath}' from {url} ({type(err).__name__}: {err}). "
            + _how_to_get(relpath)
        ) from err
    return Path(fetched)
