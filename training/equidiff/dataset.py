"""Dataset files written by the C++ build_dataset tool (layout in data/include/equidiff/data/
dataset_io.h), loaded into padded tensors for training and evaluation."""
import torch

from . import safetensors_io


class SceneDataset:
    def __init__(self, path, max_neighbours=32):
        t, meta = safetensors_io.load(path)
        if meta.get("format") != "equidiff-dataset":
            raise ValueError(f"{path}: not an equidiff dataset file")
        self.meta = meta
        self.target = t["target"]
        self.future = t["future"]
        self.vehicle = t["vehicle"].long()
        self.frame = t["frame"].long()
        start = t["nbr_start"].long()
        s, h = self.target.shape[0], self.target.shape[1]
        counts = start[1:] - start[:-1]
        if len(counts) and counts.max() > max_neighbours:
            raise ValueError(f"{path}: a sample has {int(counts.max())} neighbours > {max_neighbours}")
        self.nbr_pos = torch.zeros(s, max_neighbours, h, 2)
        self.nbr_len = torch.zeros(s, max_neighbours, dtype=torch.long)
        row = torch.repeat_interleave(torch.arange(s), counts)
        slot = torch.arange(len(row)) - start[:-1][row]
        self.nbr_pos[row, slot] = t["nbr_pos"]
        self.nbr_len[row, slot] = t["nbr_len"].long()

    def __len__(self):
        return self.target.shape[0]

    def batch(self, idx):
        """Neighbours fill the first slots, so the batch is cut to its largest neighbour count:
        padding slots would only be masked out again."""
        nbr_len = self.nbr_len[idx]
        n = max(1, int((nbr_len > 0).sum(1).max())) if len(idx) else 1
        return self.target[idx], self.nbr_pos[idx, :n], nbr_len[:, :n], self.future[idx]


def residual_rms(ds):
    """RMS of (future offset - last history offset): the scale of the CV-residual target."""
    prev = torch.cat([ds.target[:, -1:], ds.future[:, :-1]], 1)
    res = (ds.future - prev) - (ds.target[:, -1:] - ds.target[:, -2:-1])
    return float(res.pow(2).mean().sqrt())
