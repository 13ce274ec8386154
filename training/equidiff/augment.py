"""Training-time augmentation of scene batches (docs/training.md, "Levers for generalisation").

- Mirror: reflect the whole scene (history, neighbours, future) across a line through the target.
  EquiDiff is rotation- and translation-equivariant but not reflection-equivariant, and freeway
  traffic is close to mirror-symmetric, so a mirrored scene is a plausible new scene. Negating
  the world x coordinate is a reflection across a vertical line; composed with the rotation the
  model is equivariant to, that is the same as reflecting across the target's heading.
- History noise: add i.i.d. Gaussian position noise to every observed history point (target and
  neighbours, not the future): NGSIM positions carry tracking error of this order, and a model
  trained on clean-looking histories over-trusts the last displacement.
Padded neighbour slots and points are masked inside the model, so noise there changes nothing.
"""
import torch


def augment(batch, gen, mirror_prob=0.0, history_noise_m=0.0):
    target, nbr_pos, nbr_len, future = batch
    if mirror_prob <= 0 and history_noise_m <= 0:
        return batch
    target, nbr_pos, future = target.clone(), nbr_pos.clone(), future.clone()
    b = target.shape[0]
    if mirror_prob > 0:
        flip = torch.rand(b, generator=gen) < mirror_prob
        sign = torch.where(flip, -1.0, 1.0)
        target[..., 0] *= sign[:, None]
        nbr_pos[..., 0] *= sign[:, None, None]
        future[..., 0] *= sign[:, None]
    if history_noise_m > 0:
        target += history_noise_m * torch.randn(target.shape, generator=gen)
        nbr_pos += history_noise_m * torch.randn(nbr_pos.shape, generator=gen)
    return target, nbr_pos, nbr_len, future
