"""Export / import of EquiDiff weights in the safetensors layout of MODEL.md §8."""
from . import safetensors_io
from .config import FORMAT_VERSION, ModelConfig
from .model import EquiDiff


def export(model, path, extra_metadata=None):
    meta = {"format": "equidiff", "format_version": FORMAT_VERSION,
            "config": model.cfg.to_json()}
    meta.update(extra_metadata or {})
    safetensors_io.save(path, model.state_dict(), meta)


def load(path):
    tensors, meta = safetensors_io.load(path)
    model = EquiDiff(ModelConfig.from_json(meta["config"]))
    model.load_state_dict(tensors, strict=True)
    model.eval()
    return model, meta
