"""PyTorch twin denoiser throughput on the same weights and batch shapes as the C++ benchmark.
usage: bench_twin.py WEIGHTS  (prints JSON lines)"""
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import weights  # noqa: E402


def main(path):
    torch.set_num_threads(os.cpu_count())
    model, _ = weights.load(path)
    cfg = model.cfg
    for n in (8, 32):
        for rows in (1, 20, 320, 1280):
            scenes = (rows + 19) // 20
            t = torch.arange(15, dtype=torch.float32)
            target = torch.stack([torch.zeros(15), -28 + 2 * t], -1).expand(scenes, 15, 2).contiguous()
            nbr = torch.randn(scenes, cfg.max_neighbours, 1, 2) * 10 + target[:, None]
            length = torch.zeros(scenes, cfg.max_neighbours, dtype=torch.long)
            length[:, :n] = 15
            with torch.inference_mode():
                ctx = model.select(model.encode(target, nbr.expand(-1, -1, 15, -1).contiguous(), length),
                                   torch.arange(rows) // 20)
                y = torch.randn(rows, cfg.future_len, 2)
                k = torch.full((rows,), 100)
                model.denoise(y, k, ctx)
                calls, t0 = 0, time.perf_counter()
                while calls < 3 or (time.perf_counter() - t0 < 1.0 and calls < 150):
                    model.denoise(y, k, ctx)
                    calls += 1
                sec = time.perf_counter() - t0
            print(json.dumps({"neighbours": n, "rows": rows, "twin_sample_steps_per_s": rows * calls / sec}),
                  flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
