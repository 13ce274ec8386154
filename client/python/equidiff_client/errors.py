"""Typed errors: one class per way a call can fail, all subclasses of EquiDiffError.

    try:
        client.predict(agents, targets=["7"])
    except Overloaded:          # RESOURCE_EXHAUSTED: queue full or a limit; retry later or elsewhere
        ...
    except InvalidArgument as e:
        print(e.message)        # the server's text, naming the field that is wrong

Each carries `code` (the grpc.StatusCode) and `message` (the server's or the channel's text);
str(e) is "CODE: message"."""
import grpc


class EquiDiffError(Exception):
    """A call that failed: `code` is the grpc.StatusCode, `message` the server's (or channel's) text.

    The subclasses name the codes the server answers: InvalidArgument (a bad request; the message
    names what is wrong), Overloaded (RESOURCE_EXHAUSTED: the queue is full or the request is over
    a limit), DeadlineExceeded (past `deadline_s`, or refused at admission because it could not
    finish in time), Unavailable (cannot be reached, starting, or shutting down), Cancelled.
    Any other code raises EquiDiffError itself."""

    def __init__(self, code, message):
        super().__init__(f"{code.name}: {message}")
        self.code = code
        self.message = message


class InvalidArgument(EquiDiffError):
    """INVALID_ARGUMENT: a malformed request; the message names the field."""


class Overloaded(EquiDiffError):
    """RESOURCE_EXHAUSTED: answered at once, the queue is full or the request is larger than a limit."""


class DeadlineExceeded(EquiDiffError, TimeoutError):
    """DEADLINE_EXCEEDED: the deadline ran out, or the server refused the call because it could not finish in time."""


class Unavailable(EquiDiffError, ConnectionError):
    """UNAVAILABLE: no server could be reached, or it is starting or shutting down."""


class Cancelled(EquiDiffError):
    """CANCELLED: the call was cancelled (by this client, or cut off when a server's drain ran out)."""


_BY_CODE = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.RESOURCE_EXHAUSTED: Overloaded,
    grpc.StatusCode.DEADLINE_EXCEEDED: DeadlineExceeded,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
    grpc.StatusCode.CANCELLED: Cancelled,
}


def error_for(code, message):
    """The EquiDiffError subclass for `code` (EquiDiffError itself for other codes)."""
    return _BY_CODE.get(code, EquiDiffError)(code, message)


def from_rpc_error(e):
    """A grpc.RpcError (sync or grpc.aio) as its typed EquiDiffError."""
    return error_for(e.code(), e.details() or "")
