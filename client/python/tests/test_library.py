"""The Python client library (equidiff_client) against the real server with the shipped weights."""
import numpy as np
import pytest

from conftest import load_scene
from equidiff_client import Client, EquiDiffError
from equidiff_client.client import _grpc_target

import grpc


@pytest.fixture(scope="module")
def client(server_address):
    with Client(server_address) as c:
        yield c


def test_shapes_values_and_statistics_of_a_real_prediction(client, scene_paths):
    agents, targets, truth = load_scene(scene_paths[0])
    p = client.predict(agents, targets=targets, samples=8, seed=3)
    assert p.target_ids == targets
    assert p.samples.shape == (1, 8, 25, 2)
    np.testing.assert_allclose(p.t, 0.2 * np.arange(1, 26), atol=1e-9)
    for name, shape in [("mean", (1, 25, 2)), ("cov", (1, 25, 2, 2)), ("ellipse95", (1, 25, 3)),
                        ("along_track_std", (1, 25)), ("cross_track_std", (1, 25)),
                        ("distance_percentiles", (1, 25, 3))]:
        value = getattr(p, name)
        assert value.shape == shape, name
        assert np.isfinite(value).all(), name
    assert np.isfinite(p.samples).all()
    # The server's statistics are those of the samples it returned.
    np.testing.assert_allclose(p.mean, p.samples.mean(axis=1), rtol=0, atol=1e-9)
    for t in range(25):
        np.testing.assert_allclose(p.cov[0, t], np.cov(p.samples[0, :, t, :], rowvar=False), rtol=1e-9, atol=1e-9)
    dist = np.linalg.norm(p.samples[0] - p.mean[0][None], axis=-1)
    # Predictive percentiles (docs/calibration.md): rank q (n + 1) among the n distances, widened
    # by sqrt((n + 1) / (n - 1)) for the spread of a new draw about the estimated mean.
    n = dist.shape[0]
    predictive_p50 = np.percentile(dist, 50, axis=0, method="weibull") * np.sqrt((n + 1) / (n - 1))
    np.testing.assert_allclose(p.distance_percentiles[0, :, 0], predictive_p50, atol=1e-9)
    assert (p.ellipse95[..., 0] >= p.ellipse95[..., 1]).all() and (p.ellipse95[..., 1] >= 0).all()
    assert p.num_neighbours.tolist() == [len(agents) - 1]
    assert p.seed == 3 and p.model_version.startswith("equidiff-")
    assert set(p.timings_ms) == {"queue", "context", "diffusion", "total"} and p.timings_ms["total"] > 0


def test_predictions_follow_the_real_traffic(client, scene_paths):
    # The shipped weights on three held-out US-101 scenes: the mean at 5 s lands far closer to
    # what the vehicle did than to where it is now (it drives about 45 m in those 5 s), which a
    # model that ignored the history, or a client that mixed up agents, would not. This is a check
    # of the call, not of accuracy (docs/evaluation.md measures that on 1000 scenes): scene 0 is
    # one the model gets wrong by 14-15 m with the weights of runs 14 and 16 alike (CV: 7.6 m), so
    # the bound is relative to the distance driven, not a fixed number of metres.
    for path in scene_paths:
        agents, targets, truth = load_scene(path)
        p = client.predict(agents, targets=targets, samples=10, seed=1)
        future = truth[targets[0]]
        moved = np.linalg.norm(future[-1] - agents[targets[0]][-1])
        error = np.linalg.norm(p.mean[0, -1] - future[-1])
        assert error < 0.35 * moved, (path, error, moved)


def test_same_seed_same_samples_and_a_drawn_seed_reproduces(client, scene_paths):
    agents, targets, _ = load_scene(scene_paths[1])
    a = client.predict(agents, targets=targets, samples=4, sampler="ddim", ddim_steps=10, seed=11)
    b = client.predict(agents, targets=targets, samples=4, sampler="ddim", ddim_steps=10, seed=11)
    np.testing.assert_array_equal(a.samples, b.samples)
    drawn = client.predict(agents, targets=targets, samples=4, sampler="ddim", ddim_steps=10)
    again = client.predict(agents, targets=targets, samples=4, sampler="ddim", ddim_steps=10, seed=drawn.seed)
    np.testing.assert_array_equal(drawn.samples, again.samples)
    assert not np.array_equal(drawn.samples, a.samples)


def test_ddim_and_every_full_history_as_targets(client, scene_paths):
    agents, targets, _ = load_scene(scene_paths[1])
    ddim = client.predict(agents, samples=3, sampler="ddim", ddim_steps=10, seed=2)
    full = [k for k, v in agents.items() if len(v) >= 15]
    assert sorted(ddim.target_ids) == sorted(full) and len(full) > 1
    assert ddim.samples.shape == (len(full), 3, 25, 2) and np.isfinite(ddim.samples).all()
    np.testing.assert_allclose(ddim.mean, ddim.samples.mean(axis=1), rtol=0, atol=1e-9)
    ddpm = client.predict(agents, targets=targets, samples=3, seed=2)
    i = ddim.target_ids.index(targets[0])
    assert not np.allclose(ddim.samples[i], ddpm.samples[0])  # a different sampler, not a silent fallback


def test_bad_requests_raise_the_servers_status(client, scene_paths):
    agents, targets, _ = load_scene(scene_paths[0])
    with pytest.raises(EquiDiffError) as e:
        client.predict(agents, targets=["nobody"], samples=2)
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT and "nobody" in e.value.message
    short = dict(agents, short=agents[targets[0]][-5:] + 3.0)
    with pytest.raises(EquiDiffError) as e:
        client.predict(short, targets="short", samples=2)
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT and "short" in e.value.message
    assert str(e.value).startswith("INVALID_ARGUMENT: ")
    with pytest.raises(ValueError, match="history must be a \\(T, 2\\) array"):
        client.predict({"a": np.zeros((15, 3))})
    with pytest.raises(ValueError, match="sampler must be 'ddpm' or 'ddim'"):
        client.predict(agents, sampler="dim")


def test_unreachable_server_is_unavailable():
    with Client("127.0.0.1:1") as c:
        with pytest.raises(EquiDiffError) as e:
            c.predict({"a": np.zeros((15, 2))}, deadline_s=2)
    assert e.value.code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)


def test_model_info(client):
    info = client.model_info()
    assert info["model_version"].startswith("equidiff-") and len(info["weights_sha256"]) == 64
    assert info["config"]["future_len"] == 25 and info["max_samples"] > 0


def test_address_lists_balance_round_robin(server_address, scene_paths):
    assert _grpc_target("127.0.0.1:5,10.1.2.3:6") == "ipv4:127.0.0.1:5,10.1.2.3:6"
    assert _grpc_target("[::1]:5,[::1]:6") == "ipv6:[::1]:5,[::1]:6"
    assert _grpc_target("localhost:5") == "localhost:5"
    for bad in ["", "127.0.0.1:5,", "localhost:5,127.0.0.1:6", "127.0.0.1:5,[::1]:6", "127.0.0.1,127.0.0.1:6"]:
        with pytest.raises(ValueError):
            _grpc_target(bad)
    agents, targets, _ = load_scene(scene_paths[2])
    with Client(f"{server_address},{server_address}") as c:
        assert c.predict(agents, targets=targets, samples=2, sampler="ddim", ddim_steps=4).samples.shape == (1, 2, 25, 2)
