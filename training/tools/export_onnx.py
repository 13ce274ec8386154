"""Exports the twin's denoiser (fast_denoiser.GroupedDenoiser, the same function as
EquiDiff.denoise) to ONNX for every shape of the denoiser benchmark, with a reference dump of the
benchmark's inputs and the twin's output so that bench/onnx_bench.mjs can check ONNX Runtime.

usage: export_onnx.py WEIGHTS OUTDIR [--rows 1,20,320,1280] [--neighbours 8,32]
Writes OUTDIR/denoiser_n{N}_r{ROWS}.onnx, .json (names, dtypes, shapes, byte offsets) and .bin
(the inputs, then model.denoise's output), and check_gates.onnx/.json/.bin: 20 rows, 8
neighbours, random block gates (the benchmark weights' gates are zero, which hides the blocks).
Shapes are fixed per file: ONNX Runtime plans fixed shapes best, and the benchmark has 8."""
import argparse
import json
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from equidiff import weights  # noqa: E402
import fast_denoiser as fd  # noqa: E402

# ONNX Runtime against the twin: float32 GEMMs in another summation order, ~1e-6 in practice.
TOLERANCE = 1e-3
OPSET = 17   # LayerNormalization is an ONNX op from 17 on; torch 1.13 exports up to 17


def dump(path, named, tolerance):
    """Raw little-endian tensors back to back in path.bin, their layout in path.json."""
    entries, offset = [], 0
    with open(path + ".bin", "wb") as f:
        for name, t in named:
            data = t.detach().contiguous().numpy().tobytes()
            entries.append({"name": name, "dtype": str(t.dtype).replace("torch.", ""),
                            "shape": list(t.shape), "offset": offset, "bytes": len(data)})
            f.write(data)
            offset += len(data)
    with open(path + ".json", "w") as f:
        json.dump({"inputs": entries[:-1], "output": entries[-1], "tolerance": tolerance}, f, indent=1)


def export_case(model, n, rows, stem):
    fast = fd.GroupedDenoiser(model).eval()
    with torch.inference_mode():
        ctx, per, y, k = fd.bench_case(model, n, rows)
        ref = model.denoise(y, k, model.select(ctx, torch.arange(rows) // per))
        inputs = (y, k) + fd.scene_inputs(model, ctx, n)
        diff = (fast(*inputs) - ref).abs().max().item()
    with torch.no_grad():
        torch.onnx.export(fast, inputs, stem + ".onnx", input_names=fd.INPUT_NAMES, output_names=["eps"],
                          opset_version=OPSET)
    dump(stem, list(zip(fd.INPUT_NAMES, inputs)) + [("eps", ref)], TOLERANCE)
    print(json.dumps({"onnx": stem + ".onnx", "neighbours": n, "rows": rows, "fast_vs_twin_max_abs_diff": diff}),
          file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("weights")
    ap.add_argument("outdir")
    ap.add_argument("--rows", default="1,20,320,1280")
    ap.add_argument("--neighbours", default="8,32")
    a = ap.parse_args()
    os.makedirs(a.outdir, exist_ok=True)
    model, _ = weights.load(a.weights)
    model.eval()
    for n in map(int, a.neighbours.split(",")):
        for rows in map(int, a.rows.split(",")):
            export_case(model, n, rows, os.path.join(a.outdir, f"denoiser_n{n}_r{rows}"))
    export_case(fd.randomise_gates(model), 8, 20, os.path.join(a.outdir, "check_gates"))


if __name__ == "__main__":
    main()
