"""Training augmentation (equidiff/augment.py): the mirror is a reflection of the whole scene (so a
mirrored scene is a real scene of mirrored traffic), and history noise touches only observations."""
import torch

from equidiff.augment import augment
from equidiff.config import ModelConfig
from equidiff.model import EquiDiff


def scene_batch(b=6, n=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    target = torch.cumsum(torch.randn(b, 15, 2, generator=g), 1)
    nbr = target[:, None] + 5 * torch.randn(b, n, 1, 2, generator=g) + 0.3 * torch.randn(b, n, 15, 2, generator=g)
    nbr_len = torch.tensor([[15, 7, 0]] * b)
    future = target[:, -1:] + torch.cumsum(torch.randn(b, 25, 2, generator=g), 1)
    return target, nbr, nbr_len, future


def test_no_augmentation_returns_the_batch_untouched():
    batch = scene_batch()
    assert augment(batch, torch.Generator().manual_seed(1)) is batch


def test_mirror_is_a_reflection_of_the_whole_scene():
    batch = scene_batch()
    out = augment(batch, torch.Generator().manual_seed(1), mirror_prob=1.0)
    for a, b in ((batch[0], out[0]), (batch[1], out[1]), (batch[3], out[3])):
        assert torch.equal(b[..., 0], -a[..., 0]) and torch.equal(b[..., 1], a[..., 1])
    assert torch.equal(out[2], batch[2])
    twice = augment(out, torch.Generator().manual_seed(1), mirror_prob=1.0)
    assert all(torch.equal(x, y) for x, y in zip(twice, batch))


def test_mirror_probability_flips_some_scenes_and_keeps_others():
    batch = scene_batch(b=400)
    out = augment(batch, torch.Generator().manual_seed(2), mirror_prob=0.5)
    flipped = (out[0][:, 0, 0] == -batch[0][:, 0, 0]) & (batch[0][:, 0, 0] != 0)
    assert 150 < int(flipped.sum()) < 250


def test_mirrored_scene_is_mirrored_traffic_for_the_model():
    # A reflection composed with a rotation is a reflection across any line: the mirrored scene seen
    # by the (rotation-equivariant) model is the same whichever axis is used, so its context, a
    # rotation invariant, is the context of the scene reflected across the target's heading.
    torch.manual_seed(0)
    cfg = ModelConfig(hidden_dim=16, channels=16, blocks=1, heads=2, gat_heads=2, gat_edges=5,
                      parameterisation="cv_residual").validate()
    model = EquiDiff(cfg).eval()
    target, nbr, nbr_len, future = scene_batch(b=2)
    x_mirror = augment((target, nbr, nbr_len, future), torch.Generator(), mirror_prob=1.0)
    y = torch.tensor([[1.0, 0.0], [0.0, -1.0]])                     # reflect y instead of x
    a = 0.7
    rot = torch.tensor([[torch.cos(torch.tensor(a)), torch.sin(torch.tensor(a))],
                        [-torch.sin(torch.tensor(a)), torch.cos(torch.tensor(a))]])
    m = y @ rot
    with torch.no_grad():
        c1 = model.encode(x_mirror[0], x_mirror[1], nbr_len)["c"]
        c2 = model.encode(target @ m, nbr @ m, nbr_len)["c"]
    assert torch.allclose(c1, c2, atol=1e-5)


def test_history_noise_touches_histories_only():
    batch = scene_batch()
    out = augment(batch, torch.Generator().manual_seed(3), history_noise_m=0.1)
    assert torch.equal(out[3], batch[3])
    d = (out[0] - batch[0]).flatten()
    assert 0.05 < float(d.std()) < 0.15
    assert not torch.equal(out[1], batch[1])
    assert torch.equal(batch[0], scene_batch()[0])                   # input not modified in place
