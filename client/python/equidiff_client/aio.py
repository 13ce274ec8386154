"""The asyncio client (grpc.aio): the same calls as Client, awaited.

    async with AsyncClient("127.0.0.1:50051") as client:
        p = await client.predict(agents, targets=["7"], samples=20)
        async for item in client.predict_stream(agents, targets=["7"], snapshot_every=20):
            ...   # Snapshot objects, then the Prediction

Many calls can be in flight on one AsyncClient (asyncio.gather); errors are the same typed
EquiDiffError subclasses as the blocking client's (errors.py)."""
import grpc
import grpc.aio

from ._api import equidiff_pb2, equidiff_pb2_grpc
from .client import _build_request, _channel_options, _grpc_target, _model_info, _prediction, _stream_item
from . import limits
from .errors import from_rpc_error


class AsyncClient:
    """A grpc.aio channel to an EquiDiff server (or several, comma-separated, balanced round robin).

    Make it inside a running event loop. `credentials`: grpc.ssl_channel_credentials(...) for TLS;
    plaintext when None. `check_limits`: as Client's."""

    def __init__(self, address="127.0.0.1:50051", credentials=None, check_limits=True):
        self._check_limits = check_limits
        self._limits = None
        target = _grpc_target(address)
        options = _channel_options()
        self._channel = (grpc.aio.secure_channel(target, credentials, options) if credentials is not None
                         else grpc.aio.insecure_channel(target, options))
        self._stub = equidiff_pb2_grpc.EquiDiffStub(self._channel)

    async def close(self):
        await self._channel.close()

    async def __aenter__(self):
        return self

    async def __aexit__(self, *exc):
        await self.close()

    async def predict(self, agents, targets=None, samples=20, sampler="ddpm", ddim_steps=20, seed=None,
                      deadline_s=30.0, timestamps=None):
        """As Client.predict; returns a Prediction."""
        request, seed = _build_request(agents, targets, samples, sampler, ddim_steps, seed, timestamps)
        await self._check(request, stream=False)
        try:
            reply = await self._stub.Predict(request, timeout=deadline_s)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return _prediction(reply, seed)

    async def predict_stream(self, agents, targets=None, samples=20, sampler="ddpm", ddim_steps=20, seed=None,
                             deadline_s=60.0, timestamps=None, snapshot_every=10):
        """As Client.predict_stream: an async generator of Snapshot objects, then the Prediction."""
        if snapshot_every < 0:
            raise ValueError(f"snapshot_every must be >= 0, got {snapshot_every}")
        request, seed = _build_request(agents, targets, samples, sampler, ddim_steps, seed, timestamps, snapshot_every)
        await self._check(request, stream=True)
        call = self._stub.PredictStream(request, timeout=deadline_s)
        try:
            async for item in call:
                yield _stream_item(item, seed)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        finally:
            call.cancel()

    async def _check(self, request, stream):
        if not self._check_limits:
            return
        if self._limits is None:
            self._limits = {k: v for k, v in (await self.model_info()).items() if k.startswith("max_")}
        limits.check(request, self._limits, stream)

    async def model_info(self, deadline_s=10.0):
        """As Client.model_info."""
        try:
            info = await self._stub.GetModelInfo(equidiff_pb2.GetModelInfoRequest(), timeout=deadline_s)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return _model_info(info)
