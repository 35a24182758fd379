"""Learning-curve pictures of a training run folder (``agents/train_ppo.py``)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of a run's CSV file (``evaluations.csv``, ``pretrain.csv``); [] when absent."""
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def plot_run(run: Path, title: str | None = None) -> Path:
    """``<run>/curves.png``: evaluation success and collision rates against PPO env steps (the
    point at 0 is the policy right after the warm start, if any), and, with a warm start, the
    success of each DAgger round's data collection (the expert's share falling) and the learner's
    agreement with the expert where the expert avoided (``pretrain.csv``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = read_csv(run / "evaluations.csv")
    rounds = read_csv(run / "pretrain.csv")
    fig, axes = plt.subplots(1, 2 if rounds else 1, figsize=(10 if rounds else 6, 3.6), squeeze=False)
    ax = axes[0, 0]
    steps = [float(r["timesteps"]) for r in curve]
    for key, colour in (("success", "C2"), ("collision", "C3")):
        ax.plot(steps, [float(r[key]) for r in curve], "-o", ms=3, color=colour, label=key)
    ax.set_xlabel("PPO env steps")
    ax.set_ylabel("rate on evaluation windows")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if rounds:
        bx = axes[0, 1]
        x = [int(r["round"]) for r in rounds]
        bx.plot(x, [_float(r["success"]) for r in rounds], "-o", color="C2", label="success")
        bx.plot(x, [_float(r["collision"]) for r in rounds], "-o", color="C3", label="collision")
        bx.plot(x, [_float(r["beta"]) for r in rounds], ":", color="grey", label="expert share (beta)")
        if "agreement_avoiding" in rounds[0]:  # runs before this column: not plotted
            bx.plot(x, [_float(r["agreement_avoiding"]) for r in rounds], "--s", ms=4, color="C0",
                    label="learner agrees with expert\n(where it avoids)")
        bx.set_xlabel("DAgger round")
        bx.set_ylabel("rate while collecting (training windows)")
        bx.set_ylim(-0.02, 1.02)
        bx.grid(alpha=0.3)
        bx.legend(fontsize=8)
    fig.suptitle(title or run.name)
    fig.tight_layout()
    out = run / "curves.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")
