"""The GAT's edge geometry (docs/model.md#gat-edge-geometry, config gat_edges): invariant features, and weights
trained without it fine-tune into it from the same function."""
import math

import pytest
import torch

from equidiff import weights
from equidiff.config import ModelConfig
from equidiff.model import EquiDiff, edge_features
from tools.make_parity_fixture import fixture_config, make_scenes, pad, randomise


def rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return torch.tensor([[c, s], [-s, c]], dtype=torch.float64)


def scenes_padded(cfg, rot=None):
    scenes = make_scenes(torch.Generator().manual_seed(11))
    if rot is not None:
        scenes = [(t @ rot, [n @ rot for n in nb]) for t, nb in scenes]
    return pad(scenes, cfg.max_neighbours, cfg.history_len, torch.float64)


def test_edge_features_are_rotation_invariant_and_named_right():
    cfg = fixture_config()
    t, p, n = scenes_padded(cfg)
    now = t[:, -1:]
    e = edge_features(t - now, p - now[:, None], cfg)
    tr, pr, _ = scenes_padded(cfg, rotation(2.1))
    er = edge_features(tr - tr[:, -1:], pr - tr[:, None, -1:], cfg)
    real = n > 0
    assert (e[real] - er[real]).abs().max() < 1e-9
    # distance column is |r| / length_scale; longitudinal^2 + lateral^2 <= distance^2 (|u| < 1)
    r = (p[:, :, -1] - now)[real]
    assert torch.allclose(e[real][:, 0], r.norm(dim=-1) / cfg.length_scale)
    assert ((e[real][:, 1] ** 2 + e[real][:, 2] ** 2) <= e[real][:, 0] ** 2 + 1e-12).all()


def test_edges_change_the_context():
    cfg = fixture_config()
    model = EquiDiff(cfg).double()
    randomise(model, torch.Generator().manual_seed(2))
    t, p, n = scenes_padded(cfg)
    with torch.inference_mode():
        c = model.encode(t, p, n)["c"]
        model.encoder.gat_e.zero_()
        c0 = model.encode(t, p, n)["c"]
    with_nbrs = (n > 0).any(1)
    assert (c - c0)[with_nbrs].abs().max() > 1e-3
    assert (c - c0)[~with_nbrs].abs().max() == 0      # no neighbour: nothing to add


def test_paper_gat_weights_fine_tune_into_edges_from_the_same_function(tmp_path):
    cfg = ModelConfig(**{**fixture_config().__dict__, "gat_edges": 0})
    model = EquiDiff(cfg)
    randomise(model, torch.Generator().manual_seed(4))
    model.eval()
    path = str(tmp_path / "paper_gat.safetensors")
    weights.export(model, path)
    upgraded, _ = weights.load(path, {"gat_edges": 5})
    assert upgraded.cfg.gat_edges == 5 and upgraded.encoder.gat_e.abs().sum() == 0
    t, p, n = scenes_padded(cfg)
    with torch.inference_mode():
        assert torch.equal(model.encode(t.float(), p.float(), n)["c"], upgraded.encode(t.float(), p.float(), n)["c"])
    with pytest.raises(ValueError, match="only"):
        weights.load(path, {"channels": 64})
