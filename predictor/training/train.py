"""Train Social-Implicit with IMLE and the Social-Loss on one ETH/UCY leave-one-out split.

    python -m predictor.train --split eth [--epochs 50 --lr 1 --lr-drop-epoch 45]

(``python -m predictor.train`` runs this module, :mod:`predictor.training.train`.)

Paper recipe (defaults): SGD, learning rate 1 divided by 10 after 45 of 50 epochs, batches of
128 scenes, K = 20 samples per scene, one random augmentation per scene (or none).
Every epoch is validated (best-of-20 ADE/FDE and the loss on the val part, fixed noise);
the checkpoint with the lowest validation (ADE + FDE) / 2 is kept. A run folder
(``runs/<split>-<tag>``) holds ``config.json`` (the resolved settings), ``history.jsonl``,
``last.pt`` (for ``--resume``) and ``best.pt``. After training, the noise scale (and with
``--observed-noise`` the per-bin input-noise factors) is chosen on validation
(:mod:`predictor.training.calibrate`) into ``calibrated.pt``; ``--ship`` copies it to
``predictor/weights/<split>.pt``. The further corrections of the shipped files are set by
``python -m predictor.training.calibrate`` (predictor/weights/README.md).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from crowdenv.data.catalog import SPLITS
from predictor.inference import WEIGHTS_DIR
from predictor.model import SocialImplicit, noise_sigmas_for
from predictor.training.calibrate import (
    NOISE_SCALE_FACTORS,
    calibrate_noise,
    calibrate_observed_noise,
    scale_noise,
)
from predictor.training.checkpoint import save_checkpoint
from predictor.training.data import aug_rotate, aug_speed, aug_truncate, augment_scene
from predictor.training.losses import LossWeights, social_loss
from predictor.windows import SceneSet, load_scenes, prepare_batch


@dataclass
class TrainConfig:
    """Resolved training settings (saved as ``config.json`` in the run folder)."""

    split: str = "eth"
    epochs: int = 50
    lr: float = 1.0
    optimizer: str = "sgd"  # "sgd" (paper) or "adam"
    lr_drop_epoch: int = 45  # lr /= 10 from this epoch on (0-based count of finished epochs)
    batch_size: int = 128  # scenes per SGD step
    samples: int = 20  # K, IMLE samples per scene
    zones: str = "paper"
    select: str = "scene"
    augment: bool = True
    rotate_all: bool = False  # also rotate every training scene by a random angle
    truncate: float = 0.0  # per-agent probability of a history cut to 1..7 frames (env padding)
    speed_up: float = 0.0  # per-scene probability of displacements scaled by U(1, speed_up_max)
    speed_up_max: float = 2.5  # [1] largest speed factor of --speed-up (faster crowds than trained)
    val_protocol: str = "windows"  # checkpoint selection: "windows" (8+12 val windows) or "online"
    calibrate_on: str = "windows"  # noise calibration objective: "windows", "online" or "both"
    init: str = ""  # start from this weights file (a shipped/calibrated .pt) instead of zeros
    seed: int = 0
    threads: int = 1
    max_train_scenes: int = 0  # 0 = all (a smaller number is for quick checks)
    loss: dict = field(default_factory=lambda: asdict(LossWeights()))
    noise_sigmas: tuple[float, ...] = ()


def seed_everything(seed: int) -> None:
    """Seed python-free RNGs used here (torch and numpy generators are explicit elsewhere)."""
    torch.manual_seed(seed)
    np.random.seed(seed % (2**32))  # noqa: NPY002 - only for third-party code paths


@torch.no_grad()
def validate(
    model: SocialImplicit,
    scenes: SceneSet,
    *,
    samples: int = 20,
    batch_size: int = 128,
    seed: int = 1234,
    weights: LossWeights | None = None,
    select: str = "scene",
) -> dict[str, float]:
    """Best-of-``samples`` ADE/FDE [m] (per agent, averaged over agents) and the mean loss."""
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    ade_sum = fde_sum = 0.0
    n_agents = 0
    loss_sum = 0.0
    n_batches = 0
    for start in range(0, len(scenes), batch_size):
        batch = [scenes.scene(i) for i in range(start, min(start + batch_size, len(scenes)))]
        obs_rel, tgt_rel, mask, _ = prepare_batch(batch)
        pred = model(obs_rel, mask, samples, generator=gen)
        loss, _ = social_loss(pred, tgt_rel, mask, weights, select=select)
        loss_sum += float(loss)
        n_batches += 1
        err = torch.linalg.vector_norm(
            torch.cumsum(pred, -2) - torch.cumsum(tgt_rel, -2).unsqueeze(1), dim=-1
        )  # (B, K, N, T)
        ade = err.mean(-1).amin(1)  # (B, N)
        fde = err[..., -1].amin(1)
        ade_sum += float(ade[mask].sum())
        fde_sum += float(fde[mask].sum())
        n_agents += int(mask.sum())
    return {
        "ade": ade_sum / max(n_agents, 1),
        "fde": fde_sum / max(n_agents, 1),
        "loss": loss_sum / max(n_batches, 1),
    }


#: noise-scale factors tried by the per-epoch online validation (IMLE shrinks the noise during
#: training, so a checkpoint is judged at its best factor, as the calibration will use it)
VAL_NOISE_FACTORS = (1.0, 1.5, 2.0, 3.0)


def validate_online(
    model: SocialImplicit, points: object, *, seed: int = 1234,
    factors: tuple[float, ...] = VAL_NOISE_FACTORS,
) -> dict[str, float]:
    """Pooled best-of-20 ADE/FDE [m] of the online protocol (:mod:`predictor.evaluation.online`) on
    ``points`` (the val part) at the best of the noise-scale ``factors`` (by (ADE+FDE)/2), the
    factor, and the mean ADE/FDE of the bins with 2..7 observed frames there."""
    from predictor.evaluation.budget import SampleBudget
    from predictor.evaluation.online import evaluate_online
    from predictor.inference import Forecaster

    base = [c.noise_w.detach().clone() for c in model.implicit_cells]
    best: dict[str, float] = {}
    try:
        for f in factors:
            scale_noise(model, base, f)
            r = evaluate_online(points, Forecaster(model).predict,  # type: ignore[arg-type]
                                SampleBudget(dist_samples=0, seed=seed))
            if best and r["all"]["ade"] + r["all"]["fde"] >= best["ade"] + best["fde"]:
                continue
            short = [r[str(b)] for b in range(2, 8) if r[str(b)]["count"]]
            best = {
                "ade": r["all"]["ade"], "fde": r["all"]["fde"], "factor": f,
                "short_ade": float(np.mean([x["ade"] for x in short])) if short else math.nan,
                "short_fde": float(np.mean([x["fde"] for x in short])) if short else math.nan,
            }
    finally:
        scale_noise(model, base, 1.0)
    return best


def train(cfg: TrainConfig, run_dir: Path, *, resume: bool = False, progress: bool = True) -> dict:
    """Run the training; returns the summary written to ``run_dir / "summary.json"``."""
    from tqdm import tqdm

    if not 0.0 <= cfg.speed_up <= 1.0 or cfg.speed_up_max < 1.0:
        raise ValueError(f"speed_up must be a probability in [0, 1] and speed_up_max >= 1, got "
                         f"{cfg.speed_up} and {cfg.speed_up_max}")
    torch.set_num_threads(max(cfg.threads, 1))
    seed_everything(cfg.seed)
    if not cfg.noise_sigmas:
        cfg.noise_sigmas = noise_sigmas_for(cfg.split)
    weights = LossWeights(**cfg.loss)
    train_set = load_scenes(cfg.split, "train")
    val_set = load_scenes(cfg.split, "val")
    if cfg.val_protocol not in ("windows", "online"):
        raise ValueError(f"val_protocol must be 'windows' or 'online', got {cfg.val_protocol!r}")
    online_val = None
    if cfg.val_protocol == "online":
        from predictor.evaluation.online import load_points

        online_val = load_points(cfg.split, "val")
    model = SocialImplicit(cfg.noise_sigmas, zones=cfg.zones)  # type: ignore[arg-type]
    recipe = ["train"]  # the steps that made the weights, by name (the meta's "recipe")
    if cfg.init:
        init = torch.load(cfg.init, map_location="cpu", weights_only=True)
        recipe = [*json.loads(init.get("meta", "{}")).get("recipe", {}).get("steps", []),
                  "fine-tune"]
        init_cfg = json.loads(init["config"])
        if init_cfg["zones"] != cfg.zones or tuple(init_cfg["noise_sigmas"]) != tuple(
            cfg.noise_sigmas
        ):
            raise ValueError(f"--init {cfg.init}: zones/noise sigmas {init_cfg['zones']}, "
                             f"{init_cfg['noise_sigmas']} differ from {cfg.zones}, {cfg.noise_sigmas}")
        model.load_state_dict(init["state_dict"])
        print(f"initialised from {cfg.init}")
    if cfg.optimizer == "sgd":
        opt: torch.optim.Optimizer = torch.optim.SGD(model.parameters(), lr=cfg.lr)
    elif cfg.optimizer == "adam":
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    else:
        raise ValueError(f"optimizer must be 'sgd' or 'adam', got {cfg.optimizer!r}")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    start_epoch = 0
    best = {"score": math.inf, "epoch": -1}
    history: list[dict] = []
    if resume and (run_dir / "last.pt").is_file():
        ck = torch.load(run_dir / "last.pt", map_location="cpu", weights_only=True)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        start_epoch = int(ck["epoch"]) + 1
        best = {"score": float(ck["best_score"]), "epoch": int(ck["best_epoch"])}
        history = json.loads(ck["history"])
        print(f"resumed from epoch {start_epoch}")

    n_train = len(train_set) if cfg.max_train_scenes <= 0 else min(cfg.max_train_scenes, len(train_set))
    print(f"split {cfg.split}: {n_train} train scenes, {len(val_set)} val scenes, "
          f"{model.num_parameters()} parameters, zones={cfg.zones}")
    for epoch in range(start_epoch, cfg.epochs):
        lr = cfg.lr * (0.1 if epoch >= cfg.lr_drop_epoch else 1.0)
        for g in opt.param_groups:
            g["lr"] = lr
        # the epoch's randomness depends only on (seed, epoch): resuming reproduces it
        rng = np.random.default_rng([cfg.seed, epoch])
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        order = rng.permutation(len(train_set))[:n_train]
        model.train()
        t0 = time.perf_counter()
        parts_sum: dict[str, float] = {}
        n_steps = 0
        bar = tqdm(
            range(0, n_train, cfg.batch_size), desc=f"{cfg.split} epoch {epoch + 1}/{cfg.epochs}",
            disable=not progress, mininterval=5.0,
        )
        for start in bar:
            ids = order[start : start + cfg.batch_size]
            batch = [train_set.scene(int(i)) for i in ids]
            if cfg.augment:
                batch = [augment_scene(s, rng, train_set) for s in batch]
            if cfg.rotate_all:
                batch = [aug_rotate(s, rng) for s in batch]
            if cfg.speed_up > 0:
                batch = [aug_speed(s, rng, 1.0, cfg.speed_up_max) if rng.random() < cfg.speed_up else s
                         for s in batch]
            if cfg.truncate > 0:
                batch = [aug_truncate(s, rng, cfg.truncate) for s in batch]
            obs_rel, tgt_rel, mask, _ = prepare_batch(batch)
            pred = model(obs_rel, mask, cfg.samples, generator=gen)
            loss, parts = social_loss(pred, tgt_rel, mask, weights, select=cfg.select)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if not torch.isfinite(loss):
                raise FloatingPointError(f"loss became {float(loss)} at epoch {epoch}")
            opt.step()
            n_steps += 1
            for k, v in parts.items():
                parts_sum[k] = parts_sum.get(k, 0.0) + v
            bar.set_postfix(l1=f"{parts['l1']:.4f}")
        train_time = time.perf_counter() - t0
        val = validate(model, val_set, samples=cfg.samples, weights=weights, select=cfg.select)
        score = 0.5 * (val["ade"] + val["fde"])
        if online_val is not None:
            val.update({f"online_{k}": v for k, v in validate_online(model, online_val).items()})
            score = 0.5 * (val["online_ade"] + val["online_fde"])
            model.train()
        rec = {
            "epoch": epoch + 1, "lr": lr, "train_s": round(train_time, 2),
            **{f"train_{k}": v / max(n_steps, 1) for k, v in parts_sum.items()},
            **{f"val_{k}": v for k, v in val.items()},
        }
        if score < best["score"]:
            best = {"score": score, "epoch": epoch + 1}
            save_weights(model, run_dir / "best.pt", cfg,
                         {"epoch": epoch + 1, **val, "recipe": {"steps": recipe}})
        rec["best_epoch"] = best["epoch"]
        history.append(rec)
        with open(run_dir / "history.jsonl", "a") as f:
            f.write(json.dumps(rec) + "\n")
        print(json.dumps(rec), flush=True)
        torch.save(
            {
                "model": model.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch,
                "best_score": best["score"], "best_epoch": best["epoch"],
                "history": json.dumps(history),
            },
            run_dir / "last.pt",
        )
    summary = {
        "split": cfg.split, "best_epoch": best["epoch"], "best_val_score": best["score"],
        "mean_epoch_train_s": float(np.mean([h["train_s"] for h in history])) if history else None,
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def calibrate_run(
    run_dir: Path, *, ship: bool = False, factors: tuple[float, ...] = NOISE_SCALE_FACTORS,
    on: str | None = None, observed_noise: bool = False,
) -> dict:
    """Calibrate ``run_dir/best.pt`` (:func:`predictor.training.calibrate.calibrate_noise`,
    with ``observed_noise`` also :func:`~predictor.training.calibrate.calibrate_observed_noise`)
    into ``calibrated.pt``."""
    ck = torch.load(run_dir / "best.pt", map_location="cpu", weights_only=True)
    cfg = TrainConfig(**json.loads(ck["config"]))
    cfg.noise_sigmas = tuple(cfg.noise_sigmas)
    model = SocialImplicit(cfg.noise_sigmas, zones=cfg.zones)  # type: ignore[arg-type]
    model.load_state_dict(ck["state_dict"])
    torch.set_num_threads(max(cfg.threads, 1))
    if on is not None:
        cfg.calibrate_on = on
    pts = None
    if cfg.calibrate_on != "windows":
        from predictor.evaluation.online import load_points

        pts = load_points(cfg.split, "val")
    cal = calibrate_noise(model, load_scenes(cfg.split, "val"), on=cfg.calibrate_on,
                          online_points=pts, factors=factors)
    meta = {**json.loads(ck["meta"]), "noise_calibration": cal}
    steps = [*meta.get("recipe", {}).get("steps", []), "noise-scale"]
    if observed_noise:
        if pts is None:
            from predictor.evaluation.online import load_points

            pts = load_points(cfg.split, "val")
        obs = calibrate_observed_noise(model, pts)
        meta["observed_noise"] = obs["observed_noise"]
        meta["observed_noise_calibration"] = obs["rows"]
        steps.append("observed-noise")
        cal["observed_noise"] = obs["observed_noise"]
        print(f"observed-noise factors (bins 1..8): {obs['observed_noise']}")
    meta["recipe"] = {"steps": steps}
    save_weights(model, run_dir / "calibrated.pt", cfg, meta)
    (run_dir / "calibration.json").write_text(json.dumps(cal, indent=2))
    if ship:
        WEIGHTS_DIR.mkdir(exist_ok=True)
        shutil.copyfile(run_dir / "calibrated.pt", WEIGHTS_DIR / f"{cfg.split}.pt")
        print(f"shipped {WEIGHTS_DIR / (cfg.split + '.pt')}")
    return cal


def save_weights(model: SocialImplicit, path: Path, cfg: TrainConfig, meta: dict) -> None:
    """Write a float32 weights file: state dict + config + metadata (loadable weights_only)."""
    sd = {k: v.detach().to(torch.float32).clone() for k, v in model.state_dict().items()}
    save_checkpoint(
        {"state_dict": sd, "config": json.dumps(asdict(cfg)), "meta": json.dumps(meta)}, path)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    d = TrainConfig()
    p.add_argument("--split", required=True, choices=SPLITS)
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--optimizer", choices=["sgd", "adam"], default=d.optimizer)
    p.add_argument("--lr-drop-epoch", type=int, default=d.lr_drop_epoch)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--samples", type=int, default=d.samples)
    p.add_argument("--zones", choices=["paper", "reference"], default=d.zones)
    p.add_argument("--select", choices=["scene", "agent"], default=d.select)
    p.add_argument("--no-augment", action="store_true")
    p.add_argument("--rotate-all", action="store_true",
                   help="rotate every training scene by a random angle (on top of --augment)")
    p.add_argument("--truncate", type=float, default=d.truncate,
                   help="per-agent probability of cutting the observed history to 1..7 frames "
                        "with the env's padding (predictor.history)")
    p.add_argument("--speed-up", type=float, default=d.speed_up,
                   help="per-scene probability of scaling the scene's displacements by a factor "
                        "in [1, --speed-up-max] (crowds faster than the training scenes')")
    p.add_argument("--speed-up-max", type=float, default=d.speed_up_max)
    p.add_argument("--val-protocol", choices=["windows", "online"], default=d.val_protocol,
                   help="best checkpoint by val 8+12 windows or by the online protocol on val")
    p.add_argument("--calibrate-on", choices=["windows", "online", "both"],
                   default=None, help="noise-scale calibration objective (val part; default "
                   f"{d.calibrate_on}, or the run's own with --calibrate-only)")
    p.add_argument("--factors", default=",".join(f"{f:g}" for f in NOISE_SCALE_FACTORS),
                   help="noise-scale factors tried by the calibration")
    p.add_argument("--observed-noise", action="store_true",
                   help="after the calibration, choose per-observed-frame noise factors (bins "
                        "1..7) on the online val points (stored in the weights' meta)")
    p.add_argument("--init", default=d.init,
                   help="start from this weights file (e.g. a run's calibrated.pt) (fine-tuning)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=d.threads)
    p.add_argument("--max-train-scenes", type=int, default=0)
    p.add_argument("--run-dir", type=Path, default=None, help="default runs/<split>-<tag>")
    p.add_argument("--tag", default="default")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--ship", action="store_true",
                   help="copy the (calibrated) best weights to predictor/weights/<split>.pt")
    p.add_argument("--no-calibrate", action="store_true",
                   help="skip the noise-scale calibration on validation after training")
    p.add_argument("--calibrate-only", action="store_true",
                   help="only calibrate the existing run folder's best.pt")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    cfg = TrainConfig(
        split=a.split, epochs=a.epochs, lr=a.lr, optimizer=a.optimizer, lr_drop_epoch=a.lr_drop_epoch,
        batch_size=a.batch_size, samples=a.samples, zones=a.zones, select=a.select,
        augment=not a.no_augment, rotate_all=a.rotate_all, seed=a.seed, threads=a.threads,
        max_train_scenes=a.max_train_scenes, truncate=a.truncate, val_protocol=a.val_protocol,
        speed_up=a.speed_up, speed_up_max=a.speed_up_max,
        calibrate_on=a.calibrate_on or d.calibrate_on, init=a.init,
    )
    factors = tuple(float(x) for x in a.factors.split(","))
    run_dir = a.run_dir or Path("runs") / f"{a.split}-{a.tag}"
    if not a.calibrate_only:
        summary = train(cfg, run_dir, resume=a.resume, progress=not a.no_progress)
        print(json.dumps(summary, indent=2))
    if a.no_calibrate:
        if a.ship:
            WEIGHTS_DIR.mkdir(exist_ok=True)
            shutil.copyfile(run_dir / "best.pt", WEIGHTS_DIR / f"{a.split}.pt")
            print(f"shipped {WEIGHTS_DIR / (a.split + '.pt')}")
        return
    cal = calibrate_run(run_dir, ship=a.ship, factors=factors, on=a.calibrate_on,
                        observed_noise=a.observed_noise)
    print(f"noise scale x{cal['factor']:g} chosen on validation")


if __name__ == "__main__":
    main()
