#!/usr/bin/env python3
"""Every flag the server binary defines is described by its --help and documented in docs/, and
the defaults the docs' flag tables state are the binary's own.

The flag list is read from the binary itself (`equidiff_server --help`, absl's listing of the flags
defined in server/src/ops/main.cc), so a new flag cannot be left out of the check, as one written
list in tests/CMakeLists.txt once missed six. A flag counts as documented when `--name` appears
in docs/serving.md or another page of docs/. The binary takes its defaults from ServerOptions
(server/src/ops/inference_server.h), so those tables are the one place they are written again, and
checked here. usage: server_flags_test.py SERVER_BINARY"""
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


def defaults_of(binary):
    """{flag: default} as --help prints them ("default: X;", strings quoted, lines wrapped)."""
    out = subprocess.run([binary, "--help"], capture_output=True, text=True, timeout=60)
    text = " ".join(line.strip() for line in (out.stdout + out.stderr).splitlines())
    return {name: value.strip('"') for name, value in
            re.findall(r"--([a-z0-9_]+) \(.*?\); default: (\"[^\"]*\"|[^;]*);", text)}


def table_defaults():
    """{flag: the default column's text} from every docs/ table headed "| flag | default |"."""
    rows = {}
    for page in sorted(DOCS.glob("*.md")):
        in_table = False
        for line in page.read_text().splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if line.startswith("|") and cells[:2] == ["flag", "default"]:
                in_table = True
            elif not line.startswith("|"):
                in_table = False
            elif in_table and cells[0].startswith("`--"):
                for name in re.findall(r"`--([a-z0-9_]+)`", cells[0]):
                    rows[name] = cells[1].replace("`", "")
    return rows


def same_default(doc, actual):
    """Whether the table's wording states the binary's default ("0 (auto)" for 0, "off" for "",
    "4 MiB" for 4194304, "the shipped file" for the shipped weights' path)."""
    if doc == actual or doc.split(" (")[0] == actual:
        return True
    if actual == "":
        return doc.split(" (")[0] in ("off", "empty", "none")
    mib = re.fullmatch(r"(\d+) MiB", doc)
    if mib:
        return actual == str(int(mib.group(1)) << 20)
    if doc == "the source tree's web/":
        return actual.endswith("/web")
    return doc == "the shipped file" and actual.endswith("model/weights/equidiff-us101.safetensors")


def main():
    flags = flags_of(sys.argv[1])
    docs = "\n".join(p.read_text() for p in DOCS.glob("*.md"))
    bad = [f"--{name}: no description in --help" for name, text in flags.items() if not text.strip()]
    bad += [f"--{name}: not documented in docs/*.md" for name in flags if f"--{name}" not in docs]
    defaults, table = defaults_of(sys.argv[1]), table_defaults()
    bad += [f"--{name}: the docs' flag table says default '{doc}', the binary '{defaults.get(name)}'"
            for name, doc in table.items() if name not in defaults or not same_default(doc, defaults[name])]
    if len(table) < 10:
        bad.append(f"the docs' flag tables: only {len(table)} rows read")
    for line in bad:
        print(line)
    print(f"{len(flags)} flags read from the binary, {len(table)} defaults checked against the docs' flag tables, "
          f"{len(bad)} problems")
    return 1 if bad or len(flags) < 10 else 0


if __name__ == "__main__":
    sys.exit(main())
