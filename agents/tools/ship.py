"""Copy a training run's policy into ``agents/policies/<scene>_<predictor>_seed<k>/`` for evaluate.py.

    python -m agents.tools.ship runs/ppo/CrowdNav-ETH-v0_none_seed0            # final_model.zip
    python -m agents.tools.ship runs/ppo/CrowdNav-ETH-v0_none_seed0 --which best

The final model is the default: the best one is picked on evaluation-window episodes, so
reporting it on the same windows would be optimistic (and with the linearly decaying learning
rate the final model is the converged one).

The folder gets ``model.zip``, ``config.yml`` (the run's config: pipeline, hyperparameters, seed,
training figures, plus which checkpoint was shipped), ``evaluations.csv`` (the training curve),
``curves.png`` and ``pretrain.csv`` (where the run has them) and,
for Social-Implicit policies, ``forecaster.pt``: the weights it was trained with, which
evaluate.py loads instead of ``predictor/weights/<scene>.pt`` (so retrained forecaster weights
never silently change what a shipped policy sees).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from agents.files import (
    POLICIES_DIR,
    load_yaml,
    portable,
    recipe,
    resolve_portable,
    save_yaml,
    weights_fingerprint,
)
from agents.specs import load_ppo


def ship(run: Path, which: str = "final", name: str | None = None, root: Path = POLICIES_DIR,
         note: str | None = None, recipe_name: str | None = None) -> Path:
    """Copy ``run``'s ``<which>_model.zip`` and config into ``root/<name>``; returns the folder.
    ``note`` (e.g. which forecaster it was trained with) is appended to its row label;
    ``recipe_name``: the entry of ``agents/hyperparams/`` the run was trained with (recorded as
    the folder's ``recipe``; checked to exist for the run's env id and forecaster)."""
    if note is not None and (not note.strip() or any(c in note for c in "|\n")):
        raise ValueError(f"note: a non-empty one-line label without '|', got {note!r}")
    cfg = load_yaml(run / "config.yml")
    forecaster = cfg["pipeline"]["predictor"]["type"]
    if recipe_name is not None:
        recipe(recipe_name, cfg["env_id"], forecaster)
        named = {"algo": cfg.get("algo", "ppo"), "recipe": recipe_name}  # first, as in the shipped folders
        cfg = {**named, **{k: v for k, v in cfg.items() if k not in named}}
    name = name or f"{cfg['scene']}_{forecaster}_seed{cfg['seed']}"
    dest = root / name
    dest.mkdir(parents=True, exist_ok=True)
    _copy_without_optimizer_state(run / f"{which}_model.zip", dest / "model.zip")
    shutil.copyfile(run / "evaluations.csv", dest / "evaluations.csv")
    for extra in ("pretrain.csv", "curves.png"):  # the warm start's rounds, the learning curves
        if (run / extra).is_file():
            shutil.copyfile(run / extra, dest / extra)
    source = portable(run)
    cfg["shipped"] = {"from_run": source, "checkpoint": f"{which}_model.zip"}
    if note is not None:
        cfg["shipped"]["note"] = note.strip()
    trained_with = cfg.get("forecaster_weights") or {}
    if (run / "forecaster.pt").is_file():  # the run's frozen copy
        shutil.copyfile(run / "forecaster.pt", dest / "forecaster.pt")
        cfg["shipped"]["forecaster"] = "forecaster.pt"
    elif trained_with.get("sha256"):
        # older runs: bundle the weights on disk only if they are still the ones trained with
        now = weights_fingerprint(cfg["pipeline"]["predictor"]["type"], cfg["scene"])
        if now and now["sha256"] == trained_with["sha256"]:
            shutil.copyfile(resolve_portable(now["path"]), dest / "forecaster.pt")
            cfg["shipped"]["forecaster"] = "forecaster.pt"
        else:
            print(f"warning: {now and now['path']} changed since training; forecaster not bundled",
                  file=sys.stderr)
    save_yaml(cfg, dest / "config.yml")
    return dest


def _copy_without_optimizer_state(source: Path, dest: Path) -> None:
    """Save ``source``'s model to ``dest`` with the optimizer's moment estimates dropped (two
    thirds of the file; evaluation never needs them, and training from the folder restarts
    Adam's moments). The policy's weights are unchanged (tested)."""
    model = load_ppo(source)
    model.policy.optimizer.state.clear()
    tmp = dest.with_name(dest.stem + ".tmp.zip")
    model.save(tmp)
    tmp.replace(dest)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="training run folder")
    ap.add_argument("--which", choices=("best", "final", "pretrained"), default="final",
                    help="checkpoint: final, best, or pretrained (the warm start alone)")
    ap.add_argument("--name", default=None, help="folder name (default <scene>_<predictor>_seed<k>)")
    ap.add_argument("--recipe", default=None,
                    help="the recipe the run was trained with, an entry of agents/hyperparams/ "
                    "(e.g. planner_scored), recorded in the folder's config.yml")
    ap.add_argument("--root", type=Path, default=POLICIES_DIR,
                    help="where the folder goes (default agents/policies/, which evaluate.py "
                    "lists by default; another root keeps a checkpoint out of the table)")
    ap.add_argument("--note", default=None,
                    help="appended to the policy's row label, e.g. 'an earlier forecaster'")
    args = ap.parse_args(argv)
    try:
        print(ship(args.run, args.which, args.name, args.root, args.note, args.recipe))
    except ValueError as err:
        raise SystemExit(f"ship: {err}") from None


if __name__ == "__main__":
    main()
