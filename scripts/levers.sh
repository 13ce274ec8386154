#!/usr/bin/env bash
# The lever table of docs/evaluation.md: trains each lever config of training/configs/protocol/ (C=64, same seed,
# steps and validation) and evaluates its validation-selected weights (best.safetensors) on the validation and test
# parts of both real files. Resumable: a finished run or evaluation is skipped.
# usage: scripts/levers.sh [LEVER_NAME...]     (default: every lever*.json, in order)
set -euo pipefail
cd "$(dirname "$0")/.."
py=/usr/bin/python3
trainer=${TRAINER:-training/train.py}   # TRAINER: another copy of the trainer (e.g. a frozen snapshot)
bash scripts/protocol_datasets.sh
names=("$@")
[ ${#names[@]} -gt 0 ] || names=($(ls training/configs/protocol/ | sed -n 's/^\(lever[0-9]*_.*\)\.json$/\1/p' | sort -V))
for name in "${names[@]}"; do
  run=build/runs/$name
  if ! grep -q "done" "$run/train.log" 2>/dev/null; then
    $py "$trainer" --config "training/configs/protocol/$name.json" --out "$run" > "$run.out" 2>&1
  fi
  bash scripts/evaluate_protocol.sh "$run/best.safetensors" "docs/results/protocol/$name" ddim20 val test
done
