"""Checkpoint averaging (tools/average_weights.py): the output is the element-wise mean of its inputs, records
where it came from, and refuses files of another architecture."""
import json

import pytest
import torch

from equidiff import safetensors_io
from tools.average_weights import average


def write(path, value, config="c128", shape=(2, 3), steps="100"):
    safetensors_io.save(str(path), {"w": torch.full(shape, value), "b": torch.arange(3.0) * value},
                        {"config": config, "training_steps": steps})
    return str(path)


def test_the_output_is_the_elementwise_mean(tmp_path):
    a = write(tmp_path / "a.safetensors", 1.0, steps="100")
    b = write(tmp_path / "b.safetensors", 4.0, steps="200")
    tensors, meta = average([a, b])
    assert torch.equal(tensors["w"], torch.full((2, 3), 2.5))
    assert torch.equal(tensors["b"], torch.tensor([0.0, 2.5, 5.0]))
    assert meta["training_steps"] == "200"  # the last file's metadata
    assert [s["file"] for s in json.loads(meta["averaged_from"])] == ["a.safetensors", "b.safetensors"]


def test_files_of_another_architecture_are_refused(tmp_path):
    a = write(tmp_path / "a.safetensors", 1.0)
    with pytest.raises(ValueError, match="model config differs"):
        average([a, write(tmp_path / "c.safetensors", 1.0, config="c64")])
    with pytest.raises(ValueError, match="tensor names or shapes differ"):
        average([a, write(tmp_path / "s.safetensors", 1.0, shape=(3, 2))])
