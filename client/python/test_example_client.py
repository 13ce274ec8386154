"""The Python example client against the real C++ server on loopback (started here on a free
port with the parity fixture's weights). usage: test_example_client.py SERVER_BINARY STUB_DIR"""
import os
import subprocess
import sys


def main(server, stubs, weights, scene_path):
    sys.path.insert(0, stubs)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import json

    import grpc
    import equidiff_example

    proc = subprocess.Popen([server, "--weights", weights, "--address", "127.0.0.1:0", "--metrics_address", "",
                             "--log_level", "warn"], stdout=subprocess.PIPE, text=True)
    try:
        # Log lines (e.g. bf16 falling back to fp32 on a CPU without AVX512-BF16) can come first.
        seen = []
        for line in proc.stdout:
            if line.startswith("listening on port"):
                break
            seen.append(line)
        else:
            raise AssertionError(f"server did not start: {seen!r}")
        address = "127.0.0.1:" + line.split()[-1]
        with open(scene_path) as f:
            scene = json.load(f)
        reply = equidiff_example.predict(address, scene, samples=5, ddim_steps=10)
        assert len(reply.targets) == 1 and len(reply.targets[0].samples) == 5, reply
        assert len(reply.targets[0].steps) == 25
        assert abs(reply.targets[0].steps[24].t - 5.0) < 1e-9
        # Same request, same answer.
        again = equidiff_example.predict(address, scene, samples=5, ddim_steps=10)
        assert again.targets[0].samples == reply.targets[0].samples
        # A bad request names the field.
        bad = dict(scene)
        bad["target_ids"] = ["nobody"]
        try:
            equidiff_example.predict(address, bad, samples=5, ddim_steps=10)
            raise AssertionError("expected INVALID_ARGUMENT")
        except grpc.RpcError as e:
            assert e.code() == grpc.StatusCode.INVALID_ARGUMENT and "nobody" in e.details(), e
        print("1 passed, 0 failed")
    finally:
        proc.terminate()
        assert proc.wait(timeout=20) == 0, "server did not exit 0 on SIGTERM"


if __name__ == "__main__":
    main(*sys.argv[1:5])
