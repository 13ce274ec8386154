"""Memory-mapped dataset files give the same batches as the in-memory reader; pooled files are one
index space; DataLoader workers hand out the same per-step batches as the training process."""
import os

import numpy as np
import pytest
import torch

from conftest import REPO
from equidiff.dataset import SceneDataset, residual_rms
from equidiff.streaming import MappedSceneDataset, PooledScenes, StepBatches, step_loader


def assert_same_batch(a, b):
    for x, y in zip(a, b):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert torch.equal(x, y)


def test_mapped_batches_are_the_in_memory_batches(real_datasets):
    path = real_datasets["train"]
    ram, mapped = SceneDataset(path), MappedSceneDataset(path)
    assert len(ram) == len(mapped) > 40_000
    gen = torch.Generator().manual_seed(3)
    for size in (1, 7, 128, 500):
        for _ in range(10):
            idx = torch.randint(0, len(ram), (size,), generator=gen)
            assert_same_batch(ram.batch(idx), mapped.batch(idx))
    assert_same_batch(ram.batch(torch.tensor([], dtype=torch.long)), mapped.batch(torch.tensor([], dtype=torch.long)))
    assert torch.equal(ram.target, mapped.target) and torch.equal(ram.future, mapped.future)
    assert torch.equal(ram.vehicle, mapped.vehicle) and torch.equal(ram.frame, mapped.frame)
    assert residual_rms(ram) == residual_rms(mapped)


def test_mapped_dataset_holds_only_the_neighbour_index(real_datasets):
    mapped = MappedSceneDataset(real_datasets["train"])
    assert isinstance(mapped._target, np.memmap) and isinstance(mapped._nbr_pos, np.memmap)
    resident = mapped.nbr_start.nbytes
    assert resident == 8 * (len(mapped) + 1)
    assert resident < os.path.getsize(real_datasets["train"]) / 50


def test_a_weights_file_is_not_a_dataset():
    with pytest.raises(ValueError, match="not an equidiff dataset file"):
        MappedSceneDataset(os.path.join(REPO, "model", "weights", "equidiff-us101.safetensors"))


def test_pooled_files_are_one_shuffled_index_space(real_datasets):
    parts = [MappedSceneDataset(real_datasets[s]) for s in ("val", "test")]
    ram = [SceneDataset(real_datasets[s]) for s in ("val", "test")]
    pool = PooledScenes(parts)
    assert len(pool) == len(parts[0]) + len(parts[1])
    assert torch.equal(pool.target, torch.cat([r.target for r in ram]))
    assert torch.equal(pool.future, torch.cat([r.future for r in ram]))
    idx = torch.randint(0, len(pool), (300,), generator=torch.Generator().manual_seed(4))
    from_second = idx >= len(parts[0])
    assert 0 < int(from_second.sum()) < len(idx)          # one batch mixes both files
    target, nbr_pos, nbr_len, future = pool.batch(idx)
    slots = nbr_pos.shape[1]
    assert slots == max(int((ram[int(f)].nbr_len[int(i) - (len(parts[0]) if f else 0)] > 0).sum())
                        for i, f in zip(idx, from_second))
    for row, (i, f) in enumerate(zip(idx.tolist(), from_second.tolist())):
        src, j = ram[int(f)], i - (len(parts[0]) if f else 0)
        t, p, n, fu = src.batch(torch.tensor([j]))
        c = int((n[0] > 0).sum())
        assert torch.equal(target[row], t[0]) and torch.equal(future[row], fu[0])
        assert torch.equal(nbr_pos[row, :c], p[0, :c]) and torch.equal(nbr_len[row, :c], n[0, :c])
        assert not nbr_len[row, c:].any() and not nbr_pos[row, c:].any()


def test_loader_workers_give_the_per_step_batches_in_order(real_datasets):
    sets = [MappedSceneDataset(real_datasets["train"]), MappedSceneDataset(real_datasets["val"])]
    mix = torch.tensor([0.5, 0.5], dtype=torch.float64)
    direct = StepBatches(sets, mix, 32, seed=9)
    got = list(step_loader(sets, mix, 32, 9, first_step=5, last_step=11, workers=2))
    assert len(got) == 6
    assert {w for w, _ in got} == {0, 1}
    for step, (which, batch) in zip(range(5, 11), got):
        w, expected = direct[step]
        assert which == w
        assert_same_batch(batch, expected)
    # A step's batch depends on (seed, step) only: another seed draws another batch.
    assert not torch.equal(StepBatches(sets, mix, 32, seed=10)[5][1][0], direct[5][1][0])
