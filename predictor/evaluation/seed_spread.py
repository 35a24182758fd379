"""The sampling noise of a Table-1 row: one model's runs with several ``--seed`` values pooled into
the mean and standard deviation per split and metric, beside the model's published row.

    for k in 0 1 2 3 4; do
      python -m predictor.evaluate --forecaster social_stgcnn --split all --seed $k --out runs/t1_$k
    done
    python -m predictor.evaluation.seed_spread runs/t1_*/table1_all.json --model social_stgcnn \\
        --out docs/results/table1_social_stgcnn.json --doc docs/forecaster.md

writes the pooled json and replaces the markdown table between the ``<!-- table1:<model> -->``
and ``<!-- /table1:<model> -->`` markers of ``--doc``. With a single json that is already pooled
(``--from-pooled``) it only regenerates the table; ``--check`` compares instead of writing and
fails when the document differs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from predictor.evaluation.paper import paper_rows

METRICS = ("ade", "fde", "amd", "amv", "kde")
TITLES = {"eth": "ETH", "hotel": "Hotel", "univ": "Univ", "zara1": "Zara1", "zara2": "Zara2",
          "sdd": "SDD", "mean": "mean"}


def pool(runs: Sequence[dict[str, Any]], model: str) -> dict[str, Any]:
    """The pooled record of ``model`` in Table-1 jsons ``runs`` (one per seed, same budget)."""
    if len(runs) < 2:
        raise ValueError(f"need the runs of 2 or more seeds, got {len(runs)}")
    seeds = [r["seed"] for r in runs]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"the runs' seeds repeat: {seeds}")
    for key in ("bon_samples", "dist_samples"):
        if len({r[key] for r in runs}) != 1:
            raise ValueError(f"the runs differ in {key}: {[r[key] for r in runs]}")
    for r in runs:
        if model not in r["results"]:
            raise ValueError(f"model {model!r} is not in a run (it has {sorted(r['results'])})")
    splits = list(runs[0]["results"][model])
    values = {s: {m: [float(r["results"][model][s][m]) for r in runs] for m in METRICS} for s in splits}
    if len(splits) > 1:  # the mean over splits, per seed
        values["mean"] = {m: [float(np.mean([values[s][m][i] for s in splits])) for i in range(len(runs))]
                          for m in METRICS}
    cells = {s: {m: {"mean": float(np.mean(v)), "sd": float(np.std(v, ddof=1)), "values": v}
                 for m, v in per.items()} for s, per in values.items()}
    return {"model": model, "seeds": seeds, "bon_samples": runs[0]["bon_samples"],
            "dist_samples": runs[0]["dist_samples"], "metrics": runs[0]["metrics"],
            "splits": splits, "cells": cells,
            "agents": {s: runs[0]["results"][model][s]["agents"] for s in splits},
            "paper": paper_rows([model], splits)}


def _spread(cell: dict[str, float], digits: int) -> str:
    return f"{cell['mean']:.{digits}f} ± {cell['sd']:.{digits}f}"


def markdown(pooled: dict[str, Any]) -> str:
    """The pooled row (mean +- sd over seeds) beside each published row, one line per split."""
    cells, paper = pooled["cells"], pooled["paper"]
    label, published = next(iter(paper.items()), (None, {}))  # the first published row
    seeds = pooled["seeds"]
    lines = [f"Ours: mean ± sd over sampling seeds {', '.join(map(str, seeds))} ({len(seeds)} runs); "
             f"best-of-{pooled['bon_samples']} ADE/FDE [m], AMD/AMV from {pooled['dist_samples']} "
             f"samples, KDE NLL [nats]" + (f"; {label}." if label else "."),
             "",
             "| split | ADE/FDE ours | paper | AMD/AMV ours | paper | KDE ours | paper "
             "| (AMD+AMV)/2 ours | paper |",
             "|---|---|---|---|---|---|---|---|---|"]
    for split, c in cells.items():
        p = published.get(split)
        ours = (f"{_spread(c['ade'], 3)} / {_spread(c['fde'], 3)}",
                f"{_spread(c['amd'], 3)} / {_spread(c['amv'], 3)}", _spread(c['kde'], 2),
                f"{(c['amd']['mean'] + c['amv']['mean']) / 2:.2f}")
        theirs = ((f"{p[0]:.2f}/{p[1]:.2f}", f"{p[2]:.2f}/{p[3]:.3f}", f"{p[4]:.2f}",
                   f"{(p[2] + p[3]) / 2:.2f}") if p else ("-",) * 4)
        row = [TITLES.get(split, split)] + [x for pair in zip(ours, theirs, strict=True) for x in pair]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def markers(model: str) -> tuple[str, str]:
    """The begin and end markers of ``model``'s table in a document."""
    return f"<!-- table1:{model} -->", f"<!-- /table1:{model} -->"


def with_table(doc: str, model: str, table: str) -> str:
    """``doc`` with the text between ``model``'s markers replaced by ``table``."""
    begin, end = markers(model)
    start, stop = doc.find(begin), doc.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"the document has no markers {begin!r} ... {end!r}")
    return doc[:start + len(begin)] + "\n" + table + doc[stop:]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="table1_*.json of python -m predictor.evaluate")
    ap.add_argument("--model", required=True, help="the model's name in the runs' results")
    ap.add_argument("--out", type=Path, help="write the pooled json here")
    ap.add_argument("--doc", type=Path, help="a markdown file with the model's markers")
    ap.add_argument("--from-pooled", action="store_true", help="RUNS is one pooled json")
    ap.add_argument("--check", action="store_true", help="compare --doc only; exit 1 if it differs")
    a = ap.parse_args(argv)
    loaded = [json.loads(p.read_text(encoding="utf-8")) for p in a.runs]
    pooled = loaded[0] if a.from_pooled else pool(loaded, a.model)
    table = markdown(pooled)
    if a.out is not None and not a.check:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(pooled, indent=1) + "\n", encoding="utf-8")
    print(table)
    if a.doc is not None:
        old = a.doc.read_text(encoding="utf-8")
        new = with_table(old, a.model, table)
        if a.check:
            if new != old:
                print(f"{a.doc} differs from what the json gives", file=sys.stderr)
                return 1
        elif new != old:
            a.doc.write_text(new, encoding="utf-8")
            print(f"wrote {a.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
