"""The `training_data` record of exported weights: what each training stage ran on, as one JSON
object (docs/model.md#weights-file).

A fine-tune nests the record of the weights it started from as an object, never as a JSON string
inside a JSON string: a string re-encoded at every stage doubles its backslashes each time, and
fourteen stages grew the shipped record to 215 KB. `decoded` turns records written that way into
the same shape as new ones (their stages' file, hash and steps unknown: null), so old files can be
re-finalized and every record is walked the same way."""
import hashlib
import json
import os


def decoded(record):
    """A training_data record (object, or JSON text, possibly nested as text) -> nested objects, each
    earlier stage under initialised_from.training_data. Text that is not JSON is kept as it is."""
    if isinstance(record, str):
        try:
            record = json.loads(record)
        except ValueError:
            return record
    if isinstance(record, dict):
        record = dict(record)
        inner = record.get("initialised_from")
        if inner is not None and not (isinstance(inner, dict) and "training_data" in inner):
            inner = {"file": None, "sha256": None, "training_steps": None, "training_data": inner}   # old shape
        if inner is not None:
            inner = dict(inner, training_data=decoded(inner["training_data"]))
        record["initialised_from"] = inner
    return record


def file_sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def init_reference(path, meta):
    """Which weights a fine-tune started from: file name, content hash, their steps and record."""
    return {"file": os.path.basename(path), "sha256": file_sha256(path),
            "training_steps": meta.get("training_steps"),
            "training_data": decoded(meta.get("training_data"))}


def training_record(train_names, mix, samples, init_path=None, init_meta=None):
    """-> the training_data metadata string of an export."""
    init = init_reference(init_path, init_meta or {}) if init_path else None
    return json.dumps({"train": train_names, "mix": mix, "samples": samples, "initialised_from": init})
