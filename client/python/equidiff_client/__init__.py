"""EquiDiff trajectory prediction from Python: numpy arrays in, numpy arrays out.

    import numpy as np
    from equidiff_client import Client

    with Client("127.0.0.1:50051") as client:
        p = client.predict({"7": history_7, "8": history_8}, targets=["7"], samples=20)
    p.samples   # (targets, samples, 25, 2) positions, metres, 0.2 s .. 5.0 s ahead
    p.mean      # (targets, 25, 2) and p.cov (targets, 25, 2, 2), p.ellipse95, ...

Client.predict_stream yields snapshots of the denoising, then the Prediction; AsyncClient
(grpc.aio) offers the same calls to asyncio code. Failed calls raise EquiDiffError subclasses
(InvalidArgument, Overloaded, DeadlineExceeded, Unavailable, Cancelled) with the server's message.

Install: pip install ./client/python (generates the gRPC stubs from proto/ with protoc and
grpc_python_plugin into this package's _api module); see docs/python-client.md.
"""
from .aio import AsyncClient
from .client import Client, Prediction, Snapshot
from .errors import Cancelled, DeadlineExceeded, EquiDiffError, InvalidArgument, Overloaded, Unavailable

__version__ = "0.1.0"

__all__ = ["AsyncClient", "Cancelled", "Client", "DeadlineExceeded", "EquiDiffError", "InvalidArgument", "Overloaded",
           "Prediction", "Snapshot", "Unavailable"]
