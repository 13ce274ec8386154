#!/usr/bin/env bash
# Which sampler to ask for (docs/evaluation.md, "Choosing the sampler"): one weights file on the protocol's
# validation parts (US-101 and I-80, 1000 scenes, 20 samples) under DDIM with 5-100 steps and DDPM-200,
# the mean's accuracy beside its calibration (training/tools/sampler_table.py) -> docs/results/samplers.md.
# Validation only: the test parts are not read. About two minutes on two threads.
# usage: scripts/sampler_sweep.sh [weights]
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
samplers=(ddim5 ddim10 ddim20 ddim50 ddim100 ddpm)
prefix=build/samplers/$(basename "$weights" .safetensors)
rm -f "${prefix}"_*-val_*.json   # a sweep of new weights under an old name must not reuse old results
for s in "${samplers[@]}"; do
  THREADS=${THREADS:-$(nproc)} bash scripts/evaluate_protocol.sh "$weights" "$prefix" "$s" val > /dev/null
done
out=docs/results/samplers.md
{ echo "Command: \`bash scripts/sampler_sweep.sh\` ($(basename "$weights"), validation parts, 1000 scenes, 20 samples)."
  echo
  /usr/bin/python3 training/tools/sampler_table.py "$prefix" "${samplers[@]}"; } > "$out"
cat "$out"
