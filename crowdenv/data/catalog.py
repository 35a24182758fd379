"""Which recordings make up each ETH/UCY scene, and where the split files (ETH/UCY and SDD) are."""

from __future__ import annotations

from pathlib import Path
from typing import Final

from crowdenv.data.locate import data_path, registry
from crowdenv.data.trajectories import FRAME_STEP, SDD_FRAME_STEP, Recording, read_trajectories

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
#: the Stanford Drone Dataset split (the authors' train/val/test cut of every SDD scene): for
#: evaluating forecasters only, never an env scene
SDD_SPLIT: Final[str] = "sdd"
#: every split a forecaster can be evaluated on: the leave-one-out splits, then SDD
EVAL_SPLITS: Final[tuple[str, ...]] = (*SPLITS, SDD_SPLIT)
PARTS: Final[tuple[str, ...]] = ("train", "val", "test")


def raw_recording_path(name: str) -> Path:
    """Path of a whole recording, e.g. ``raw_recording_path("biwi_eth")``."""
    return data_path(f"eth_ucy/raw/{name}.txt")


def load_recording(name: str) -> Recording:
    """Parse a whole recording (see :func:`read_trajectories`)."""
    return read_trajectories(raw_recording_path(name))


def frame_step_of(split: str) -> int:
    """Frame-id increment of one annotation step in the files of ``split`` (one of
    :data:`EVAL_SPLITS`)."""
    if split not in EVAL_SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {EVAL_SPLITS}")
    return SDD_FRAME_STEP if split == SDD_SPLIT else FRAME_STEP


def split_files(split: str, part: str) -> list[Path]:
    """The files of ``split`` for ``part``: a leave-one-out split (eth, hotel, univ, zara1,
    zara2) or ``sdd`` (read them with ``frame_step=frame_step_of(split)``)."""
    if split not in EVAL_SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {EVAL_SPLITS}")
    if part not in PARTS:
        raise ValueError(f"unknown part {part!r}; expected one of {PARTS}")
    prefix = f"{SDD_SPLIT}/{part}/" if split == SDD_SPLIT else f"eth_ucy/{split}/{part}/"
    return [data_path(rel) for rel in sorted(registry()) if rel.startswith(prefix)]


def official_checkpoint_path(split: str) -> Path:
    """The authors' released Social-Implicit checkpoint for ``split`` (or ``sdd``)."""
    return data_path(f"social_implicit_official/{split}.pth")


def social_stgcnn_checkpoint_path(split: str) -> Path:
    """The authors' released Social-STGCNN checkpoint for the leave-one-out ``split``."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    return data_path(f"social_stgcnn_official/{split}.pth")
