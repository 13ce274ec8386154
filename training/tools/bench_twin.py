"""PyTorch twin denoiser throughput on the same weights and batch shapes as the C++ benchmark, two
ways: the twin as written (model.denoise on per-row context, every row gathering its scene's 32
padded memory slots) and the grouped formulation of fast_denoiser.py (channels last, per-scene
context), eager and as a frozen TorchScript trace. The grouped outputs are checked against
model.denoise on the same inputs first.
usage: bench_twin.py WEIGHTS  (prints JSON lines; exits 1 if a check fails)"""
import copy
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from equidiff import weights  # noqa: E402
import fast_denoiser as fd  # noqa: E402

TOLERANCE = 1e-5   # float32, another GEMM order: ~1e-6 on these weights


def rate(fn, rows):
    """Same rule as bench/denoiser_bench.cc: one warm-up, >= 3 calls, then until 1 s or 150."""
    fn()
    calls, t0 = 0, time.perf_counter()
    while calls < 3 or (time.perf_counter() - t0 < 1.0 and calls < 150):
        fn()
        calls += 1
    return rows * calls / (time.perf_counter() - t0)


def case(model, grouped, n, rows):
    with torch.inference_mode():
        ctx, per, y, k = fd.bench_case(model, n, rows)
        row_ctx = model.select(ctx, torch.arange(rows) // per)
        inputs = (y, k) + fd.scene_inputs(model, ctx, n)
        ref = model.denoise(y, k, row_ctx)
    with torch.no_grad():   # a trace cannot record inference-mode tensors' ops
        traced = torch.jit.freeze(torch.jit.trace(grouped, inputs, check_trace=False))
    with torch.inference_mode():
        diff = max((f(*inputs) - ref).abs().max().item() for f in (grouped, traced))
        res = {"neighbours": n, "rows": rows, "grouped_max_abs_diff": diff,
               "twin_sample_steps_per_s": rate(lambda: model.denoise(y, k, row_ctx), rows),
               "twin_grouped_sample_steps_per_s": rate(lambda: grouped(*inputs), rows),
               "twin_grouped_jit_sample_steps_per_s": rate(lambda: traced(*inputs), rows)}
    return res


def gated_check(model):
    """The benchmark weights' block gates are zero (adaLN-Zero), so the loop above cannot see an
    error in the blocks: compare once more on a copy with random gates."""
    model = fd.randomise_gates(copy.deepcopy(model))
    with torch.inference_mode():
        ctx, per, y, k = fd.bench_case(model, 8, 20)
        k = torch.arange(20) * 10   # every row at another step
        ref = model.denoise(y, k, model.select(ctx, torch.arange(20) // per))
        diff = (fd.GroupedDenoiser(model)(y, k, *fd.scene_inputs(model, ctx, 8)) - ref).abs().max().item()
    print(json.dumps({"check": "random gates, 8 neighbours, 20 rows", "grouped_max_abs_diff": diff}), flush=True)
    return diff


def main(path):
    torch.set_num_threads(os.cpu_count())
    model, _ = weights.load(path)
    model.eval()
    grouped = fd.GroupedDenoiser(model).eval()
    ok = gated_check(model) <= TOLERANCE
    for n in (8, 32):
        for rows in (1, 20, 320, 1280):
            res = case(model, grouped, n, rows)
            ok &= res["grouped_max_abs_diff"] <= TOLERANCE
            print(json.dumps(res), flush=True)
    if not ok:
        print(f"FAIL: the grouped twin differs from model.denoise by more than {TOLERANCE}", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
