"""The client: a channel to one or several servers, predict(), predict_stream() and model_info().
The asyncio twin (grpc.aio) is AsyncClient in aio.py; both build requests and read replies with
the helpers here."""
import ipaddress
import json
import secrets
from dataclasses import dataclass, field

import grpc
import numpy as np

from ._api import equidiff_pb2, equidiff_pb2_grpc
from . import limits
from .errors import EquiDiffError, from_rpc_error  # noqa: F401  (EquiDiffError: the old import path)

_SAMPLERS = {"ddpm": equidiff_pb2.SAMPLER_DDPM, "ddim": equidiff_pb2.SAMPLER_DDIM}


@dataclass
class Prediction:
    """One reply as arrays; the first axis follows `target_ids` (the server's order)."""
    target_ids: list
    t: np.ndarray                    # (25,) seconds after "now"
    samples: np.ndarray              # (targets, samples, 25, 2) world positions, metres
    mean: np.ndarray                 # (targets, 25, 2)
    cov: np.ndarray                  # (targets, 25, 2, 2) unbiased sample covariance
    ellipse95: np.ndarray            # (targets, 25, 3): semi-major, semi-minor (m), angle (rad from +x)
    along_track_std: np.ndarray      # (targets, 25) along the target's heading now, metres
    cross_track_std: np.ndarray      # (targets, 25) across it
    distance_percentiles: np.ndarray  # (targets, 25, 3): p50, p90, p99 of the samples' distance from the mean
    num_neighbours: np.ndarray       # (targets,) agents used as each target's neighbours
    seed: int                        # the seed used (give it back to reproduce the samples)
    timings_ms: dict = field(default_factory=dict)  # queue, context, diffusion, total (server side)
    model_version: str = ""


@dataclass
class Snapshot:
    """One snapshot of a stream: every sample of every target part way through the denoising."""
    iteration: int                   # sampler iterations done
    diffusion_step: int              # the k the next iteration will use (-1 after the last)
    target_ids: list
    samples: np.ndarray              # (targets, samples, 25, 2) the samples' current state, world metres


def _grpc_target(address):
    """"host:port" as is; "a:p,b:q,..." as gRPC's ipv4:/ipv6: list (literal addresses, one family)."""
    parts = address.split(",")
    if any(not p for p in parts):
        raise ValueError(f"address {address!r} has an empty entry")
    if len(parts) == 1:
        return parts[0]
    v6 = parts[0].startswith("[")
    for p in parts:
        host, _, port = p.rpartition(":")
        try:
            ok = port.isdigit() and isinstance(ipaddress.ip_address(host.strip("[]")),
                                               ipaddress.IPv6Address if v6 else ipaddress.IPv4Address)
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"address entry {p!r}: a list of several addresses needs literal "
                             f"{'IPv6' if v6 else 'IPv4'} addresses with ports, one family for all")
    return ("ipv6:" if v6 else "ipv4:") + ",".join(parts)


def _history(agent_id, positions):
    a = np.asarray(positions, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] == 0:
        raise ValueError(f"agent {agent_id!r}: history must be a (T, 2) array of x, y positions, got shape {a.shape}")
    return a


def _channel_options():
    return [("grpc.lb_policy_name", "round_robin")]


def _build_request(agents, targets, samples, sampler, ddim_steps, seed, timestamps, snapshot_every=0):
    """A PredictRequest and the seed it uses (drawn when `seed` is None)."""
    if sampler not in _SAMPLERS:
        raise ValueError(f"sampler must be 'ddpm' or 'ddim', got {sampler!r}")
    if isinstance(targets, str):
        targets = [targets]
    seed = secrets.randbits(63) if seed is None else int(seed)
    request = equidiff_pb2.PredictRequest(samples_per_target=samples, seed=seed, sampler=_SAMPLERS[sampler],
                                          ddim_steps=ddim_steps, return_samples=True, snapshot_every=snapshot_every,
                                          target_ids=[str(t) for t in (targets or [])])
    for agent_id, positions in agents.items():
        agent = request.agents.add(id=str(agent_id))
        for x, y in _history(agent_id, positions):
            agent.history.add(x=x, y=y)
        if timestamps is not None and agent_id in timestamps:
            agent.timestamps.extend(float(s) for s in np.asarray(timestamps[agent_id]).ravel())
    return request, seed


def _model_info(info):
    load = lambda text: json.loads(text) if text else None  # noqa: E731
    return {"model_version": info.model_version, "config": load(info.config_json),
            "weights_sha256": info.weights_sha256, "training_summary": load(info.training_summary),
            "evaluation_summary": load(info.evaluation_summary), **limits.limits_of(info)}


def _stream_item(item, seed):
    """A PredictStreamResponse as a Snapshot or, for the last one, the Prediction."""
    if item.HasField("result"):
        return _prediction(item.result, seed)
    s = item.snapshot
    samples = np.array([[[(p.x, p.y) for p in tr.points] for tr in t.samples] for t in s.targets], dtype=np.float64)
    return Snapshot(iteration=s.iteration, diffusion_step=s.diffusion_step, target_ids=[t.id for t in s.targets],
                    samples=samples)


class Client:
    """A connection to an EquiDiff server (or several, comma-separated, balanced round robin).

    `credentials`: grpc.ssl_channel_credentials(...) for TLS; plaintext when None.
    `check_limits`: check each request against the server's limits (fetched once with
    model_info) before sending it, raising the error the server would answer."""

    def __init__(self, address="127.0.0.1:50051", credentials=None, check_limits=True):
        self._check_limits = check_limits
        self._limits = None
        self._address = address
        options = _channel_options()
        target = _grpc_target(address)
        self._channel = (grpc.secure_channel(target, credentials, options) if credentials is not None
                         else grpc.insecure_channel(target, options))
        self._stub = equidiff_pb2_grpc.EquiDiffStub(self._channel)

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def predict(self, agents, targets=None, samples=20, sampler="ddpm", ddim_steps=20, seed=None,
                deadline_s=30.0, timestamps=None):
        """Predict the futures of `targets` among `agents`.

        agents: mapping id -> (T, 2) array of positions (metres, any fixed world frame) at 0.2 s
            spacing, oldest first; the last row is "now" for every agent. A target needs T >= 15.
        targets: ids to predict (a list, or one id); None: every agent with a full history.
        samples: samples per target. sampler: "ddpm" (200 steps) or "ddim" (`ddim_steps` steps).
        seed: the noise seed (same request and seed, same samples); None draws one (see .seed).
        timestamps: optional mapping id -> (T,) seconds of each history row (checked by the server).
        Returns a Prediction; raises an EquiDiffError subclass (errors.py) on a failed call,
        ValueError on arrays that cannot form a request."""
        request, seed = _build_request(agents, targets, samples, sampler, ddim_steps, seed, timestamps)
        self._check(request, stream=False)
        try:
            reply = self._stub.Predict(request, timeout=deadline_s)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return _prediction(reply, seed)

    def predict_stream(self, agents, targets=None, samples=20, sampler="ddpm", ddim_steps=20, seed=None,
                       deadline_s=60.0, timestamps=None, snapshot_every=10):
        """The same call as predict(), streamed: yields a Snapshot every `snapshot_every` sampler
        iterations (the samples part way through denoising), then the final Prediction as the last
        item. A stream needs all its rows (targets x samples) in one batch (the server's
        --max_batch_rows). Raises an EquiDiffError subclass when the call fails, also mid-stream;
        closing the generator early cancels the call."""
        if snapshot_every < 0:
            raise ValueError(f"snapshot_every must be >= 0, got {snapshot_every}")
        request, seed = _build_request(agents, targets, samples, sampler, ddim_steps, seed, timestamps, snapshot_every)
        self._check(request, stream=True)
        call = self._stub.PredictStream(request, timeout=deadline_s)
        try:
            for item in call:
                yield _stream_item(item, seed)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        finally:
            call.cancel()  # a no-op once the call has ended

    def _check(self, request, stream):
        if not self._check_limits:
            return
        if self._limits is None:
            self._limits = {k: v for k, v in self.model_info().items() if k.startswith("max_")}
        limits.check(request, self._limits, stream)

    def model_info(self, deadline_s=10.0):
        """The server's model: version, config (dict), weights SHA-256, limits, training and evaluation summaries."""
        try:
            info = self._stub.GetModelInfo(equidiff_pb2.GetModelInfoRequest(), timeout=deadline_s)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return _model_info(info)


def _prediction(reply, seed):
    targets = list(reply.targets)
    steps = [list(t.steps) for t in targets]
    per_step = lambda f: np.array([[f(s) for s in row] for row in steps], dtype=np.float64)  # noqa: E731
    samples = np.array([[[(p.x, p.y) for p in tr.points] for tr in t.samples] for t in targets], dtype=np.float64)
    n_steps = len(steps[0]) if steps else 0
    if samples.size == 0:
        samples = samples.reshape(len(targets), 0, n_steps, 2)
    return Prediction(
        target_ids=[t.id for t in targets],
        t=np.array([s.t for s in steps[0]]) if steps else np.zeros(0),
        samples=samples,
        mean=per_step(lambda s: (s.mean.x, s.mean.y)),
        cov=per_step(lambda s: ((s.cov_xx, s.cov_xy), (s.cov_xy, s.cov_yy))),
        ellipse95=per_step(lambda s: (s.ellipse95.semi_major, s.ellipse95.semi_minor, s.ellipse95.angle)),
        along_track_std=per_step(lambda s: s.along_track_std),
        cross_track_std=per_step(lambda s: s.cross_track_std),
        distance_percentiles=per_step(lambda s: (s.distance_p50, s.distance_p90, s.distance_p99)),
        num_neighbours=np.array([t.num_neighbours for t in targets], dtype=np.int64),
        seed=seed,
        timings_ms={"queue": reply.timings.queue_ms, "context": reply.timings.context_ms,
                    "diffusion": reply.timings.diffusion_ms, "total": reply.timings.total_ms},
        model_version=reply.model_version)
