#!/usr/bin/env python3
"""Every flag the server binary defines is described by its --help and documented in docs/.

The flag list is read from the binary itself (`equidiff_server --help`, absl's listing of the flags
defined in server/src/ops/main.cc), so a new flag cannot be left out of the check, as one written
list in tests/CMakeLists.txt once missed six. A flag counts as documented when `--name` appears
in docs/serving.md or another page of docs/. usage: server_flags_test.py SERVER_BINARY"""
import pathlib
import re
import subprocess
import sys

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"


def flags_of(binary):
    out = subprocess.run([binary, "--help"], capture_output=True, text=True, timeout=60)
    text = out.stdout + out.stderr
    section = text.split("Flags from ", 1)
    if len(section) < 2 or "ops/main.cc" not in section[1].splitlines()[0]:
        sys.exit(f"{binary} --help lists no flags from server/src/ops/main.cc:\n{text}")
    body = section[1].split("\n\n  Flags from ", 1)[0]
    return dict(re.findall(r"^    --([a-z0-9_]+) \(([^)]*)", body, re.M))


def main():
    flags = flags_of(sys.argv[1])
    docs = "\n".join(p.read_text() for p in DOCS.glob("*.md"))
    bad = [f"--{name}: no description in --help" for name, text in flags.items() if not text.strip()]
    bad += [f"--{name}: not documented in docs/*.md" for name in flags if f"--{name}" not in docs]
    for line in bad:
        print(line)
    print(f"{len(flags)} flags read from the binary, {len(bad)} problems")
    return 1 if bad or len(flags) < 10 else 0


if __name__ == "__main__":
    sys.exit(main())
