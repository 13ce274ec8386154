"""Memory of a dataset file in a training process: bytes per sample on disk, and the process's
anonymous (private) and file-backed resident memory after opening it and drawing batches, for the
in-memory reader (SceneDataset: padded to 32 neighbour slots) and the memory-mapped one
(MappedSceneDataset). Each measurement runs in a fresh process. Markdown on stdout.
usage: dataset_memory.py [--batches 200] [--batch 256] FILE.safetensors ..."""
import argparse
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

MEASURE = r"""
import json, sys, torch
sys.path.insert(0, sys.argv[1])
from equidiff.dataset import SceneDataset
from equidiff.streaming import MappedSceneDataset

def rss():
    kb = {}
    for line in open("/proc/self/status"):
        if line.startswith(("RssAnon:", "RssFile:")):
            kb[line.split(":")[0]] = int(line.split()[1])
    return kb

before = rss()
ds = (SceneDataset if sys.argv[3] == "memory" else MappedSceneDataset)(sys.argv[2])
opened = rss()
gen = torch.Generator().manual_seed(0)
for _ in range(int(sys.argv[4])):
    ds.batch(torch.randint(0, len(ds), (int(sys.argv[5]),), generator=gen))
after = rss()
print(json.dumps({k: [opened[k] - before[k], after[k] - before[k]] for k in before}))
"""


def header_counts(path):
    from equidiff.streaming import read_safetensors_header
    layout, _ = read_safetensors_header(path)
    return layout["target"][0][0], layout["nbr_pos"][0][0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("files", nargs="+")
    ap.add_argument("--batches", type=int, default=200)
    ap.add_argument("--batch", type=int, default=256)
    a = ap.parse_args()
    training = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    print(f"| file | samples | neighbours per sample | bytes per sample on disk | reader | private MB after open | "
          f"private MB after {a.batches} batches of {a.batch} | file-backed MB after them |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for path in a.files:
        samples, neighbours = header_counts(path)
        per_sample = os.path.getsize(path) / samples
        for reader in ("memory", "mapped"):
            out = subprocess.run([sys.executable, "-c", MEASURE, training, path, reader, str(a.batches), str(a.batch)],
                                 capture_output=True, text=True, check=True).stdout
            kb = json.loads(out)
            print(f"| {os.path.basename(path)} | {samples:,} | {neighbours / samples:.2f} | {per_sample:.0f} | {reader} | "
                  f"{kb['RssAnon'][0] / 1024:.1f} | {kb['RssAnon'][1] / 1024:.1f} | {kb['RssFile'][1] / 1024:.1f} |")


if __name__ == "__main__":
    main()
