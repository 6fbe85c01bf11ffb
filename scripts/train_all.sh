#!/usr/bin/env bash
# Reproduces the shipped weights (see MODEL_CARD.md): synthetic data, then GraspFormer-S, GG-CNN and GR-ConvNet
# trained with the same budget (same batches x batch size), then evaluation of all three on the same untouched
# test data. Every step is resumable: re-run the script after an interruption and it continues.
#
#   DATA=data/synth RUNS=runs/ship EPOCHS=12 BPE=100 BS=16 MINUTES=60 scripts/train_all.sh
set -euo pipefail
cd "$(dirname "$0")/.."
G=.venv/bin/gflab
DATA=${DATA:-data/synth}
RUNS=${RUNS:-runs/ship}
N_TRAIN=${N_TRAIN:-2000}
N_TEST=${N_TEST:-300}
EPOCHS=${EPOCHS:-12}
BPE=${BPE:-100}
BS=${BS:-16}
MINUTES=${MINUTES:-0}
THREADS=${THREADS:-2}
MODELS=${MODELS:-"graspformer_s ggcnn grconvnet"}
JOBS=${JOBS:-1}

$G synth "$DATA/train" --n-scenes "$N_TRAIN" --split train --seed 1 --jobs "$JOBS" --views "${VIEWS:-2}" --max-open 0.085
$G synth "$DATA/test" --n-scenes "$N_TEST" --split test --seed 2 --jobs "$JOBS" --max-open 0.085
for m in $MODELS; do
  $G train --model "$m" --dataset synth --root "$DATA" --out "$RUNS/$m" --epochs "$EPOCHS" \
    --batches-per-epoch "$BPE" --batch-size "$BS" --lr-step $(( (EPOCHS + 3) / 4 )) --threads "$THREADS" \
    --max-minutes "$MINUTES" --resume
done
for m in $MODELS; do
  $G eval --weights "$RUNS/$m/best.pt" --dataset synth --root "$DATA" --split test --json "$RUNS/$m/eval_synth_test.json"
done
