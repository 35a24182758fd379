"""Paired comparisons of evaluation rows: exact McNemar tests on the same episodes.

    python agents/compare.py                                   # runs/eval/results.json, ETH
    python agents/compare.py --a "PPO (social_implicit, seed 0)" "PPO (social_implicit, seed 1)" \
        --b "PPO (none, seed 0)" "PPO (none, seed 1)"

Every row of ``agents/evaluate.py`` ran the same episodes (episode i = ``reset(seed=i)`` on the
evaluation windows), so two rows can be compared episode by episode: the exact McNemar test
counts the discordant episodes (A collided and B did not, and the reverse) and asks how likely so
lopsided a split is if A and B were equally likely to collide. With several rows per side
(seeds), row k of A is paired with row k of B and the pairs are pooled.

``--outcomes`` picks the per-episode outcomes tested (default collision and success): any key of
a row's ``per_episode`` (``collision_robot_fault``, ``collision_pedestrian_fault``,
``collision_just_appeared``: the collision's kind), or several joined by ``+`` for "any of them",
e.g. ``collision_robot_fault+collision_pedestrian_fault`` (collisions with people who had not
just appeared).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from agents.stats import PAIRED_OUTCOMES as OUTCOMES
from agents.stats import mcnemar_exact

__all__ = ["OUTCOMES", "compare", "main", "mcnemar_exact"]


def outcome_of(row: dict, outcome: str) -> list[int]:
    """One row's per-episode 0/1 ``outcome``: a ``per_episode`` key, or keys joined by ``+``
    (1 where any of them is 1)."""
    per = row["per_episode"]
    keys = outcome.split("+")
    missing = [k for k in keys if k not in per]
    if missing:
        raise KeyError(f"outcome {missing[0]!r} is not in row {row.get('policy', '?')!r}'s per-episode "
                       f"outcomes {sorted(per)} (rows written before the kinds were kept have "
                       f"collision and success only: evaluate again)")
    return [int(any(values)) for values in zip(*(per[k] for k in keys), strict=True)]


def pooled(rows: dict[str, dict], labels: Sequence[str], outcome: str) -> list[int]:
    """The outcomes of ``labels``' rows, concatenated in order (each row's episodes in order)."""
    out: list[int] = []
    for label in labels:
        if label not in rows:
            raise KeyError(f"no row {label!r} in the results; rows: {sorted(rows)}")
        out += outcome_of(rows[label], outcome)
    return out


def compare(rows: dict[str, dict], a: Sequence[str], b: Sequence[str],
            outcomes: Sequence[str] = OUTCOMES) -> dict[str, dict]:
    """Rates and McNemar tests of A vs B for every one of ``outcomes``."""
    if len(a) != len(b):
        raise ValueError(f"--a and --b need as many rows each, got {len(a)} and {len(b)}")
    result = {}
    for outcome in outcomes:
        xa, xb = pooled(rows, a, outcome), pooled(rows, b, outcome)
        only_a, only_b, p = mcnemar_exact(xa, xb)
        result[outcome] = {"a": sum(xa) / len(xa), "b": sum(xb) / len(xb), "only_a": only_a,
                           "only_b": only_b, "p": p, "pairs": len(xa)}
    return result


def load_rows(path: Path, scene: str) -> dict[str, dict]:
    rows = json.loads(path.read_text())["rows"]
    return {r["policy"]: r for r in rows if r["scene"] == scene}


def _fmt_p(p: float) -> str:
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("runs/eval/results.json"))
    ap.add_argument("--scene", default="eth")
    ap.add_argument("--a", nargs="+", default=None, help="row label(s) of side A")
    ap.add_argument("--b", nargs="+", action="append", default=None,
                    help="row label(s) of side B (repeat --b for several comparisons)")
    ap.add_argument("--outcomes", nargs="+", default=list(OUTCOMES),
                    help="per-episode outcomes to test; join kinds with + for 'any of them'")
    args = ap.parse_args(argv)
    rows = load_rows(args.results, args.scene)
    if args.a is None:  # default: the first Social-Implicit PPO row against every other row
        ppo_si = [k for k in rows if k.startswith("PPO (social_implicit")]
        if not ppo_si:
            raise SystemExit(f"no Social-Implicit PPO row for {args.scene}; pass --a")
        args.a = ppo_si[:1]
    if args.b is None:
        args.b = [[k] for k in rows if k not in args.a]
    lines = [f"| comparison ({args.scene}) | {' | '.join(args.outcomes)} |",
             "|---" * (len(args.outcomes) + 1) + "|"]
    for b in args.b:
        r = compare(rows, args.a, b, args.outcomes)
        cells = [f"{r[o]['a']:.3f} vs {r[o]['b']:.3f}, {_fmt_p(r[o]['p'])}" for o in args.outcomes]
        pairs = r[args.outcomes[0]]["pairs"]
        lines.append(f"| {' + '.join(args.a)} vs {' + '.join(b)} ({pairs} paired episodes) | "
                     + " | ".join(cells) + " |")
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
