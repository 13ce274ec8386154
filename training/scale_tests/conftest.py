"""Where the tests find the real data and the C++ tools: EQUIDIFF_NGSIM_SUBSET and
EQUIDIFF_BUILD_DIR (set by tests/CMakeLists.txt), else the repository's defaults."""
import os
import subprocess
import sys

import pytest

REPO = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
sys.path.insert(0, os.path.join(REPO, "training"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
PYTHON = "/usr/bin/python3"


def subset_path():
    """EQUIDIFF_NGSIM_SUBSET, else data/real/ (scripts/get-data.sh), else ../shared/data/ngsim."""
    name = "us101-trajectories-0750am-0805am-subset.txt"
    fetched = os.path.join(REPO, "data", "real", name)
    default = fetched if os.path.exists(fetched) else os.path.join(REPO, "..", "shared", "data", "ngsim", name)
    return os.environ.get("EQUIDIFF_NGSIM_SUBSET", default)


def build_dir():
    return os.environ.get("EQUIDIFF_BUILD_DIR", os.path.join(REPO, "build"))


@pytest.fixture(scope="session")
def real_datasets(tmp_path_factory):
    """The real subset through build_dataset: {train, val, test} dataset paths."""
    out = tmp_path_factory.mktemp("datasets")
    subprocess.run([os.path.join(build_dir(), "data", "build_dataset"), "--out", str(out), "--name", "us101",
                    subset_path()], check=True, capture_output=True)
    return {s: str(out / f"us101-{s}.safetensors") for s in ("train", "val", "test")}
