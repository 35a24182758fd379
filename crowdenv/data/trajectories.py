"""Parse the standard 4-column annotation files (frame, ped_id, x [m], y [m]) of ETH/UCY and SDD.

Frame ids step by :data:`FRAME_STEP` (10) in ETH/UCY and by :data:`SDD_FRAME_STEP` (12) in the
Stanford Drone Dataset files; one step is :data:`ANNOTATION_DT` = 0.4 s in both.
Malformed input raises :class:`DataFormatError` naming the file and line; nothing is dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

ANNOTATION_DT: Final[float] = 0.4  # [s] between two annotation frames
FRAME_STEP: Final[int] = 10  # frame-id increment of one ETH/UCY annotation step
SDD_FRAME_STEP: Final[int] = 12  # frame-id increment of one SDD annotation step (30 fps video)
#: [m] largest accepted |x| or |y|: the ETH/UCY and SDD files stay within 64 m of their origin,
#: so anything beyond 10 km is a unit or parsing error (and would become a scene's bounds)
MAX_ABS_COORDINATE: Final[float] = 1.0e4


class DataFormatError(ValueError):
    """A data file is malformed; the message names the file and the line."""

    def __init__(self, path: str | Path, line: int | None, message: str) -> None:
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")
        self.path = str(path)
        self.line = line


@dataclass(frozen=True)
class Recording:
    """All pedestrian rows of one recording, sorted by (frame, ped_id).

    ``steps`` are annotation-step indices (frame id // frame step, so 0.4 s apart), ``ped_ids``
    integer ids, ``xy`` positions [m]. ``name`` is the file stem.
    """

    name: str
    steps: np.ndarray  # (R,) int64
    ped_ids: np.ndarray  # (R,) int64
    xy: np.ndarray  # (R, 2) float64 [m]

    @property
    def first_step(self) -> int:
        return int(self.steps.min())

    @property
    def last_step(self) -> int:
        return int(self.steps.max())

    @property
    def duration(self) -> float:
        """Time from the first to the last annotated frame [s]."""
        return (self.last_step - self.first_step) * ANNOTATION_DT

    def dense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The recording on its step grid 0..K-1 (step 0 = the first annotated frame):
        (sorted pedestrian ids (P,), positions (K, P, 2) [m], NaN where absent, present (K, P))."""
        ids, column = np.unique(self.ped_ids, return_inverse=True)
        steps = self.steps - self.first_step
        positions = np.full((int(steps.max()) + 1, len(ids), 2), np.nan)
        present = np.zeros(positions.shape[:2], dtype=bool)
        positions[steps, column] = self.xy
        present[steps, column] = True
        return ids, positions, present

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of all annotated positions [m]."""
        lo = self.xy.min(axis=0)
        hi = self.xy.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _parse_int(token: str, what: str, path: Path, lineno: int) -> int:
    try:
        value = float(token)
    except ValueError:
        raise DataFormatError(path, lineno, f"{what} {token!r} is not a number") from None
    if not math.isfinite(value) or value != int(value):
        raise DataFormatError(path, lineno, f"{what} {token!r} is not an integer")
    return int(value)


def read_trajectories(
    path: str | Path, *, check_gaps: bool = True, frame_step: int = FRAME_STEP
) -> Recording:
    """Read one annotation file (tab or whitespace separated) whose frame ids step by
    ``frame_step`` (:data:`FRAME_STEP` for ETH/UCY, :data:`SDD_FRAME_STEP` for SDD).

    Raises :class:`DataFormatError` (file and line) for a line that is not UTF-8 text, a wrong
    column count, a non-numeric or non-finite field, a coordinate beyond
    :data:`MAX_ABS_COORDINATE`, a frame id not a multiple of ``frame_step``, a duplicate
    (frame, ped) row, a track with a gap (a pedestrian missing from frames inside its own
    track) when ``check_gaps``, and an empty file; :class:`FileNotFoundError` for a missing file.
    """
    path = Path(path)
    if isinstance(frame_step, bool) or not isinstance(frame_step, int) or frame_step < 1:
        raise ValueError(f"frame_step must be a positive integer, got {frame_step!r}")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such data file")
    rows: list[tuple[int, int, float, float]] = []
    line_of: dict[tuple[int, int], int] = {}
    with open(path, "rb") as f:
        for lineno, raw in enumerate(f, start=1):
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as err:
                raise DataFormatError(
                    path, lineno, f"not UTF-8 text (byte {err.start}); is this a binary file?"
                ) from None
            tokens = line.split()
            if not tokens:
                continue
            if len(tokens) != 4:
                raise DataFormatError(
                    path, lineno, f"expected 4 columns (frame, ped_id, x, y), got {len(tokens)}"
                )
            frame = _parse_int(tokens[0], "frame id", path, lineno)
            ped = _parse_int(tokens[1], "pedestrian id", path, lineno)
            coords = []
            for axis, token in zip("xy", tokens[2:], strict=True):
                try:
                    value = float(token)
                except ValueError:
                    raise DataFormatError(path, lineno, f"{axis} {token!r} is not a number") from None
                if not math.isfinite(value):
                    raise DataFormatError(path, lineno, f"{axis} is {token!r}, not a finite number")
                if abs(value) > MAX_ABS_COORDINATE:
                    raise DataFormatError(
                        path, lineno, f"{axis} = {token} m is beyond +-{MAX_ABS_COORDINATE:g} m"
                    )
                coords.append(value)
            if frame % frame_step:
                raise DataFormatError(
                    path, lineno, f"frame id {frame} is not a multiple of {frame_step}"
                )
            key = (frame // frame_step, ped)
            if key in line_of:
                raise DataFormatError(
                    path,
                    lineno,
                    f"duplicate row for frame {frame}, pedestrian {ped} (first at line {line_of[key]})",
                )
            line_of[key] = lineno
            rows.append((key[0], ped, coords[0], coords[1]))
    if not rows:
        raise DataFormatError(path, None, "the file holds no data rows")
    arr_steps = np.array([r[0] for r in rows], dtype=np.int64)
    arr_ids = np.array([r[1] for r in rows], dtype=np.int64)
    arr_xy = np.array([(r[2], r[3]) for r in rows], dtype=np.float64)
    order = np.lexsort((arr_ids, arr_steps))
    arr_steps, arr_ids, arr_xy = arr_steps[order], arr_ids[order], arr_xy[order]
    if check_gaps:
        by_ped = np.lexsort((arr_steps, arr_ids))
        s, p = arr_steps[by_ped], arr_ids[by_ped]
        jump = (np.diff(s) != 1) & (p[1:] == p[:-1])
        if jump.any():
            i = int(np.flatnonzero(jump)[0])
            ped, before, after = int(p[i]), int(s[i]), int(s[i + 1])
            raise DataFormatError(
                path,
                line_of[(after, ped)],
                f"pedestrian {ped} jumps from frame {before * frame_step} to frame "
                f"{after * frame_step} (a gap in its track)",
            )
    return Recording(path.stem, arr_steps, arr_ids, arr_xy)
