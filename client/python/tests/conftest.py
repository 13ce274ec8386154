"""Fixtures for the Python client tests: the real C++ server on a free loopback port with the
shipped weights. ctest sets the paths (see tests/CMakeLists.txt):
  EQUIDIFF_SERVER   the equidiff_server binary     EQUIDIFF_WEIGHTS  the weights file
  EQUIDIFF_CLIENT   the equidiff_client binary     EQUIDIFF_SCENES   the example scenes folder
and PYTHONPATH holds the built package (<build>/client/python)."""
import json
import os
import subprocess

import numpy as np
import pytest


def _env(name):
    value = os.environ.get(name)
    if not value:
        pytest.fail(f"{name} is not set (run these tests through ctest, or set it by hand)")
    return value


def start_server(extra_args=()):
    proc = subprocess.Popen([_env("EQUIDIFF_SERVER"), "--weights", _env("EQUIDIFF_WEIGHTS"), "--address", "127.0.0.1:0",
                             "--metrics_address", "", "--log_level", "warn", "--lame_duck_seconds", "0", *extra_args],
                            stdout=subprocess.PIPE, text=True)
    port, seen = read_port(proc)
    if port is None:
        proc.kill()
        pytest.fail(f"server did not start: {seen!r}")
    return proc, f"127.0.0.1:{port}"


def read_port(proc):
    """The port of the server's "listening on port N" line, and the lines before it. Log lines can
    come first (a warning such as bf16 falling back to fp32 on a CPU without AVX512-BF16)."""
    seen = []
    for line in proc.stdout:
        if line.startswith("listening on port"):
            return int(line.split()[-1]), seen
        seen.append(line)
    return None, seen


def stop_server(proc):
    proc.terminate()
    assert proc.wait(timeout=30) == 0, "server did not exit 0 on SIGTERM"


@pytest.fixture(scope="session")
def server_address():
    proc, address = start_server()
    yield address
    stop_server(proc)


@pytest.fixture(scope="session")
def client_binary():
    return _env("EQUIDIFF_CLIENT")


@pytest.fixture(scope="session")
def scene_paths():
    folder = _env("EQUIDIFF_SCENES")
    return [os.path.join(folder, f"us101-test-{i}.json") for i in range(3)]


def load_scene(path):
    """A scene file as the library's inputs: agents {id: (T, 2) array}, target ids, truth {id: (25, 2)}."""
    with open(path) as f:
        scene = json.load(f)
    agents = {a["id"]: np.array(a["history"], dtype=np.float64) for a in scene["agents"]}
    truth = {k: np.array(v, dtype=np.float64) for k, v in scene.get("truth", {}).items()}
    return agents, scene.get("target_ids", []), truth
