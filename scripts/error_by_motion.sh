#!/usr/bin/env bash
# Where the shipped model loses to a linear fit of the target's own history (docs/evaluation.md,
# "How predictable is the future"): per-scene errors of the time-split test parts (DDIM-20, 20
# samples, 1000 scenes), split by speed and by velocity change, against ridge and CV
# (training/tools/error_by_motion.py) -> docs/results/error_by_motion.md. About a minute.
# usage: scripts/error_by_motion.sh [weights]
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
out=docs/results/error_by_motion.md
mkdir -p build/error_by_motion
echo "Command: \`bash scripts/error_by_motion.sh\` (EquiDiff: $(basename "$weights"), DDIM-20, mean of 20)." > "$out"
for set in i80t us101t; do
  [ -f "build/datasets/$set-test.safetensors" ] || { echo "build/datasets/$set-*.safetensors missing: scripts/protocol_datasets.sh" >&2; exit 1; }
  ./build/eval/equidiff_eval --weights "$weights" --data "build/datasets/$set-test.safetensors" --max_scenes 1000 \
    --samples 20 --sampler ddim --ddim_steps 20 --threads "${THREADS:-$(nproc)}" \
    --scenes_json "build/error_by_motion/$set.json" > /dev/null
  { echo; /usr/bin/python3 training/tools/error_by_motion.py "$set" "build/error_by_motion/$set.json"; } >> "$out"
done
cat "$out"
