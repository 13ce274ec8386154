"""Dataset files that do not have to fit in memory (docs/training-at-scale.md).

MappedSceneDataset reads a build_dataset file (layout: data/include/equidiff/data/dataset_io.h)
through numpy.memmap on the safetensors byte offsets, so a process holds only the pages its
batches touch plus the neighbour index (8 bytes per sample). Its batch() returns exactly the
tensors SceneDataset.batch() returns (same values, dtypes and neighbour padding), so training on
it is bit-for-bit the same.

PooledScenes makes several such files (shards of one data set) one index space, so uniform draws
shuffle across files. StepBatches is a map-style torch Dataset whose item s is training step s's
global batch, drawn from a generator seeded by (seed, s): DataLoader workers can prefetch steps in
any order, every DDP rank sees the same batch, and resume needs no sampler state.
"""
import json
import struct

import numpy as np
import torch

TENSORS = ("target", "future", "vehicle", "frame", "nbr_start", "nbr_pos", "nbr_len")


def read_safetensors_header(path):
    """-> (name -> (shape, absolute byte offset), metadata). Only the header is read."""
    with open(path, "rb") as f:
        raw = f.read(8)
        if len(raw) != 8:
            raise ValueError(f"{path}: too short for a safetensors file")
        (n,) = struct.unpack("<Q", raw)
        header = json.loads(f.read(n))
    metadata = header.pop("__metadata__", {})
    layout = {}
    for name, info in header.items():
        if info["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name}: dtype {info['dtype']} is not F32")
        begin, end = info["data_offsets"]
        shape = tuple(info["shape"])
        if end - begin != 4 * int(np.prod(shape, dtype=np.int64)):
            raise ValueError(f"{path}: tensor {name}: {end - begin} bytes do not match shape {shape}")
        layout[name] = (shape, 8 + n + begin)
    return layout, metadata


def _map(path, shape, offset):
    if int(np.prod(shape, dtype=np.int64)) == 0:     # numpy cannot map an empty range
        return np.zeros(shape, dtype="<f4")
    # Copy-on-write: writable views for torch.from_numpy, nothing is ever written to the file.
    return np.memmap(path, dtype="<f4", mode="c", offset=offset, shape=shape)


class MappedSceneDataset:
    def __init__(self, path, max_neighbours=32):
        layout, meta = read_safetensors_header(path)
        if meta.get("format") != "equidiff-dataset":
            raise ValueError(f"{path}: not an equidiff dataset file")
        missing = [t for t in TENSORS if t not in layout]
        if missing:
            raise ValueError(f"{path}: lacks tensors {missing}")
        self.path, self.meta, self.max_neighbours = path, meta, max_neighbours
        arrays = {name: _map(path, *layout[name]) for name in TENSORS}
        self._target, self._future = arrays["target"], arrays["future"]
        self._nbr_pos, self._nbr_len = arrays["nbr_pos"], arrays["nbr_len"]
        self._vehicle, self._frame = arrays["vehicle"], arrays["frame"]
        # The only per-sample data held in memory: where each sample's neighbours start.
        self.nbr_start = np.asarray(arrays["nbr_start"], dtype=np.int64)
        counts = self.nbr_start[1:] - self.nbr_start[:-1]
        if len(counts) and counts.max() > max_neighbours:
            raise ValueError(f"{path}: a sample has {int(counts.max())} neighbours > {max_neighbours}")
        if len(self.nbr_start) != len(self._target) + 1 or self.nbr_start[-1] != len(self._nbr_pos):
            raise ValueError(f"{path}: nbr_start does not match target and nbr_pos")

    def __len__(self):
        return self._target.shape[0]

    # Whole-column views, as SceneDataset's attributes (read from the file when touched).
    @property
    def target(self):
        return torch.from_numpy(self._target)

    @property
    def future(self):
        return torch.from_numpy(self._future)

    @property
    def vehicle(self):
        return torch.from_numpy(np.asarray(self._vehicle)).long()

    @property
    def frame(self):
        return torch.from_numpy(np.asarray(self._frame)).long()

    def neighbour_counts(self, idx):
        idx = np.asarray(idx, dtype=np.int64)
        return self.nbr_start[idx + 1] - self.nbr_start[idx]

    def batch(self, idx):
        """Same tensors as SceneDataset.batch(idx): neighbours in the first slots, the batch cut
        to its largest neighbour count (at least one slot)."""
        return self.batch_padded(idx, None)

    def batch_padded(self, idx, slots):
        """batch(idx) with `slots` neighbour slots (None: the batch's largest count)."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        counts = self.neighbour_counts(idx)
        n = max(1, int(counts.max())) if len(idx) else 1
        n = n if slots is None else slots
        h = self._target.shape[1]
        nbr_pos = np.zeros((len(idx), n, h, 2), dtype=np.float32)
        nbr_len = np.zeros((len(idx), n), dtype=np.int64)
        total = int(counts.sum())
        if total:
            owner = np.repeat(np.arange(len(idx)), counts)
            slot = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
            rows = self.nbr_start[idx][owner] + slot
            nbr_pos[owner, slot] = self._nbr_pos[rows]
            nbr_len[owner, slot] = self._nbr_len[rows].astype(np.int64)
        return (torch.from_numpy(np.ascontiguousarray(self._target[idx])), torch.from_numpy(nbr_pos),
                torch.from_numpy(nbr_len), torch.from_numpy(np.ascontiguousarray(self._future[idx])))


class PooledScenes:
    """Several dataset files as one index space: index i is sample i - offset[f] of file f."""

    def __init__(self, parts):
        if not parts:
            raise ValueError("an empty pool of dataset files")
        self.parts = parts
        self.offsets = np.cumsum([0] + [len(p) for p in parts])
        self.path = "+".join(p.path for p in parts)

    def __len__(self):
        return int(self.offsets[-1])

    # Whole columns, concatenated (read once, e.g. for residual_rms at the start of a run).
    @property
    def target(self):
        return torch.cat([p.target for p in self.parts])

    @property
    def future(self):
        return torch.cat([p.future for p in self.parts])

    def batch(self, idx):
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        which = np.searchsorted(self.offsets, idx, side="right") - 1
        counts = np.zeros(len(idx), dtype=np.int64)
        for f in np.unique(which):
            counts[which == f] = self.parts[f].neighbour_counts(idx[which == f] - self.offsets[f])
        slots = max(1, int(counts.max())) if len(idx) else 1
        out = [None] * 4
        for f in np.unique(which):
            rows = np.nonzero(which == f)[0]
            part = self.parts[f].batch_padded(idx[rows] - self.offsets[f], slots)
            for j, t in enumerate(part):
                if out[j] is None:
                    out[j] = t.new_zeros((len(idx),) + tuple(t.shape[1:]))
                out[j][torch.from_numpy(rows)] = t
        return tuple(out)


def open_training_set(entry, max_neighbours=32):
    """A config "train" entry: one file, or a list of files pooled into one set."""
    if isinstance(entry, (list, tuple)):
        return PooledScenes([MappedSceneDataset(p, max_neighbours) for p in entry])
    return MappedSceneDataset(entry, max_neighbours)


def step_generator(seed, step):
    # A distinct, reproducible stream per step (the constant only spreads the seeds apart).
    return torch.Generator().manual_seed((seed * 1_000_003 + step) % (2 ** 63))


class StepBatches(torch.utils.data.Dataset):
    """Item s: (set index, global batch of step s) for DataLoader workers."""

    def __init__(self, sets, mix, batch, seed):
        self.sets, self.mix, self.batch, self.seed = sets, mix, batch, seed

    def __len__(self):
        return 2 ** 62   # indexed by step; the sampler says which steps

    def __getitem__(self, step):
        gen = step_generator(self.seed, step)
        which = torch.multinomial(self.mix, 1, generator=gen).item()
        idx = torch.randint(0, len(self.sets[which]), (self.batch,), generator=gen)
        return which, self.sets[which].batch(idx)


def step_loader(sets, mix, batch, seed, first_step, last_step, workers, pin_memory=False):
    """Batches of steps first_step .. last_step - 1, in order, prefetched by `workers` processes."""
    return torch.utils.data.DataLoader(
        StepBatches(sets, mix, batch, seed), sampler=range(first_step, last_step), batch_size=None,
        num_workers=workers, pin_memory=pin_memory, prefetch_factor=4 if workers else 2,
        persistent_workers=False)
