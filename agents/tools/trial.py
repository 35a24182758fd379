"""One sweep trial: train, then evaluate on the benchmark's episodes (run by ``agents.tools.sweep``).

    python -m agents.tools.trial runs/sweep/trials/eth_none_seed0

The folder's ``trial.yml`` (written by the sweep) holds the ``train_ppo.py`` arguments and the
evaluation episodes. The trial trains into ``run/`` (``agents/train_ppo.py``'s run folder), ships
the final model into ``policy/`` (``agents.tools.ship``, as the shipped policies; with a warm start
also the warm-started policy into ``policy_warm_start/``), evaluates it (and that one) like
``agents/evaluate.py`` (episode i = ``reset(seed=seed + i)`` on the evaluation windows) and writes
``result.json`` last, atomically: its presence marks the trial finished.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from agents.files import load_yaml

RESULT = "result.json"
SPEC = "trial.yml"


def write_json_atomic(data: Any, path: Path) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file (never half-written)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=1, allow_nan=True)
    os.replace(tmp, path)


def run(folder: Path) -> dict[str, Any]:
    """Train and evaluate the trial in ``folder``; returns what it writes to ``result.json``."""
    from agents import train_ppo
    from agents.evaluate import episode_results, make_row
    from agents.specs import policy_label
    from agents.tools.ship import ship

    spec = load_yaml(folder / SPEC)
    run_dir = train_ppo.main([*spec["train_args"], "--out", str(folder / "run"), "--no-progress"])
    policy = ship(run_dir, "final", name="policy", root=folder)
    table = spec["table"]
    seeds = range(int(table["seed"]), int(table["seed"]) + int(table["episodes"]))
    start = time.perf_counter()
    results = episode_results(str(policy), spec["scene"], seeds)
    wall = time.perf_counter() - start
    row = make_row(spec["scene"], f"trials/{folder.name}/policy", policy_label(str(policy)), results, wall)
    print(f"evaluated {len(results)} episodes in {wall:.1f} s: success {row['success']:.3f} "
          f"collision {row['collision']:.3f}", flush=True)
    train = load_yaml(run_dir / "config.yml").get("result", {})
    out = {"trial": spec, "row": row, "episodes": results, "train": train}
    if (run_dir / "pretrained_model.zip").is_file():  # the warm start alone, on the same episodes
        warm = ship(run_dir, "pretrained", name="policy_warm_start", root=folder)
        out["warm_start_episodes"] = episode_results(str(warm), spec["scene"], seeds)
        out["warm_start_row"] = make_row(spec["scene"], f"trials/{folder.name}/policy_warm_start",
                                         policy_label(str(warm)) + " warm start only",
                                         out["warm_start_episodes"], 0.0)
    write_json_atomic(out, folder / RESULT)
    return out


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        raise SystemExit("usage: python -m agents.tools.trial TRIAL_FOLDER")
    folder = Path(argv[0]).resolve()
    if not (folder / SPEC).is_file():
        raise SystemExit(f"{folder}: no {SPEC}")
    run(folder)


if __name__ == "__main__":
    main()
