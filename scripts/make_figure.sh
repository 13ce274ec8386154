#!/usr/bin/env bash
# The generation-process figure (like the paper's Fig. 3): for four test scenes, the samples
# after 50, 100, 150 and 200 DDPM iterations (k = 149, 99, 49, done) against the ground truth.
# Starts a server on the shipped weights, streams with the client, writes docs/generation.svg and,
# with Debian's librsvg2-bin, docs/generation.png.
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
cmake --build build -j"$(nproc)" --target equidiff_server equidiff_client >/dev/null
port=50588
./build/server/equidiff_server --weights "$weights" --address 127.0.0.1:$port --metrics_address "" --log_level warn &
srv=$!
trap 'kill $srv 2>/dev/null || true' EXIT
for i in $(seq 1 100); do ./build/client/equidiff_client health --address 127.0.0.1:$port >/dev/null 2>&1 && break; sleep 0.1; done
mkdir -p docs build/figure
for i in 0 1 2; do
  ./build/client/equidiff_client stream --address 127.0.0.1:$port --scene examples/scenes/us101-test-$i.json \
    --every 50 --samples 20 --svg build/figure/scene$i.svg >/dev/null
done
./build/client/equidiff_client stream --address 127.0.0.1:$port --data build/datasets/us101-test.safetensors --index 9000 \
  --every 50 --samples 20 --svg build/figure/scene3.svg >/dev/null
# Four scenes side by side.
/usr/bin/python3 - <<'PY'
import re
parts = [open(f"build/figure/scene{i}.svg").read() for i in range(4)]
w = [float(re.search(r'width="([0-9.]+)"', p).group(1)) for p in parts]
h = [float(re.search(r'height="([0-9.]+)"', p).group(1)) for p in parts]
out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{sum(w) + 30:.0f}" height="{max(h):.0f}">',
       '<rect width="100%" height="100%" fill="white"/>']
x = 0
for p, wi in zip(parts, w):
    inner = p.split(">", 1)[1].rsplit("</svg>", 1)[0]
    out.append(f'<svg x="{x:.0f}" y="0" width="{wi:.0f}" height="{max(h):.0f}">{inner}</svg>')
    x += wi + 10
out.append("</svg>")
open("docs/generation.svg", "w").write("\n".join(out))
PY
if command -v rsvg-convert >/dev/null; then rsvg-convert docs/generation.svg -o docs/generation.png; fi
ls -la docs/generation.*
# The reliability plot of the reply's statistics per horizon (docs/calibration.md), from the
# results of scripts/calibration.sh (no server needed).
if ls docs/results/calibration/calibrated_*-test_*.json >/dev/null 2>&1; then
  /usr/bin/python3 scripts/plot_coverage.py docs/results/calibration docs/calibration-coverage.png
fi
