"""Which recordings make up each ETH/UCY scene, and where the split files are."""

from __future__ import annotations

from pathlib import Path
from typing import Final

from crowdenv.data.locate import data_path, registry
from crowdenv.data.trajectories import Recording, read_trajectories

SCENE_RECORDINGS: Final[dict[str, tuple[str, ...]]] = {
    "eth": ("biwi_eth",),
    "hotel": ("biwi_hotel",),
    "univ": ("students001", "students003"),
    "zara1": ("crowds_zara01",),
    "zara2": ("crowds_zara02",),
}
#: Recordings that only serve as extra training data.
EXTRA_RECORDINGS: Final[tuple[str, ...]] = ("crowds_zara03", "uni_examples")
#: the leave-one-out splits, one per scene (the split named after a scene holds it out)
SPLITS: Final[tuple[str, ...]] = tuple(SCENE_RECORDINGS)
PARTS: Final[tuple[str, ...]] = ("train", "val", "test")


def raw_recording_path(name: str) -> Path:
    """Path of a whole recording, e.g. ``raw_recording_path("biwi_eth")``."""
    return data_path(f"eth_ucy/raw/{name}.txt")


def load_recording(name: str) -> Recording:
    """Parse a whole recording (see :func:`read_trajectories`)."""
    return read_trajectories(raw_recording_path(name))


def split_files(split: str, part: str) -> list[Path]:
    """The files of the leave-one-out ``split`` (eth, hotel, univ, zara1, zara2) for ``part``."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    if part not in PARTS:
        raise ValueError(f"unknown part {part!r}; expected one of {PARTS}")
    prefix = f"eth_ucy/{split}/{part}/"
    return [data_path(rel) for rel in sorted(registry()) if rel.startswith(prefix)]


def official_checkpoint_path(split: str) -> Path:
    """The authors' released Social-Implicit checkpoint for ``split`` (or ``sdd``)."""
    return data_path(f"social_implicit_official/{split}.pth")


def social_stgcnn_checkpoint_path(split: str) -> Path:
    """The authors' released Social-STGCNN checkpoint for the leave-one-out ``split``."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    return data_path(f"social_stgcnn_official/{split}.pth")
