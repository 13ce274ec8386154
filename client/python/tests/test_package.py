"""The equidiff_client package as pip installs it (client/python/pyproject.toml) against the real
server with the shipped weights: streaming, asyncio, and the typed errors with the server's
message. ctest runs this file twice: on the package `pip install --target` made (PYTHONPATH and
EQUIDIFF_PIP_TARGET point there) and, with the rest of the folder, on the build's copy."""
import asyncio
import os
import pathlib
import shutil
import subprocess

import grpc
import numpy as np
import pytest

import equidiff_client
from conftest import load_scene
from equidiff_client import (AsyncClient, Cancelled, Client, DeadlineExceeded, EquiDiffError, InvalidArgument,
                             Overloaded, Prediction, Snapshot, Unavailable)

REPO = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def client(server_address):
    with Client(server_address) as c:
        yield c


def test_the_installed_package_is_the_one_under_test():
    target = os.environ.get("EQUIDIFF_PIP_TARGET")
    if not target:
        pytest.skip("not the pip-installed run")
    assert pathlib.Path(equidiff_client.__file__).resolve().is_relative_to(pathlib.Path(target).resolve())
    from equidiff_client._api import equidiff_pb2, equidiff_pb2_grpc  # noqa: F401  generated at build time


def test_stubs_were_generated_from_the_repositorys_proto(tmp_path):
    # The package's stubs describe the proto in proto/ as it is now (a stale install fails here).
    protoc = shutil.which("protoc")
    if not protoc:
        pytest.skip("protoc not installed")
    from google.protobuf import descriptor_pb2

    from equidiff_client._api import equidiff_pb2
    out = tmp_path / "set.pb"
    subprocess.run([protoc, f"-I{REPO / 'proto'}", f"--descriptor_set_out={out}", "equidiff/v1/equidiff.proto"], check=True)
    fresh = descriptor_pb2.FileDescriptorSet.FromString(out.read_bytes()).file[0]
    shipped = descriptor_pb2.FileDescriptorProto.FromString(equidiff_pb2.DESCRIPTOR.serialized_pb)
    shipped.name = fresh.name  # compiled under equidiff_client/_api/equidiff.proto, see setup.py

    def strip_json_names(messages):  # the descriptor set carries json_name, the embedded one does not
        for m in messages:
            for f in m.field:
                f.ClearField("json_name")
            strip_json_names(m.nested_type)

    strip_json_names(fresh.message_type)
    strip_json_names(shipped.message_type)
    assert shipped == fresh


def test_typed_errors_carry_the_servers_message(client, scene_paths):
    agents, targets, _ = load_scene(scene_paths[0])
    with pytest.raises(InvalidArgument) as e:
        client.predict(agents, targets=["nobody"], samples=2)
    assert isinstance(e.value, EquiDiffError) and e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "'nobody' is not the id of any agent" in e.value.message
    assert str(e.value) == f"INVALID_ARGUMENT: {e.value.message}"
    # A stream needs all its rows in one batch: 600 rows > --max_batch_rows 320 is refused at once.
    many, _, _ = load_scene(scene_paths[1])
    full = [k for k, v in many.items() if len(v) >= 15]
    assert len(full) * 100 > 320
    with Client(client_address(client), check_limits=False) as unchecked:  # the server's own answer
        with pytest.raises(Overloaded) as e:
            list(unchecked.predict_stream(many, targets=full, samples=100, sampler="ddim", ddim_steps=4))
    assert e.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED and "max_batch_rows" in e.value.message
    with pytest.raises(DeadlineExceeded) as e:
        client.predict(agents, targets=targets, samples=100, deadline_s=0.001)
    assert isinstance(e.value, TimeoutError)


def client_address(client):
    return client._address


def test_limits_are_reported_and_checked_before_sending(client, scene_paths):
    info = client.model_info()
    for name in ("max_samples", "max_agents", "max_request_rows", "max_stream_rows", "max_queue_work",
                 "max_message_bytes"):
        assert info[name] > 0, name
    assert info["max_stream_rows"] == 320 and info["max_request_rows"] == 2000
    many, _, _ = load_scene(scene_paths[1])
    full = [k for k, v in many.items() if len(v) >= 15]
    # Refused by the client with the server's kind of error, before any call.
    with pytest.raises(Overloaded) as e:
        list(client.predict_stream(many, targets=full, samples=100, sampler="ddim", ddim_steps=4))
    assert "max_stream_rows is 320 (checked by the client)" in e.value.message
    with pytest.raises(InvalidArgument) as e:
        client.predict(many, targets=full[:1], samples=info["max_samples"] + 1)
    assert "samples_per_target" in e.value.message and "(checked by the client)" in e.value.message
    with pytest.raises(InvalidArgument) as e:
        client.predict({f"a{i}": np.zeros((15, 2)) + i for i in range(info["max_agents"] + 1)}, targets=["a0"])
    assert "agents:" in e.value.message


def test_unreachable_server_raises_unavailable():
    with Client("127.0.0.1:1") as c:
        with pytest.raises((Unavailable, DeadlineExceeded)) as e:
            c.predict({"a": np.zeros((15, 2))}, deadline_s=2)
    if isinstance(e.value, Unavailable):
        assert isinstance(e.value, ConnectionError)


def test_error_classes_by_code():
    from equidiff_client.errors import error_for
    for code, cls in [(grpc.StatusCode.INVALID_ARGUMENT, InvalidArgument),
                      (grpc.StatusCode.RESOURCE_EXHAUSTED, Overloaded),
                      (grpc.StatusCode.DEADLINE_EXCEEDED, DeadlineExceeded),
                      (grpc.StatusCode.UNAVAILABLE, Unavailable), (grpc.StatusCode.CANCELLED, Cancelled),
                      (grpc.StatusCode.INTERNAL, EquiDiffError)]:
        e = error_for(code, "m")
        assert type(e) is cls and e.code == code and e.message == "m"


def test_stream_gives_snapshots_then_the_same_prediction_as_a_unary_call(client, scene_paths):
    agents, targets, _ = load_scene(scene_paths[0])
    items = list(client.predict_stream(agents, targets=targets, samples=8, sampler="ddim", ddim_steps=10, seed=5,
                                       snapshot_every=2))
    snapshots, final = items[:-1], items[-1]
    assert isinstance(final, Prediction) and all(isinstance(s, Snapshot) for s in snapshots)
    assert [s.iteration for s in snapshots][:4] == [2, 4, 6, 8]
    for s in snapshots:
        assert s.target_ids == targets and s.samples.shape == (1, 8, 25, 2) and np.isfinite(s.samples).all()
    unary = client.predict(agents, targets=targets, samples=8, sampler="ddim", ddim_steps=10, seed=5)
    np.testing.assert_array_equal(final.samples, unary.samples)
    assert final.seed == 5


def test_leaving_a_stream_early_cancels_it_and_the_client_goes_on(client, scene_paths):
    agents, targets, _ = load_scene(scene_paths[0])
    stream = client.predict_stream(agents, targets=targets, samples=50, seed=1, snapshot_every=1)
    assert isinstance(next(stream), Snapshot)
    stream.close()
    assert client.predict(agents, targets=targets, samples=2, sampler="ddim", ddim_steps=4).samples.shape == (1, 2, 25, 2)


def test_async_client_unary_concurrent_stream_and_errors(server_address, scene_paths):
    agents, targets, _ = load_scene(scene_paths[0])

    async def run():
        async with AsyncClient(server_address) as c:
            replies = await asyncio.gather(*[c.predict(agents, targets=targets, samples=4, sampler="ddim",
                                                       ddim_steps=10, seed=s) for s in (1, 2, 3)])
            items = [i async for i in c.predict_stream(agents, targets=targets, samples=4, sampler="ddim",
                                                       ddim_steps=10, seed=2, snapshot_every=5)]
            with pytest.raises(InvalidArgument) as e:
                await c.predict(agents, targets=["nobody"], samples=2)
            info = await c.model_info()
            return replies, items, e.value, info

    replies, items, error, info = asyncio.run(run())
    with Client(server_address) as sync:
        for seed, reply in zip((1, 2, 3), replies):
            same = sync.predict(agents, targets=targets, samples=4, sampler="ddim", ddim_steps=10, seed=seed)
            np.testing.assert_array_equal(reply.samples, same.samples)
    assert isinstance(items[-1], Prediction) and all(isinstance(i, Snapshot) for i in items[:-1]) and len(items) > 1
    np.testing.assert_array_equal(items[-1].samples, replies[1].samples)
    assert "nobody" in error.message
    assert info["model_version"].startswith("equidiff-")
