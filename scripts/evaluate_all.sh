#!/usr/bin/env bash
# Evaluates detectors and the two parameter-free floors on the same untouched data (MODEL_CARD.md's table):
#   workspace test: data/synth_ws/test (oblique to top-down views, 0-8 objects, objects never trained on; stereo
#                   depth, the deployed sensor)
#   top-down test:  data/synth/test (the older near-top-down views, perfect depth)
#   seen-object test (when present): data/synth_ws_seen/test, fresh scenes of the TRAINING objects (`gflab synth
#                   data/synth_ws_seen/test --n-scenes 400 --split train --seed 2`), stereo depth: tells an object gap
#                   from a scene gap
#   reporting workspace test (when present): data/synth_ws_report, the reporting half of the unseen objects
#                   (`gflab synth data/synth_ws_report --n-scenes 400 --split test-report --seed 1000`), stereo depth;
#                   evaluated once per adopted change, never used to choose
#   Jacquard samples (never trained or tuned on), perfect and stereo depth.
# CONTENDERS: checkpoints (files) and baseline names; results go to $OUTDIR/<name>/eval_*.json.
set -euo pipefail
cd "$(dirname "$0")/.."
G=.venv/bin/gflab
WS=${WS:-data/synth_ws/test}
TD=${TD:-data/synth/test}
SEEN=${SEEN:-data/synth_ws_seen/test}
REPORT=${REPORT:-data/synth_ws_report}
JAC=${JAC:-../shared/data/jacquard_samples}
OUTDIR=${OUTDIR:-runs/eval}
export GFLAB_NO_PROGRESS=1
for c in ${CONTENDERS:-center_guess geometric gflab/weights/graspformer_synth.pt}; do
  if [ -f "$c" ]; then sel=(--weights "$c"); name=$(echo "${c%.pt}" | tr '/' '_'); else sel=(--model "$c"); name=$c; fi
  d="$OUTDIR/$name"
  mkdir -p "$d"
  [ -d "$WS" ] && $G eval "${sel[@]}" --dataset synth --root "$WS" --split all --depth stereo --json "$d/eval_workspace.json"
  [ -d "$SEEN" ] && $G eval "${sel[@]}" --dataset synth --root "$SEEN" --split all --depth stereo --json "$d/eval_seen.json"
  [ -d "$REPORT" ] && $G eval "${sel[@]}" --dataset synth --root "$REPORT" --split all --depth stereo --json "$d/eval_report.json"
  [ -d "$TD" ] && $G eval "${sel[@]}" --dataset synth --root "$TD" --split all --json "$d/eval_topdown.json"
  if [ -d "$JAC" ]; then
    for depth in perfect stereo; do
      $G eval "${sel[@]}" --dataset jacquard --root "$JAC" --split all --depth $depth --json "$d/eval_jacquard_$depth.json"
    done
  fi
done
