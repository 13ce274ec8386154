"""Writes a randomly initialised EquiDiff weights file (for benchmarks).
usage: make_random_weights.py OUT [channels] [blocks]"""
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import weights  # noqa: E402
from equidiff.config import ModelConfig  # noqa: E402
from equidiff.model import EquiDiff  # noqa: E402

if __name__ == "__main__":
    torch.manual_seed(0)
    c = int(sys.argv[2]) if len(sys.argv) > 2 else 128
    blocks = int(sys.argv[3]) if len(sys.argv) > 3 else 4
    model = EquiDiff(ModelConfig(channels=c, hidden_dim=c, blocks=blocks))
    weights.export(model, sys.argv[1], {"training_data": "none: random initialisation for benchmarks"})
