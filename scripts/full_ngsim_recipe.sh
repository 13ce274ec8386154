#!/usr/bin/env bash
# Full NGSIM from the official export, end to end (docs/training-at-scale.md):
#   1. split the data.transportation.gov CSV export (25 columns, every site) into its six US-101 and
#      I-80 periods (training/tools/split_ngsim_periods.py);
#   2. build_dataset on each period file: the vehicle-id split 70 / 10 / 20 % per period;
#   3. train (training/configs/full_ngsim_c128.json; torchrun with --nproc N > 1);
#   4. evaluate the validation-selected weights on each period's test split, pooled, next to the
#      paper's table;
#   5. finalize the weights (evaluation summary in the metadata, JSON card);
#   6. serve them (full run: the server in the foreground; --smoke: start it on a loopback port,
#      health check, one prediction, SIGTERM, exit status 0).
# Every stage skips work already done (re-run to resume training).
#
# usage: scripts/full_ngsim_recipe.sh [--smoke] [--nproc N] [--device auto|cpu|cuda] [--out DIR]
#                                     [--build DIR] [--address HOST:PORT] EXPORT.csv
#   --smoke: a tiny model and a few steps, for the end-to-end test on a small CSV.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
py=/usr/bin/python3
smoke=0 nproc=1 device=auto out=build/full_ngsim build=build address=0.0.0.0:50051 csv=""
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) smoke=1 ;;
    --nproc) nproc="$2"; shift ;;
    --device) device="$2"; shift ;;
    --out) out="$2"; shift ;;
    --build) build="$2"; shift ;;
    --address) address="$2"; shift ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    -*) echo "unknown option $1" >&2; exit 2 ;;
    *) csv="$1" ;;
  esac
  shift
done
[ -n "$csv" ] || { echo "usage: $0 [--smoke] [--nproc N] [--device D] [--out DIR] [--build DIR] EXPORT.csv" >&2; exit 2; }
[ -f "$csv" ] || { echo "$csv: no such file" >&2; exit 2; }
for tool in data/build_dataset eval/equidiff_eval server/equidiff_server client/equidiff_client; do
  [ -x "$build/$tool" ] || { echo "$build/$tool missing: build the project first (cmake --build $build)" >&2; exit 2; }
done
mkdir -p "$out"
stage() { echo "== $(date -u +%H:%M:%S) $*"; }

stage "1. periods"
expect=6; [ "$smoke" = 1 ] && expect=0
if [ ! -f "$out/periods/periods.json" ]; then
  $py "$repo/training/tools/split_ngsim_periods.py" "$csv" "$out/periods.tmp" --expect "$expect"
  rm -rf "$out/periods"; mv "$out/periods.tmp" "$out/periods"
fi

stage "2. datasets, one build per period (vehicle-id split 70 / 10 / 20 % per period)"
# One build_dataset per period: it holds a file's samples in memory until it writes them, so the
# peak is one period's, not all six; the trainer pools the six train files into one set.
for f in "$out"/periods/*.csv; do
  name=$(basename "$f" .csv)
  [ -f "$out/datasets/$name-manifest.json" ] || "$build/data/build_dataset" --out "$out/datasets" --name "$name" "$f"
done
stage "3. training ($nproc process(es), device $device)"
config="$out/train_config.json"
$py - "$repo/training/configs/full_ngsim_c128.json" "$out/datasets" "$smoke" "$config" <<'EOF'
import json, os, sys
template, data, smoke, path = sys.argv[1], sys.argv[2], sys.argv[3] == "1", sys.argv[4]
conf = json.load(open(template))
split = lambda part: sorted(os.path.abspath(os.path.join(data, f)) for f in os.listdir(data) if f.endswith(f"-{part}.safetensors"))
conf["train"] = [split("train")]   # one set pooled from every period's file: batches mix periods
conf["val"] = split("val")         # scored per period; the selection score is their mean
if smoke:   # the same code path with a tiny model and a few steps
    conf["model"].update(hidden_dim=16, channels=16, blocks=1, heads=2, gat_heads=2)
    conf.update(batch=16, steps=6, threads=1, loader_workers=1, log_every=2, checkpoint_every=3,
                val_samples=8, val_draws=2, val_ddim_steps=2)
json.dump(conf, open(path, "w"), indent=1)
EOF
run="$out/run"
if ! grep -q " done$" "$run/train.log" 2>/dev/null; then
  if [ "$nproc" -gt 1 ]; then
    # --redirects/--tee: torchrun 1.13's default "0" does not parse on Python 3.11 (IntFlag change).
    # A literal loopback address, not --standalone's "localhost", which a machine without
    # /etc/hosts (a fresh container) cannot resolve.
    port=$($py -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    $py -m torch.distributed.run --nnodes 1 --nproc_per_node "$nproc" --master_addr 127.0.0.1 --master_port "$port" \
      --redirects 1 --tee 1 \
      "$repo/training/train.py" --config "$config" --out "$run" --device "$device"
  else
    $py "$repo/training/train.py" --config "$config" --out "$run" --device "$device"
  fi
fi

stage "4. evaluation on each period's test split, pooled beside the paper's table"
mkdir -p "$out/eval"
if [ "$smoke" = 1 ]; then eval_args=(--max_scenes 20 --samples 5 --sampler ddim --ddim_steps 2 --bootstrap 50)
else eval_args=(--max_scenes 5000 --samples 20 --sampler ddim --ddim_steps 10); fi
for test in "$out"/datasets/*-test.safetensors; do
  name=$(basename "$test" -test.safetensors)
  [ -f "$out/eval/$name.json" ] && continue
  "$build/eval/equidiff_eval" --weights "$run/best.safetensors" --data "$test" "${eval_args[@]}" \
    --json "$out/eval/$name.json.tmp" > "$out/eval/$name.md"
  mv "$out/eval/$name.json.tmp" "$out/eval/$name.json"
done
$py "$repo/training/tools/paper_comparison.py" "$out"/eval/*.json | tee "$out/eval/paper_comparison.md"

stage "5. finalize"
weights="$out/equidiff-ngsim.safetensors"
$py "$repo/training/tools/finalize_weights.py" "$run/best.safetensors" "$out"/eval/*.json "$weights"

stage "6. serve"
if [ "$smoke" = 0 ]; then
  exec "$build/server/equidiff_server" --weights "$weights" --address "$address"
fi
# Smoke: the server on a free loopback port, a health check and one prediction, then SIGTERM.
"$build/server/equidiff_server" --weights "$weights" --address 127.0.0.1:0 --metrics_address "" \
  --log_level warn > "$out/server.out" &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
for _ in $(seq 100); do grep -q "^listening on port" "$out/server.out" && break; sleep 0.1; done
port=$(sed -n 's/^listening on port \([0-9]*\)$/\1/p' "$out/server.out")
[ -n "$port" ] || { echo "the server did not start" >&2; exit 1; }
"$build/client/equidiff_client" health --address "127.0.0.1:$port" | tee "$out/health.txt"
"$build/client/equidiff_client" predict --address "127.0.0.1:$port" --data "$test" \
  --index 0 --samples 5 --sampler ddim --ddim_steps 2 > "$out/predict.txt"
kill -TERM "$server"
wait "$server"
trap - EXIT
echo "server on 127.0.0.1:$port answered and exited 0 on SIGTERM"
