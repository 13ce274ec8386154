"""The server's limits (GetModelInfo) checked on a request before it is sent, so a call that
would be refused for its size fails at once, with the same kind of error and a message naming
the limit, without a round trip. The server checks again; this only saves the call."""
import grpc

from .errors import error_for

_FULL_HISTORY = 15  # points a target needs (the model's history length)


def limits_of(info):
    """The limits of a ModelInfo message; 0 means the server did not report that limit."""
    return {name: getattr(info, name) for name in ("max_samples", "max_agents", "max_request_rows",
                                                   "max_stream_rows", "max_queue_work", "max_message_bytes")}


def _targets(request):
    if request.target_ids:
        return len(request.target_ids)
    return sum(1 for a in request.agents if len(a.history) >= _FULL_HISTORY)


def check(request, limits, stream=False):
    """Raises the EquiDiffError the server would answer if `request` breaks one of `limits`."""
    invalid = lambda m: error_for(grpc.StatusCode.INVALID_ARGUMENT, m + " (checked by the client)")  # noqa: E731
    exhausted = lambda m: error_for(grpc.StatusCode.RESOURCE_EXHAUSTED, m + " (checked by the client)")  # noqa: E731
    if limits.get("max_agents") and len(request.agents) > limits["max_agents"]:
        raise invalid(f"agents: {len(request.agents)} agents, at most {limits['max_agents']} allowed")
    if limits.get("max_samples") and request.samples_per_target > limits["max_samples"]:
        raise invalid(f"samples_per_target: {request.samples_per_target} is outside 0 .. {limits['max_samples']}")
    rows = _targets(request) * (request.samples_per_target or 20)
    if limits.get("max_request_rows") and rows > limits["max_request_rows"]:
        raise exhausted(f"request has {rows} sample rows, more than the server's max_request_rows={limits['max_request_rows']}")
    if stream and limits.get("max_stream_rows") and rows > limits["max_stream_rows"]:
        raise exhausted(f"PredictStream runs all of its {rows} sample rows in one batch, and the server's "
                        f"max_stream_rows is {limits['max_stream_rows']}")
    size = request.ByteSize()
    if limits.get("max_message_bytes") and size > limits["max_message_bytes"]:
        raise exhausted(f"request is {size} bytes, more than the server's max_message_bytes={limits['max_message_bytes']}")
