"""The training_data record (equidiff/provenance.py): each stage nests the one before as an object, so
the record grows by one stage's size per fine-tune, and records written by older trainers (nested as
re-encoded JSON text) decode to the same shape, walked the same way."""
import json
import os

import torch

from equidiff import provenance, safetensors_io

REPO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
SHIPPED = os.path.join(REPO, "model", "weights", "equidiff-us101.safetensors")


def export(path, init=None, steps="100"):
    meta = safetensors_io.load(init)[1] if init else None
    record = provenance.training_record(["a-train.safetensors"], [1.0], [10], init, meta)
    safetensors_io.save(str(path), {"w": torch.zeros(2)}, {"training_data": record, "training_steps": steps})
    return str(path)


def chain(record):
    """-> the records of every stage, newest first."""
    out = [record]
    while isinstance(out[-1].get("initialised_from"), dict):
        out.append(out[-1]["initialised_from"]["training_data"])
    return out


def test_twenty_fine_tunes_grow_the_record_linearly(tmp_path):
    path = export(tmp_path / "w0.safetensors")
    sizes = []
    for i in range(1, 21):
        path = export(tmp_path / f"w{i}.safetensors", init=path, steps=str(100 * (i + 1)))
        sizes.append(len(safetensors_io.load(path)[1]["training_data"]))
    per_stage = [b - a for a, b in zip(sizes, sizes[1:])]
    assert max(per_stage) - min(per_stage) <= 2, per_stage  # same cost per stage (digits aside)
    record = json.loads(safetensors_io.load(path)[1]["training_data"])
    stages = chain(record)
    assert len(stages) == 21 and stages[-1]["initialised_from"] is None
    assert record["initialised_from"]["file"] == "w19.safetensors"
    assert record["initialised_from"]["training_steps"] == "2000"
    assert record["initialised_from"]["sha256"] == provenance.file_sha256(str(tmp_path / "w19.safetensors"))


def test_records_nested_as_text_decode_to_objects():
    inner = json.dumps({"train": ["x"], "initialised_from": None})
    middle = json.dumps({"train": ["y"], "initialised_from": inner})
    outer = json.dumps({"train": ["z"], "initialised_from": middle})
    stages = chain(provenance.decoded(outer))
    assert [s["train"] for s in stages] == [["z"], ["y"], ["x"]]
    assert provenance.decoded(outer)["initialised_from"]["sha256"] is None   # unknown for old stages
    assert provenance.decoded("none: random weights") == "none: random weights"


def test_the_shipped_record_is_nested_objects_of_modest_size():
    record_text = safetensors_io.load(SHIPPED)[1]["training_data"]
    assert "\\\\" not in record_text, "an earlier stage is nested as re-encoded text"
    assert len(record_text) < 20_000, len(record_text)
    record = json.loads(record_text)
    assert record["train"] and len(chain(record)) >= 16   # one record per resumed stage of its lineage
