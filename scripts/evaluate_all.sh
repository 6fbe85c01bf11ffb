#!/usr/bin/env bash
# Evaluates the three trained detectors on the same untouched data (MODEL_CARD.md's table):
#   synthetic object-wise test (data/synth/test: objects never in train), synthetic image-wise test (held-out
#   scenes of data/synth/train, never trained on), and the real Jacquard samples (never trained or tuned on).
set -euo pipefail
cd "$(dirname "$0")/.."
G=.venv/bin/gflab
DATA=${DATA:-data/synth}
RUNS=${RUNS:-runs/ship}
JAC=${JAC:-../shared/data/jacquard_samples}
for m in ${MODELS:-graspformer_s ggcnn grconvnet}; do
  w="$RUNS/$m/best.pt"
  $G eval --weights "$w" --dataset synth --root "$DATA" --split test --split-kind object --json "$RUNS/$m/eval_synth_object.json"
  $G eval --weights "$w" --dataset synth --root "$DATA" --split test --split-kind image --json "$RUNS/$m/eval_synth_image.json"
  if [ -d "$JAC" ]; then
    $G eval --weights "$w" --dataset jacquard --root "$JAC" --split all --json "$RUNS/$m/eval_jacquard_samples.json" \
      --save-overlays "$RUNS/$m/overlays_jacquard"
  fi
done
