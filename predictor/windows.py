"""The 8+12 windows of the ETH/UCY leave-one-out splits (and SDD), their npz cache, and model batches.

A *window* is 20 consecutive annotation frames (8 observed + 12 future, 0.4 s apart) of one
recording; a *scene* is the set of pedestrians present in all 20 frames of a window (windows
with fewer than two such pedestrians are dropped, as in the standard Social-STGCNN loader).
Windows start at every frame (stride 1). Pedestrians are ordered by id inside a scene.

Scenes are stored flat: ``positions`` (A, 20, 2) float64 [m] for all A agents of all scenes,
``starts`` (S+1,) int64 so scene ``i`` is ``positions[starts[i]:starts[i+1]]``.

The preprocessed arrays are cached as ``.npz`` (never pickle) under
``crowdenv.data.cache_dir() / "windows"``, keyed by a hash of the settings and of the files'
names, sizes and modification times. Training (:mod:`predictor.training`) and the Table-1
evaluation (:mod:`predictor.evaluation.table1`) read the same windows.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from crowdenv.data import FRAME_STEP, cache_dir, frame_step_of, read_trajectories, split_files
from predictor.history import OBS_LEN, PRED_LEN

SEQ_LEN = OBS_LEN + PRED_LEN
_CACHE_VERSION = 1


@dataclass(frozen=True)
class SceneSet:
    """All scenes of one split part: ``positions`` (A, 20, 2) [m], ``starts`` (S+1,)."""

    positions: np.ndarray
    starts: np.ndarray

    def __len__(self) -> int:
        return len(self.starts) - 1

    @property
    def num_agents(self) -> int:
        return int(self.positions.shape[0])

    def scene(self, i: int) -> np.ndarray:
        """Absolute positions (N, 20, 2) [m] of scene ``i``."""
        return self.positions[self.starts[i] : self.starts[i + 1]]

    def sizes(self) -> np.ndarray:
        """Number of agents of every scene, (S,)."""
        return np.diff(self.starts)


def windows_of_recording(
    steps: np.ndarray,
    ped_ids: np.ndarray,
    xy: np.ndarray,
    *,
    seq_len: int = SEQ_LEN,
    stride: int = 1,
    min_agents: int = 2,
) -> list[np.ndarray]:
    """Scenes (each (N, seq_len, 2) [m]) of one recording.

    Windows run over the sorted distinct annotated frames; an agent is kept when it has a row
    in every one of the ``seq_len`` frames of the window.
    """
    if seq_len < 1 or stride < 1:
        raise ValueError(f"seq_len and stride must be >= 1, got {seq_len}, {stride}")
    frames, frame_idx = np.unique(steps, return_inverse=True)
    ids, ped_idx = np.unique(ped_ids, return_inverse=True)
    grid = np.full((len(frames), len(ids), 2), np.nan)
    grid[frame_idx, ped_idx] = xy
    present = ~np.isnan(grid[..., 0])  # (F, P)
    scenes: list[np.ndarray] = []
    if len(frames) < seq_len:
        return scenes
    # count of frames present within each window via a cumulative sum
    csum = np.concatenate([np.zeros((1, len(ids)), dtype=np.int64), np.cumsum(present, axis=0)])
    for start in range(0, len(frames) - seq_len + 1, stride):
        full = (csum[start + seq_len] - csum[start]) == seq_len
        if int(full.sum()) < min_agents:
            continue
        block = grid[start : start + seq_len, full]  # (seq_len, N, 2)
        scenes.append(np.ascontiguousarray(block.transpose(1, 0, 2)))
    return scenes


def _files_key(files: Sequence[Path], settings: dict) -> str:
    h = hashlib.sha256()
    h.update(json.dumps({"v": _CACHE_VERSION, **settings}, sort_keys=True).encode())
    for f in files:
        st = Path(f).stat()
        h.update(f"{Path(f).name}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:20]


def build_scenes(
    files: Sequence[Path],
    *,
    seq_len: int = SEQ_LEN,
    stride: int = 1,
    min_agents: int = 2,
    frame_step: int = FRAME_STEP,
) -> SceneSet:
    """Cut every file (frame ids stepping by ``frame_step``) into windows (no cache)."""
    chunks: list[np.ndarray] = []
    for f in files:
        rec = read_trajectories(f, frame_step=frame_step)
        chunks.extend(
            windows_of_recording(
                rec.steps, rec.ped_ids, rec.xy, seq_len=seq_len, stride=stride,
                min_agents=min_agents,
            )
        )
    sizes = np.array([len(c) for c in chunks], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    positions = (
        np.concatenate(chunks, axis=0) if chunks else np.zeros((0, seq_len, 2), dtype=np.float64)
    )
    return SceneSet(positions, starts)


def load_scenes(
    split: str,
    part: str,
    *,
    stride: int = 1,
    min_agents: int = 2,
    use_cache: bool = True,
) -> SceneSet:
    """Scenes of ``split`` (eth, hotel, univ, zara1, zara2 or sdd) and ``part`` (train, val,
    test).

    Files come from :func:`crowdenv.data.split_files`, read on the split's frame grid
    (:func:`crowdenv.data.frame_step_of`); the result is cached as npz.
    """
    files = split_files(split, part)
    if not files:
        raise ValueError(f"split {split!r} part {part!r} has no files")
    settings = {"seq_len": SEQ_LEN, "stride": stride, "min_agents": min_agents}
    key = _files_key(files, settings)
    path = cache_dir() / "windows" / f"{split}_{part}_{key}.npz"
    if use_cache and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            return SceneSet(z["positions"], z["starts"])
    scenes = build_scenes(files, stride=stride, min_agents=min_agents,
                          frame_step=frame_step_of(split))
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez(tmp, positions=scenes.positions, starts=scenes.starts)
        tmp.replace(path)
    return scenes


def to_relative(traj: np.ndarray) -> np.ndarray:
    """Per-step displacements [m] of (..., T, 2) positions; the first step's displacement is 0."""
    rel = np.zeros_like(traj)
    rel[..., 1:, :] = traj[..., 1:, :] - traj[..., :-1, :]
    return rel


def pad_batch(scenes: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack scenes of different sizes: positions (B, Nmax, T, 2) zero padded, mask (B, Nmax)."""
    if not scenes:
        raise ValueError("pad_batch needs at least one scene")
    nmax = max(len(s) for s in scenes)
    t = scenes[0].shape[1]
    out = np.zeros((len(scenes), nmax, t, 2), dtype=np.float64)
    mask = np.zeros((len(scenes), nmax), dtype=bool)
    for i, s in enumerate(scenes):
        out[i, : len(s)] = s
        mask[i, : len(s)] = True
    return out, mask


def prepare_batch(
    scenes: list[np.ndarray], dtype: torch.dtype = torch.float32
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(obs_rel (B,N,8,2), target_rel (B,N,12,2), mask (B,N), last_obs (B,N,2)) tensors."""
    pos, mask = pad_batch(scenes)
    rel = to_relative(pos)
    obs_rel = torch.from_numpy(rel[:, :, :OBS_LEN]).to(dtype)
    tgt_rel = torch.from_numpy(rel[:, :, OBS_LEN:]).to(dtype)
    last = torch.from_numpy(pos[:, :, OBS_LEN - 1]).to(dtype)
    return obs_rel, tgt_rel, torch.from_numpy(mask), last
