"""Export / import of EquiDiff weights in the safetensors layout of docs/model.md#weights-file."""
import json

from . import safetensors_io
from .config import FORMAT_VERSION, ModelConfig
from .model import EquiDiff


def export(model, path, extra_metadata=None):
    meta = {"format": "equidiff", "format_version": FORMAT_VERSION,
            "config": model.cfg.to_json()}
    meta.update(extra_metadata or {})
    safetensors_io.save(path, model.state_dict(), meta)


# Parameters a config option adds that start at zero, so weights trained without the option are
# the same function with it (fine-tuning into the option).
ZERO_INITIALISED = {"gat_edges": ("encoder.gat_e",)}


def load(path, config_overrides=None):
    """config_overrides: fields to change, only those of ZERO_INITIALISED (fine-tuning)."""
    tensors, meta = safetensors_io.load(path)
    cfg = json.loads(meta["config"])
    extra = set()
    for key, value in (config_overrides or {}).items():
        if key not in ZERO_INITIALISED:
            raise ValueError(f"config override {key!r}: only {sorted(ZERO_INITIALISED)} can be added to trained weights")
        if not cfg.get(key):
            extra.update(ZERO_INITIALISED[key])
        cfg[key] = value
    model = EquiDiff(ModelConfig.from_json(json.dumps(cfg)))
    missing, unexpected = model.load_state_dict(tensors, strict=False)
    if unexpected or set(missing) != extra:
        raise ValueError(f"{path}: tensors do not match the config: missing {sorted(set(missing) - extra)}, "
                         f"unexpected {sorted(unexpected)}")
    model.eval()
    return model, meta
