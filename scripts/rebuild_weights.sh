#!/usr/bin/env bash
# Rebuild predictor/weights/<split>.pt from the data, with the recipe its meta records:
#   bash scripts/rebuild_weights.sh eth      (eth, hotel, univ, zara1 or zara2)
# Run folders go to runs/weights/; the file is written last. Needs CROWDNAV_DATA_DIR and the
# venv of scripts/setup.sh. Training is deterministic for a seed on one machine; on another
# machine the weights (and so the choices made on them) may differ in the last digits.
set -euo pipefail
split="${1:?usage: bash scripts/rebuild_weights.sh <split>}"
cd "$(dirname "$0")/.."
. .venv/bin/activate
runs=runs/weights
common=(--split "$split" --zones reference --optimizer adam --lr 0.002 --rotate-all --no-progress)
# train on full histories (30 epochs), then the noise scale on the val windows
python -m predictor.train "${common[@]}" --epochs 30 --lr-drop-epoch 27 --run-dir "$runs/$split-full"
# fine-tune on histories cut to 1..7 frames, best epoch by the online val protocol, then the
# noise scale and the per-bin input-noise factors
python -m predictor.train "${common[@]}" --epochs 6 --lr-drop-epoch 5 --truncate 0.5 \
    --init "$runs/$split-full/calibrated.pt" --val-protocol online --calibrate-on windows \
    --observed-noise --run-dir "$runs/$split-fine-tune"
out="$runs/$split.pt"
cp "$runs/$split-fine-tune/calibrated.pt" "$out"
# the corrections chosen on the val points: recentring and velocity noise (bins 1..7), the
# speed range, the crowd speed, the short-history accuracy
python -m predictor.training.calibrate --split "$split" "$out"
# full histories (bin 8): Zara2 by its forecasts alone, the other splits also by the robot
if [ "$split" = zara2 ]; then
    python -m predictor.training.calibrate --split "$split" "$out" --steps full-history-spread
else
    python -m agents.tools.select_full_history --split "$split" --weights "$out" --write \
        --out "$runs/full_history"
fi
cp "$out" "predictor/weights/$split.pt"
echo "rebuilt predictor/weights/$split.pt"
