"""The sampling budget shared by the evaluation protocols (Table 1 and online) and their CLI."""

from __future__ import annotations

import argparse
from dataclasses import dataclass


@dataclass(frozen=True)
class SampleBudget:
    """How many forecast samples an evaluation draws per agent, and the seed of the draws.

    ``bon_samples`` samples for the best-of-N ADE/FDE [m]; ``dist_samples`` for AMD/AMV/KDE
    (0 skips them); ``seed`` seeds every draw of the evaluation.
    """

    bon_samples: int = 20
    dist_samples: int = 1000
    seed: int = 0

    def __post_init__(self) -> None:
        if self.bon_samples < 1:
            raise ValueError(f"bon_samples must be >= 1, got {self.bon_samples}")
        if self.dist_samples < 0:
            raise ValueError(f"dist_samples must be >= 0 (0 skips AMD/AMV/KDE), got {self.dist_samples}")

    @classmethod
    def from_args(cls, a: argparse.Namespace) -> SampleBudget:
        """The budget of parsed :func:`add_arguments` flags."""
        return cls(a.bon_samples, a.dist_samples, a.seed)


#: the published evaluation's budget: best of 20, 1000 distribution samples, seed 0
DEFAULT_BUDGET = SampleBudget()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags ``--bon-samples``, ``--dist-samples`` and ``--seed`` of a
    :class:`SampleBudget`, defaulting to :data:`DEFAULT_BUDGET`."""
    p.add_argument("--bon-samples", type=int, default=DEFAULT_BUDGET.bon_samples)
    p.add_argument("--dist-samples", type=int, default=DEFAULT_BUDGET.dist_samples,
                   help="0 skips AMD/AMV/KDE")
    p.add_argument("--seed", type=int, default=DEFAULT_BUDGET.seed)
