#!/usr/bin/env python3
"""The server's folders say what their files may use (server/CMakeLists.txt builds one library per
folder; system headers such as gRPC's are on every include path, so the rule is checked here):
- scheduling/: model types only; no protobuf, gRPC or HTTP, nothing of api/, transport/ or the
  server's wiring (it may use the leaf ops/metrics.h and ops/thread_priority.h).
- transport/: sockets, addresses, TLS; nothing of the model, scheduling/, api/ or ops/.
- api/: the scheduler and the proto; not transport/ nor the wiring in ops/.
- ops/metrics and ops/thread_priority: leaves, nothing of the server's other folders.
- client/src/ (but main.cc, the tool): of the model only stats.h and the plain types of scene.h
  and config.h, and client/CMakeLists.txt links equidiff_stats to the client library, not the
  engine's equidiff_model.
Prints every include that breaks a rule and exits 1 if there is one."""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
SRC = ROOT / "server" / "src"
CLIENT = ROOT / "client"
CLIENT_MODEL_HEADERS = {"equidiff/stats.h", "equidiff/scene.h", "equidiff/config.h"}
LEAVES = {"ops/metrics", "ops/thread_priority"}
FORBIDDEN = {
    "scheduling": [r"^grpc", r"^google/protobuf", r"^httplib", r"^equidiff/v1/", r"^api/", r"^transport/",
                   r"^ops/(?!metrics\.h$|thread_priority\.h$)"],
    "transport": [r"^equidiff/", r"^scheduling/", r"^api/", r"^ops/"],
    "api": [r"^transport/", r"^ops/(?!metrics\.h$|thread_priority\.h$)", r"^httplib"],
    "leaf": [r"^grpc", r"^google/protobuf", r"^httplib", r"^equidiff/", r"^scheduling/", r"^api/", r"^transport/",
             r"^ops/(?!metrics\.h$|thread_priority\.h$)"],
}
INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]', re.M)


def rules_for(path: pathlib.Path):
    rel = path.relative_to(SRC)
    if str(rel.with_suffix("")) in LEAVES:
        return FORBIDDEN["leaf"]
    return FORBIDDEN.get(rel.parts[0], [])


def client_problems():
    """Includes of the client library that reach past the model's statistics, and its links."""
    bad = []
    for p in sorted((CLIENT / "src").glob("*")):
        if p.suffix not in (".h", ".cc") or p.name == "main.cc":
            continue
        for inc in INCLUDE.findall(p.read_text()):
            if inc.startswith("equidiff/") and not inc.startswith("equidiff/v1/") and inc not in CLIENT_MODEL_HEADERS:
                bad.append(f"client/src/{p.name}: includes {inc} (the client library uses only "
                           f"{', '.join(sorted(CLIENT_MODEL_HEADERS))} of the model)")
    links = re.search(r"target_link_libraries\(equidiff_client_lib([^)]*)\)", (CLIENT / "CMakeLists.txt").read_text())
    if not links:
        bad.append("client/CMakeLists.txt: no target_link_libraries(equidiff_client_lib ...)")
    elif re.search(r"\bequidiff_(model|data|server\w*|api|scheduler)\b", links.group(1)):
        bad.append(f"client/CMakeLists.txt: equidiff_client_lib links more of the project than it uses:{links.group(1)}")
    return bad


def main() -> int:
    files = sorted(p for p in SRC.rglob("*") if p.suffix in (".h", ".cc"))
    if not files:
        print(f"no sources under {SRC}")
        return 1
    loose = [p for p in files if p.parent == SRC]
    bad = [f"{p.relative_to(SRC)}: outside the concern folders" for p in loose]
    for p in files:
        for inc in INCLUDE.findall(p.read_text()):
            for rule in rules_for(p):
                if re.search(rule, inc):
                    bad.append(f"{p.relative_to(SRC)}: includes {inc} (rule {rule})")
    bad += client_problems()
    for line in bad:
        print(line)
    print(f"{len(files)} files checked, {len(bad)} broken rules")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
