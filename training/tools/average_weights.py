"""Averages the tensors of several weights files of one architecture (checkpoint averaging, a
"model soup" of consecutive fine-tuning runs): a lever for generalisation that costs no training.
The metadata is the last file's, with the sources and their step counts recorded.
usage: average_weights.py OUT.safetensors IN.safetensors IN.safetensors [...]"""
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import safetensors_io  # noqa: E402


def average(paths):
    """-> (name -> mean tensor, metadata). Refuses files whose configs or tensor shapes differ."""
    loaded = [safetensors_io.load(p) for p in paths]
    first_tensors, first_meta = loaded[0]
    for path, (tensors, meta) in zip(paths[1:], loaded[1:]):
        if meta.get("config") != first_meta.get("config"):
            raise ValueError(f"{path}: model config differs from {paths[0]}'s")
        if {k: tuple(v.shape) for k, v in tensors.items()} != {k: tuple(v.shape) for k, v in first_tensors.items()}:
            raise ValueError(f"{path}: tensor names or shapes differ from {paths[0]}'s")
    mean = {name: sum(t[name] for t, _ in loaded) / len(loaded) for name in first_tensors}
    meta = dict(loaded[-1][1])
    meta["averaged_from"] = json.dumps([{"file": os.path.basename(p), "training_steps": m.get("training_steps")}
                                        for p, (_, m) in zip(paths, loaded)])
    return mean, meta


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    out, paths = argv[0], argv[1:]
    tensors, meta = average(paths)
    safetensors_io.save(out, tensors, meta)
    print(f"{out}: mean of {len(paths)} files, {len(tensors)} tensors")


if __name__ == "__main__":
    main(sys.argv[1:])
