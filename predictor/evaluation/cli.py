"""``python -m predictor.evaluate``: the Table-1 evaluation (:mod:`predictor.evaluation.table1`)
or the online protocol (:mod:`predictor.evaluation.online`, ``--protocol online``).

    python -m predictor.evaluate --split eth            # one split
    python -m predictor.evaluate --split all            # all five and the mean
    python -m predictor.evaluate --split sdd            # the paper's Table 2 (SDD, official)
    python -m predictor.evaluate --protocol online --split all   # as the env sees
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from crowdenv.data.catalog import SDD_SPLIT, SPLITS
from predictor.evaluation import budget


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--split", default="all",
                   help="eth, hotel, univ, zara1, zara2 or all (the five); sdd (table1 only, "
                        "alone, the authors' checkpoint: the paper's Table 2)")
    p.add_argument("--protocol", choices=["table1", "online"], default="table1",
                   help="table1: full-history 8+12 windows of the test part; online: every "
                        "annotation step, env padding, binned by observed frames")
    p.add_argument("--part", choices=["test", "val"], default="test",
                   help="online only: test = the held-out scene's whole recordings (as the env "
                        "replays them), val = the split's validation files")
    p.add_argument("--weights", type=Path, default=None,
                   help="our weights file (default predictor/weights/<split>.pt; a folder: "
                        "<folder>/<split>.pt)")
    p.add_argument("--cv-noise", type=float, default=0.3,
                   help="online only: constant-velocity velocity noise [m/s] (the env default)")
    p.add_argument("--noise-factor", type=float, default=1.0,
                   help="online only: multiply our input-noise factors (every observed-frame bin) "
                        "by this, e.g. to trace ours' spread/accuracy trade-off against --cv-noise")
    p.add_argument("--full-velocity-noise", "--full-drift", dest="full_velocity_noise", type=float,
                   nargs=2, default=None, metavar=("BASE", "PER_SPEED"),
                   help="online only: set our full-history agents' (bin 8) per-agent velocity "
                        "noise to std = BASE [m/s] + PER_SPEED x speed, to trace its "
                        "AMD/accuracy trade-off (--full-drift: the same flag)")
    p.add_argument("--full-noise", type=float, default=None, metavar="FACTOR",
                   help="online only: our full-history agents' (bin 8) input-noise factor "
                        "(0: the deterministic model path)")
    p.add_argument("--models", default=None,
                   help="comma list of ours, official (table1 default ours,official) and cv "
                        "(online default ours,official,cv); plug-in forecaster names too")
    p.add_argument("--forecaster", action="append", default=None, metavar="NAME",
                   help="a forecaster to evaluate (repeatable): an installed plug-in's entry-point "
                        "name, an import path package.module:factory (either with its factory's "
                        "options in brackets, kalman[q=0.04,r=1e-4]), or a --models name; "
                        "evaluated after --models, or alone when --models is not given")
    p.add_argument("--bon-draws", type=int, default=1,
                   help="online only: average each point's best-of-N ADE/FDE over this many "
                        "independent draws and report each bin's standard error and ours - CV "
                        "with its z (default 1: one draw, the tables as published)")
    budget.add_arguments(p)
    p.add_argument("--scene-stride", type=int, default=1,
                   help="AMD/AMV/KDE on every n-th test scene only (default all)")
    p.add_argument("--max-dist-scenes", type=int, default=0,
                   help="AMD/AMV/KDE on at most about this many test scenes per split, evenly "
                        "spaced (0 = all); ADE/FDE always use every scene")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/eval"))
    p.add_argument("--no-cache", action="store_true",
                   help="recompute results cached in <out>/cache (keyed by weights + settings)")
    a = p.parse_args(argv)
    if not a.noise_factor > 0:
        raise SystemExit(f"--noise-factor must be > 0, got {a.noise_factor}")
    if a.noise_factor != 1.0 and a.protocol != "online":
        raise SystemExit("--noise-factor applies to --protocol online only")
    if a.full_velocity_noise is not None and (a.protocol != "online" or min(a.full_velocity_noise) < 0):
        raise SystemExit("--full-velocity-noise: two scales >= 0, --protocol online only; got "
                         f"{a.full_velocity_noise}")
    if a.full_noise is not None and (a.protocol != "online" or a.full_noise < 0):
        raise SystemExit(f"--full-noise: a factor >= 0, --protocol online only; got {a.full_noise}")
    if a.bon_draws < 1 or (a.bon_draws > 1 and a.protocol != "online"):
        raise SystemExit(f"--bon-draws: an integer >= 1, > 1 with --protocol online only; got {a.bon_draws}")
    if a.forecaster:
        a.models = ",".join([*([a.models] if a.models else []), *a.forecaster])
    torch.set_num_threads(a.threads)
    splits = list(SPLITS) if a.split == "all" else a.split.split(",")
    if SDD_SPLIT in splits:
        if splits != [SDD_SPLIT] or a.protocol != "table1":
            raise SystemExit(f"--split {SDD_SPLIT}: on its own and with --protocol table1 only "
                             f"(SDD is no env scene); got --split {a.split} --protocol {a.protocol}")
    else:
        for s in splits:
            if s not in SPLITS:
                raise SystemExit(f"unknown split {s!r}; expected one of {SPLITS}, all or "
                                 f"{SDD_SPLIT}")
    if a.protocol == "online":
        from predictor.evaluation.online_report import run_online

        run_online(a, splits)
        return
    from predictor.evaluation.table1 import run_table1

    run_table1(a, splits)


if __name__ == "__main__":
    main()
