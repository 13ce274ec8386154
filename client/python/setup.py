"""Build hook of the equidiff-client package (the metadata is in pyproject.toml): generates the
gRPC stubs of the repository's proto/equidiff/v1/equidiff.proto into equidiff_client/_api in the
build tree, with protoc and grpc_python_plugin (Debian: protobuf-compiler, protobuf-compiler-grpc)
or, without them, grpc_tools (pip's grpcio-tools). The proto is compiled under the name
equidiff_client/_api/equidiff.proto, so the stubs live inside the package and no top-level
"equidiff" module clashes with the training code's package of that name.
EQUIDIFF_PROTO=PATH builds from another copy of the proto."""
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = pathlib.Path(__file__).resolve().parent
PROTO = pathlib.Path(os.environ.get("EQUIDIFF_PROTO", HERE.parent.parent / "proto" / "equidiff" / "v1" / "equidiff.proto"))


def generate_stubs(out_root):
    """Writes equidiff_client/_api/{__init__,equidiff_pb2,equidiff_pb2_grpc}.py under out_root."""
    if not PROTO.is_file():
        raise SystemExit(f"equidiff-client: {PROTO} not found; build the package from a checkout of the "
                         "repository (pip install ./client/python) or set EQUIDIFF_PROTO to the proto file")
    out_root = pathlib.Path(out_root)
    with tempfile.TemporaryDirectory() as stage:
        api = pathlib.Path(stage) / "equidiff_client" / "_api"
        api.mkdir(parents=True)
        shutil.copyfile(PROTO, api / "equidiff.proto")
        protoc, plugin = shutil.which("protoc"), shutil.which("grpc_python_plugin")
        if protoc and plugin:
            cmd = [protoc, f"-I{stage}", f"--python_out={out_root}", f"--grpc_out={out_root}",
                   f"--plugin=protoc-gen-grpc={plugin}", str(api / "equidiff.proto")]
        else:
            cmd = [sys.executable, "-m", "grpc_tools.protoc", f"-I{stage}", f"--python_out={out_root}",
                   f"--grpc_python_out={out_root}", str(api / "equidiff.proto")]
        (out_root / "equidiff_client" / "_api").mkdir(parents=True, exist_ok=True)
        try:
            subprocess.run(cmd, check=True)
        except (OSError, subprocess.CalledProcessError) as e:
            raise SystemExit(f"equidiff-client: generating the gRPC stubs failed ({e}); install protoc and "
                             "grpc_python_plugin (Debian: protobuf-compiler protobuf-compiler-grpc) or grpcio-tools")
    (out_root / "equidiff_client" / "_api" / "__init__.py").touch()


class BuildPyWithStubs(build_py):
    def run(self):
        super().run()
        if not self.dry_run:
            generate_stubs(self.build_lib)


setup(cmdclass={"build_py": BuildPyWithStubs})
