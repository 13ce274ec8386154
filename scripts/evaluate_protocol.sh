#!/usr/bin/env bash
# Evaluates one weights file with the C++ evaluator on the protocol's real datasets (docs/evaluation.md):
# US-101 and I-80, the given parts (val, test), 1000 scenes evenly spread, 20 samples, 95 % intervals from
# resampling vehicles. Writes PREFIX_<set>-<part>[_<sampler>].json; an existing result is kept.
# usage: scripts/evaluate_protocol.sh WEIGHTS PREFIX SAMPLER PART...   SAMPLER: ddpm | ddim20 | ddim10 ...
# Environment: ROTATE=1 turns every scene (and its noise) by a random angle; SCENES (1000), THREADS (1).
set -euo pipefail
cd "$(dirname "$0")/.."
weights=$1 prefix=$2 sampler=$3; shift 3
mkdir -p "$(dirname "$prefix")"
case $sampler in
  ddpm) flags=(--sampler ddpm) ;;
  ddim*) flags=(--sampler ddim --ddim_steps "${sampler#ddim}") ;;
  *) echo "sampler must be ddpm or ddimN, got $sampler" >&2; exit 2 ;;
esac
[ "${ROTATE:-0}" = 1 ] && flags+=(--rotate)
for part in "$@"; do
  for set in us101t i80t; do
    out=${prefix}_${set}-${part}_${sampler}.json
    [ -f "$out" ] && continue
    ./build/eval/equidiff_eval --weights "$weights" --data "build/datasets/$set-$part.safetensors" \
      --max_scenes "${SCENES:-1000}" --samples 20 "${flags[@]}" --threads "${THREADS:-1}" \
      --name "$(basename "$prefix") $set-$part" --json "$out.tmp" > "$out.md"
    mv "$out.tmp" "$out"
    echo "$out: $(grep -o 'interval.*' "$out.md" | head -1)"
  done
done
