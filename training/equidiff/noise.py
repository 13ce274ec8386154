"""Counter-based Gaussian noise shared bit for bit with the C++ engine (model/src/noise.cc).

Sample i of a request with seed s draws from its own stream keyed by (s, i), and draw n of
that stream is a pure function of (s, i, n). So a sample's noise never depends on how it was
batched, and the PyTorch twin and the C++ engine see the same numbers.
Stream layout: sampler iteration j (j = 0 is the initial x_K) uses normals
[j * 50, j * 50 + 50) of the stream, produced as 25 Box-Muller pairs.
"""
import numpy as np

_MASK = np.uint64(0xFFFFFFFFFFFFFFFF)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _splitmix64(x):
    with np.errstate(over="ignore"):
        z = (x + _GOLDEN) & _MASK
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _MASK
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _MASK
        return z ^ (z >> np.uint64(31))


def stream_key(seed, sample_index):
    seed = np.asarray(seed, dtype=np.uint64)
    idx = np.asarray(sample_index, dtype=np.uint64)
    return _splitmix64(_splitmix64(seed) ^ idx)


def _uniform(key, counter):
    with np.errstate(over="ignore"):
        bits = _splitmix64((key + counter * _GOLDEN) & _MASK)
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / 9007199254740992.0)


def normals(seed, sample_index, iteration, count=50):
    """float32 array of `count` (even) standard normals for one sampler iteration."""
    key = stream_key(seed, sample_index)
    pair = np.arange(count // 2, dtype=np.uint64) + np.uint64(iteration * (count // 2))
    u1 = _uniform(key, np.uint64(2) * pair)
    u2 = _uniform(key, np.uint64(2) * pair + np.uint64(1))
    r = np.sqrt(-2.0 * np.log(u1))
    out = np.empty(count, dtype=np.float64)
    out[0::2] = r * np.cos(2.0 * np.pi * u2)
    out[1::2] = r * np.sin(2.0 * np.pi * u2)
    return out.astype(np.float32)
