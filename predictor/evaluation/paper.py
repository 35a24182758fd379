"""The published rows the Table-1 evaluation prints beside ours (the Social-Implicit paper's Tables 1
and 2), and which forecaster each belongs to.

Every row maps a split (and ``"mean"``) to (ADE, FDE, AMD, AMV, KDE): best-of-20 ADE/FDE [m],
AMD/AMV, KDE NLL [nats], as the paper prints them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from predictor.plugins import installed_plugins, parse_forecaster_name

Row = tuple[float, float, float, float, float]


@dataclass(frozen=True)
class PaperRow:
    """A published row: its ``label`` in our tables and its values per split (``"mean"`` too)."""

    label: str
    values: dict[str, Row]


#: The Social-Implicit row of the paper's Table 1.
SOCIAL_IMPLICIT_TABLE1 = PaperRow("paper (Table 1): Social-Implicit", {
    "eth": (0.66, 1.44, 3.05, 0.127, 5.08),
    "hotel": (0.20, 0.36, 0.58, 0.410, 0.59),
    "univ": (0.31, 0.60, 1.65, 0.148, 1.67),
    "zara1": (0.25, 0.50, 1.72, 0.078, 1.24),
    "zara2": (0.22, 0.43, 1.16, 0.106, 0.69),
    "mean": (0.33, 0.67, 1.63, 0.174, 1.85),
})
#: The Social-Implicit row of the paper's Table 2 (the Stanford Drone Dataset).
SOCIAL_IMPLICIT_TABLE2 = PaperRow("paper (Table 2): Social-Implicit", {
    "sdd": (0.47, 0.89, 2.83, 0.077, 3.89),
})
#: The S-STGCNN (Social-STGCNN) row of the paper's Table 1.
SOCIAL_STGCNN_TABLE1 = PaperRow("paper (Table 1): S-STGCNN", {
    "eth": (0.64, 1.11, 3.73, 0.094, 6.83),
    "hotel": (0.49, 0.85, 1.67, 0.297, 1.56),
    "univ": (0.44, 0.79, 3.31, 0.060, 5.65),
    "zara1": (0.34, 0.53, 1.65, 0.149, 1.40),
    "zara2": (0.30, 0.48, 1.57, 0.103, 1.17),
    "mean": (0.44, 0.75, 2.39, 0.104, 3.32),
})

#: the published rows of each model, by the model's evaluation name or its factory's import path
#: (so that an entry point and the import path it names find the same rows)
PAPER_ROWS: dict[str, tuple[PaperRow, ...]] = {
    "ours": (SOCIAL_IMPLICIT_TABLE1, SOCIAL_IMPLICIT_TABLE2),
    "official": (SOCIAL_IMPLICIT_TABLE1, SOCIAL_IMPLICIT_TABLE2),
    "predictor.social_stgcnn:load_social_stgcnn": (SOCIAL_STGCNN_TABLE1,),
}


def _key(model: str) -> str:
    """``model`` itself (options in brackets aside), or for an installed entry point the import
    path it names."""
    try:
        model, _ = parse_forecaster_name(model)
    except ValueError:
        return model
    if model in PAPER_ROWS:
        return model
    point = installed_plugins().get(model)
    return point.value if point is not None else model


def paper_rows(models: Sequence[str], splits: Sequence[str]) -> dict[str, dict[str, Row]]:
    """The published rows of ``models`` that cover every one of ``splits``, label -> split -> row,
    each once, in the order of ``models``; with several splits also their ``"mean"`` (the
    paper's own when ``splits`` are all its splits, else the mean of theirs). A model without a
    published row (any unknown plug-in) adds none."""
    out: dict[str, dict[str, Row]] = {}
    for model in models:
        for row in PAPER_ROWS.get(_key(model), ()):
            if row.label in out or not all(s in row.values for s in splits):
                continue
            cells = {s: row.values[s] for s in splits}
            if len(splits) > 1:
                published = [s for s in row.values if s != "mean"]
                cells["mean"] = row.values["mean"] if sorted(splits) == sorted(published) else tuple(
                    sum(row.values[s][i] for s in splits) / len(splits) for i in range(5))
            out[row.label] = cells
    return out
