#!/usr/bin/env bash
# The GPU check of docs/training-at-scale.md: the full-NGSIM model (C = D = 128, four blocks, GAT
# edges, batch 256) trained for a few hundred steps on CUDA in fp32 and with bf16 autocast, same
# seed, so both runs see the same batches and noise: samples/s, the two loss curves side by side,
# and the EMA weights of each (for the C++ evaluator, run where it is built).
# usage: scripts/gpu_check.sh DATASET_DIR [OUT_DIR]
#   DATASET_DIR holds us101-train.safetensors and us101-val.safetensors (build_dataset on the real
#   subset); OUT_DIR (default $OUT, else build/gpu_check_out) receives logs, weights and gpu_check.md.
#   Overrides for a dry run elsewhere: DEVICE=cpu PRECISIONS=fp32 STEPS=4.
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:?usage: $0 DATASET_DIR [OUT_DIR]}"
out="${2:-${OUT:-build/gpu_check_out}}"
py="${PYTHON:-python3}"
device="${DEVICE:-cuda}" steps="${STEPS:-400}" precisions="${PRECISIONS:-fp32 bf16}"
mkdir -p "$out"
$py -c "import torch; print('torch', torch.__version__, 'CUDA', torch.version.cuda,
  torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'no CUDA device')" | tee "$out/gpu_check.md"
if [ "$device" = cuda ] && ! $py -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)"; then
  echo "no CUDA device: nothing to check" >&2; exit 1
fi
$py - "$data" "$steps" "$out/config.json" <<'EOF'
import json, os, sys
data, steps, path = sys.argv[1], int(sys.argv[2]), sys.argv[3]
conf = json.load(open("training/configs/full_ngsim_c128.json"))
conf["train"] = [os.path.join(data, "us101-train.safetensors")]
conf["val"] = os.path.join(data, "us101-val.safetensors")
conf.update(steps=steps, log_every=max(1, steps // 8), checkpoint_every=steps, val_samples=200)
json.dump(conf, open(path, "w"), indent=1)
EOF
for p in $precisions; do
  rm -rf "$out/$p"
  $py training/train.py --config "$out/config.json" --out "$out/$p" --device "$device" --precision "$p" > "$out/$p.out" 2>&1 \
    || { tail -30 "$out/$p.out" >&2; exit 1; }
done
$py - "$out" $precisions <<'EOF' | tee -a "$out/gpu_check.md"
import re, sys
out, precisions = sys.argv[1], sys.argv[2:]
curves = {}
for p in precisions:
    log = open(f"{out}/{p}/train.log").read()
    curves[p] = re.findall(r"step (\d+)/\d+ loss ([\d.]+) ([\d.]+) s/step .*\((\d+) samples/s\)", log)
    val = re.findall(r"val \S+ RMSE@1..5s \(.*?\) ([\d. ]+?)  / CV", log)
    device = re.search(r"device (\S+), ", log).group(1)
    rates = [int(r[3]) for r in curves[p][1:]] or [int(r[3]) for r in curves[p]]   # first interval has the warm-up
    print(f"\n{p} on {device}: {sum(rates) / len(rates):.0f} samples/s after the first interval; val RMSE@1..5s {val[-1] if val else '-'}")
print("\n| step | " + " | ".join(f"loss {p}" for p in precisions) + " |")
print("| --- | " + " | ".join("---" for _ in precisions) + " |")
for rows in zip(*(curves[p] for p in precisions)):
    print(f"| {rows[0][0]} | " + " | ".join(r[1] for r in rows) + " |")
EOF
for p in $precisions; do cp "$out/$p/ema.safetensors" "$out/ema_$p.safetensors"; done
