"""Regenerates the parity fixture into FRESH_DIR and checks it equals the committed one
(numbers within 1e-3 relative: a code change moves them by far more, while
float32 BLAS kernels chosen per CPU move the 200-step samples by up to ~6e-5; same tensors), so that a change to the twin that moves its
outputs cannot pass with a stale fixture. usage: check_parity_fixture.py COMMITTED_DIR FRESH_DIR
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import safetensors_io                      # noqa: E402
from tools import make_parity_fixture                    # noqa: E402


def numbers(x, path="$"):
    if isinstance(x, dict):
        for k in sorted(x):
            yield from numbers(x[k], f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from numbers(v, f"{path}[{i}]")
    else:
        yield path, x


def main(committed, fresh):
    make_parity_fixture.main(fresh)
    with open(os.path.join(committed, "parity_fixture.json")) as f:
        old = dict(numbers(json.load(f)))
    with open(os.path.join(fresh, "parity_fixture.json")) as f:
        new = dict(numbers(json.load(f)))
    if old.keys() != new.keys():
        sys.exit(f"fixture layout changed: {sorted(old.keys() ^ new.keys())[:5]}")
    worst = 0.0
    for k, a in old.items():
        b = new[k]
        if isinstance(a, str) or isinstance(b, str):
            if a != b:
                sys.exit(f"{k}: {a!r} != {b!r}")
            continue
        err = abs(a - b) / max(1.0, abs(a))
        worst = max(worst, err)
        if err > 1e-3:
            sys.exit(f"stale fixture: {k} committed {a} regenerated {b}; rerun make_parity_fixture.py")
    wa, _ = safetensors_io.load(os.path.join(committed, "parity_weights.safetensors"))
    wb, _ = safetensors_io.load(os.path.join(fresh, "parity_weights.safetensors"))
    if wa.keys() != wb.keys() or any(not np.allclose(wa[k], wb[k], rtol=1e-6, atol=0) for k in wa):
        sys.exit("stale fixture weights; rerun make_parity_fixture.py")
    print(f"fixture is current: {len(old)} numbers, worst relative difference {worst:.2e}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
