"""Shape, dtype, mask and finiteness checks shared by the metric functions.

Every metric accepts one scene (ground truth (T, N, 2)) or a batch of scenes (a leading batch
axis B). Agents are selected by a boolean mask of shape (N,) or (B, N); masked-out agents are
never read, so padding may hold anything (NaN included). NaN or inf at a valid agent raises
``ValueError``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

CHUNK_VALUES = 1 << 25  # batches with more sample values than this are processed in chunks


@dataclass(frozen=True)
class Scenes:
    """Validated input, always in batch form and float64."""

    gt: np.ndarray  # (B, T, N, 2) [m]
    other: np.ndarray  # (B, T, N, ...) samples [m], means [m] or covariances [m^2]
    mask: np.ndarray  # (B, N) bool, True for a valid agent
    batched: bool  # whether the caller passed a batch (results keep the leading axis)

    def at_points(self, arr: np.ndarray) -> np.ndarray:
        """``arr`` (B, T, N, ...) at the valid points, (P, ...); a view when all are valid."""
        if self.mask.all():
            return arr.reshape((-1,) + arr.shape[3:])
        return arr[self.point_mask]

    @property
    def point_mask(self) -> np.ndarray:
        """(B, T, N) bool: the valid (scene, step, agent) points."""
        b, t, n = self.gt.shape[:3]
        return np.broadcast_to(self.mask[:, None, :], (b, t, n))


def _as_real(x: object, name: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
    ):
        raise TypeError(f"{name} must be a real float array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _as_mask(mask: object, shape: tuple[int, int], batched: bool) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    m = np.asarray(mask)
    if m.dtype != np.bool_:
        if not np.issubdtype(m.dtype, np.integer) or not np.isin(m, (0, 1)).all():
            raise TypeError(f"mask must be boolean, got dtype {m.dtype}")
        m = m.astype(bool)
    expected = shape if batched else shape[1:]
    if m.shape != expected:
        raise ValueError(f"mask must have shape {expected}, got {m.shape}")
    return m.reshape(shape)


def prepare(
    gt: object,
    other: object,
    mask: object,
    trailing: tuple[int | None, ...],
    other_name: str = "samples",
    require_valid: bool = True,
) -> Scenes:
    """Validate ``gt`` (T, N, 2) or (B, T, N, 2) against ``other`` (T, N, *trailing).

    ``trailing`` is the expected shape after (T, N); ``None`` matches any positive size
    (the sample count S). ``require_valid``: raise if no agent is valid.
    """
    g = _as_real(gt, "gt")
    o = _as_real(other, other_name)
    if g.ndim not in (3, 4) or g.shape[-1] != 2:
        raise ValueError(f"gt must have shape (T, N, 2) or (B, T, N, 2), got {g.shape}")
    batched = g.ndim == 4
    if not batched:
        g = g[None]
        o = o[None]
    want = g.shape[:3] + tuple(trailing)
    if o.ndim != len(want) or any(w is not None and w != s for w, s in zip(want, o.shape, strict=True)):
        shown = tuple("S" if w is None else w for w in want)
        raise ValueError(
            f"{other_name} must have shape {shown[int(not batched) :]} to match gt, "
            f"got {o.shape[int(not batched) :]}"
        )
    if any(s == 0 for s in o.shape[1:]):
        raise ValueError(f"empty input: T, N and S must be positive, got {o.shape}")
    m = _as_mask(mask, (g.shape[0], g.shape[2]), batched)
    if require_valid and not m.any():
        raise ValueError("no valid agent: every agent is masked out, the average is undefined")
    if m.all():  # no padding: check in place, without gathering copies
        g_ok, o_ok = bool(np.isfinite(g).all()), bool(np.isfinite(o).all())
    else:
        valid = np.broadcast_to(m[:, None, :], g.shape[:3])
        g_ok, o_ok = bool(np.isfinite(g[valid]).all()), bool(np.isfinite(o[valid]).all())
    if not g_ok:
        raise ValueError("gt contains NaN or inf at a valid agent")
    if not o_ok:
        raise ValueError(f"{other_name} contains NaN or inf at a valid agent")
    return Scenes(gt=g, other=o, mask=m, batched=batched)


def scatter(values: np.ndarray, point_mask: np.ndarray, fill: float | int) -> np.ndarray:
    """Place per-valid-point ``values`` (P, ...) into an array shaped like ``point_mask`` (a
    reshaped copy of ``values`` when every point is valid)."""
    if point_mask.all():
        return values.reshape(point_mask.shape + values.shape[1:]).copy()
    out = np.full(point_mask.shape + values.shape[1:], fill, dtype=values.dtype)
    out[point_mask] = values
    return out


def scene_chunks(
    gt: object, other: object, mask: object, max_values: int | None = None
) -> Iterator[tuple[object, object, object]]:
    """Split a batch of scenes along B so that each chunk of ``other`` holds at most about
    ``max_values`` values (bounding the float64 copies); one scene or a small batch is
    yielded whole. Raises if ``mask`` leaves no valid agent at all."""
    if mask is not None and not np.asarray(mask).any():
        raise ValueError("no valid agent: every agent is masked out, the average is undefined")
    max_values = CHUNK_VALUES if max_values is None else max_values
    g, o = np.asarray(gt), np.asarray(other)
    if g.ndim != 4 or o.ndim < 4 or len(o) < 2 or o.size <= max_values:
        yield gt, other, mask
        return
    step = max(1, max_values // max(1, o[0].size))
    m = None if mask is None else np.asarray(mask)
    for i in range(0, len(g), step):
        yield g[i : i + step], o[i : i + step], None if m is None else m[i : i + step]
