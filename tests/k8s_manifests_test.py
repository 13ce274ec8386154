#!/usr/bin/env python3
"""Every Kubernetes manifest under docker/k8s/ parses (YAML) and agrees with the server's flags:
- the container ports are the ports of --address, --metrics_address and --http_address as the
  container runs them: server/src/ops/main.cc's ABSL_FLAG defaults, then docker/Dockerfile's
  ENTRYPOINT, then the manifest's args;
- the readiness probe asks the gRPC health service on the --address port, for "" or the
  service's full name from the proto, and notices NOT_SERVING within the lame duck; an HTTP probe
  names a served path on an HTTP port; liveness does not ask the health service (NOT_SERVING in
  the lame duck and the drain by design) unless it tolerates both;
- terminationGracePeriodSeconds > preStop sleep + --lame_duck_seconds + --drain_seconds;
- the HPA scales a Deployment defined here (on CPU, which needs CPU requests), the PDB and the
  Services select its pods, a Service's target ports are container ports.
Then the same checks on broken copies must fail. Needs python3-yaml (exit 77, skipped, without).
usage: k8s_manifests_test.py [REPO]"""
import copy
import json
import pathlib
import re
import sys

try:
    import yaml
except ImportError:
    print("python3-yaml is not installed: skipped")
    sys.exit(77)

REPO = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
PORT_FLAGS = ("address", "metrics_address", "http_address")
HTTP_PATHS = {"/metrics", "/healthz"}  # served by the metrics endpoint (server/src/ops/http_endpoint.h)


def flag_defaults():
    """name -> default value (as text) of every ABSL_FLAG in server/src/ops/main.cc."""
    text = (REPO / "server/src/ops/main.cc").read_text()
    out = {}
    for m in re.finditer(r'ABSL_FLAG\(\s*[\w:<>]+\s*,\s*(\w+)\s*,\s*("(?:[^"\\]|\\.)*"|[^,]+?)\s*,', text, re.S):
        value = m.group(2)
        out[m.group(1)] = json.loads(value) if value.startswith('"') else value
    return out


def parse_args(args):
    """--name=value and --name value (absl's two forms) -> {name: value}; later ones win."""
    out, i = {}, 0
    while i < len(args):
        a = str(args[i])
        if a.startswith("--"):
            if "=" in a:
                name, value = a[2:].split("=", 1)
            elif i + 1 < len(args) and not str(args[i + 1]).startswith("--"):
                name, value = a[2:], str(args[i + 1])
                i += 1
            else:
                name, value = a[2:], "true"
            out[name] = value
        i += 1
    return out


def entrypoint_flags():
    text = (REPO / "docker/Dockerfile").read_text()
    m = re.search(r"^ENTRYPOINT\s+(\[.*?\])\s*$", text.replace("\\\n", " "), re.M)
    return parse_args(json.loads(m.group(1))[1:]) if m else {}


def health_service_names():
    proto = (REPO / "proto/equidiff/v1/equidiff.proto").read_text()
    package = re.search(r"^package\s+([\w.]+);", proto, re.M).group(1)
    return {""} | {f"{package}.{s}" for s in re.findall(r"^service\s+(\w+)", proto, re.M)}


def port_of(address):
    return int(address.rsplit(":", 1)[1]) if address else None


def load(folder):
    docs = []
    for path in sorted(folder.glob("*.yaml")) + sorted(folder.glob("*.yml")):
        for doc in yaml.safe_load_all(path.read_text()):
            if doc is not None:
                docs.append((path.name, doc))
    return docs


def check(docs, defaults, entry, services):
    """Every disagreement as a line of text."""
    bad = []
    for name, d in docs:
        for key in ("apiVersion", "kind"):
            if key not in d:
                bad.append(f"{name}: no {key}")
        if not d.get("metadata", {}).get("name"):
            bad.append(f"{name}: no metadata.name")
    deployments = {d["metadata"]["name"]: d for _, d in docs if d.get("kind") == "Deployment"}
    if not deployments:
        bad.append("no Deployment")
    pod_ports = {}  # deployment -> {port name or number: number}
    for dname, dep in deployments.items():
        pod = dep["spec"]["template"]
        labels = pod["metadata"].get("labels", {})
        if dep["spec"].get("selector", {}).get("matchLabels", {}).items() - labels.items():
            bad.append(f"Deployment {dname}: its selector does not match its pod labels")
        spec = pod["spec"]
        for c in spec["containers"]:
            where = f"Deployment {dname} container {c['name']}"
            flags = dict(defaults)
            flags.update(entry)
            flags.update(parse_args(c.get("args", [])))
            if "http_address" not in defaults and "http_address" in flags:
                print(f"note: {where} passes --http_address, which server/src/ops/main.cc does not define yet")
            ports = {p["containerPort"]: p.get("name") for p in c.get("ports", [])}
            named = {p.get("name"): p["containerPort"] for p in c.get("ports", []) if p.get("name")}
            pod_ports[dname] = {**named, **{n: n for n in ports}}
            by_flag = {f: port_of(flags.get(f, "")) for f in PORT_FLAGS if flags.get(f)}
            for f, p in by_flag.items():
                if p not in ports:
                    bad.append(f"{where}: --{f}={flags[f]} but no containerPort {p}")
            for p in ports:
                if p not in by_flag.values():
                    bad.append(f"{where}: containerPort {p} is none of --{', --'.join(PORT_FLAGS)}")
            http_ports = {by_flag[f] for f in ("metrics_address", "http_address") if f in by_flag}
            lame = float(flags.get("lame_duck_seconds", 0))
            drain = float(flags.get("drain_seconds", 0))

            def resolve(port):
                return named.get(port, port) if isinstance(port, str) else port

            def probe_problems(kind, probe):
                out = []
                if "grpc" in probe:
                    if probe["grpc"].get("port") != by_flag.get("address"):
                        out.append(f"{where}: {kind} gRPC port {probe['grpc'].get('port')} is not --address's "
                                   f"{by_flag.get('address')}")
                    if probe["grpc"].get("service", "") not in services:
                        out.append(f"{where}: {kind} asks for service {probe['grpc'].get('service')!r}, "
                                   f"the server answers for {sorted(services)}")
                elif "httpGet" in probe:
                    if resolve(probe["httpGet"].get("port")) not in http_ports:
                        out.append(f"{where}: {kind} HTTP port {probe['httpGet'].get('port')} is not an HTTP port "
                                   f"({sorted(http_ports)})")
                    if probe["httpGet"].get("path") not in HTTP_PATHS:
                        out.append(f"{where}: {kind} path {probe['httpGet'].get('path')} is not one of {sorted(HTTP_PATHS)}")
                elif "tcpSocket" in probe:
                    if resolve(probe["tcpSocket"].get("port")) not in ports:
                        out.append(f"{where}: {kind} TCP port is not a container port")
                return out

            def health_based(probe):
                return "grpc" in probe or probe.get("httpGet", {}).get("path") == "/healthz"

            def window(probe):  # how long a failing probe takes to act
                return probe.get("periodSeconds", 10) * probe.get("failureThreshold", 3)

            ready = c.get("readinessProbe")
            if not ready:
                bad.append(f"{where}: no readinessProbe")
            else:
                bad += probe_problems("readinessProbe", ready)
                if "grpc" not in ready:
                    bad.append(f"{where}: the readinessProbe should ask the gRPC health service")
                if lame > 0 and window(ready) > lame:
                    bad.append(f"{where}: readiness notices NOT_SERVING after up to {window(ready)} s, "
                               f"longer than the {lame:g} s lame duck")
            live = c.get("livenessProbe")
            if live:
                bad += probe_problems("livenessProbe", live)
                if health_based(live) and window(live) <= lame + drain:
                    bad.append(f"{where}: liveness asks the health service, NOT_SERVING for up to "
                               f"{lame + drain:g} s of shutdown, and would fail after {window(live)} s")
            pre = c.get("lifecycle", {}).get("preStop", {})
            pre_s = pre.get("sleep", {}).get("seconds", 0)
            if "exec" in pre:
                cmd = pre["exec"].get("command", [])
                if len(cmd) == 2 and cmd[0].endswith("sleep"):
                    pre_s = float(cmd[1])
            grace = spec.get("terminationGracePeriodSeconds", 30)
            if not grace > pre_s + lame + drain:
                bad.append(f"{where}: terminationGracePeriodSeconds {grace} is not > preStop {pre_s:g} + "
                           f"--lame_duck_seconds {lame:g} + --drain_seconds {drain:g}")
            if not c.get("resources", {}).get("requests", {}).get("cpu"):
                bad.append(f"{where}: no CPU request (the HPA's utilisation is relative to it)")
    hpas = [d for _, d in docs if d.get("kind") == "HorizontalPodAutoscaler"]
    if not hpas:
        bad.append("no HorizontalPodAutoscaler")
    for h in hpas:
        where = f"HorizontalPodAutoscaler {h['metadata']['name']}"
        if h["apiVersion"] != "autoscaling/v2":
            bad.append(f"{where}: apiVersion {h['apiVersion']}, expected autoscaling/v2")
        ref = h["spec"]["scaleTargetRef"]
        if ref.get("kind") != "Deployment" or ref.get("name") not in deployments or ref.get("apiVersion") != "apps/v1":
            bad.append(f"{where}: scaleTargetRef {ref} is not a Deployment defined here ({sorted(deployments)})")
        if not h["spec"].get("minReplicas", 1) <= h["spec"]["maxReplicas"]:
            bad.append(f"{where}: minReplicas > maxReplicas")
        if not any(m.get("type") == "Resource" and m["resource"]["name"] == "cpu" for m in h["spec"].get("metrics", [])):
            bad.append(f"{where}: does not scale on CPU")
    pdbs = [d for _, d in docs if d.get("kind") == "PodDisruptionBudget"]
    if not pdbs:
        bad.append("no PodDisruptionBudget")
    for p in pdbs:
        where = f"PodDisruptionBudget {p['metadata']['name']}"
        sel = p["spec"].get("selector", {}).get("matchLabels", {})
        matched = [d for d in deployments.values()
                   if sel and not sel.items() - d["spec"]["template"]["metadata"].get("labels", {}).items()]
        if not matched:
            bad.append(f"{where}: selector {sel} matches no Deployment's pod labels")
        for d in matched:
            if "minAvailable" in p["spec"] and not int(p["spec"]["minAvailable"]) < d["spec"].get("replicas", 1):
                bad.append(f"{where}: minAvailable >= replicas blocks every voluntary eviction")
        if p["spec"].get("maxUnavailable", 1) == 0:
            bad.append(f"{where}: maxUnavailable 0 blocks every voluntary eviction")
    for _, s in docs:
        if s.get("kind") != "Service":
            continue
        where = f"Service {s['metadata']['name']}"
        sel = s["spec"].get("selector", {})
        matched = [n for n, d in deployments.items()
                   if sel and not sel.items() - d["spec"]["template"]["metadata"].get("labels", {}).items()]
        if not matched:
            bad.append(f"{where}: selector {sel} matches no Deployment's pod labels")
        for port in s["spec"].get("ports", []):
            target = port.get("targetPort", port["port"])
            if matched and not all(target in pod_ports.get(n, {}) for n in matched):
                bad.append(f"{where}: targetPort {target} is not a container port")
    return bad


def main():
    docs = load(REPO / "docker/k8s")
    defaults, entry, services = flag_defaults(), entrypoint_flags(), health_service_names()
    assert {"address", "metrics_address", "drain_seconds"} <= defaults.keys(), defaults
    kinds = sorted({d["kind"] for _, d in docs})
    print(f"{len(docs)} manifests ({', '.join(kinds)}); flag defaults from main.cc: "
          + ", ".join(f"--{f}={defaults[f]}" for f in ("address", "metrics_address", "lame_duck_seconds", "drain_seconds")
                      if f in defaults))
    failures = [f"docker/k8s: {b}" for b in check(docs, defaults, entry, services)]

    # The checks catch what they are for: each broken copy must be reported.
    def broken(change, expect):
        d = copy.deepcopy(docs)
        change({doc["kind"]: doc for _, doc in d})
        found = check(d, defaults, entry, services)
        if not any(expect in b for b in found):
            failures.append(f"a broken copy ({expect}) was not caught: {found}")

    def container(k):
        return k["Deployment"]["spec"]["template"]["spec"]["containers"][0]

    broken(lambda k: k["Deployment"]["spec"]["template"]["spec"].update(terminationGracePeriodSeconds=25),
           "terminationGracePeriodSeconds")
    broken(lambda k: container(k)["args"].append("--drain_seconds=60"), "terminationGracePeriodSeconds")
    broken(lambda k: container(k)["args"].append("--metrics_address=0.0.0.0:9091"), "no containerPort 9091")
    broken(lambda k: container(k)["readinessProbe"]["grpc"].update(port=50052), "readinessProbe gRPC port")
    broken(lambda k: container(k)["readinessProbe"]["grpc"].update(service="equidiff.v1.Nope"), "asks for service")
    broken(lambda k: container(k)["readinessProbe"].update(periodSeconds=30), "longer than the")
    broken(lambda k: container(k).update(livenessProbe={"grpc": {"port": 50051}, "periodSeconds": 5}), "liveness asks")
    broken(lambda k: k["HorizontalPodAutoscaler"]["spec"]["scaleTargetRef"].update(name="other"), "scaleTargetRef")
    broken(lambda k: k["PodDisruptionBudget"]["spec"]["selector"].update(matchLabels={"app": "x"}), "matches no")
    broken(lambda k: container(k)["ports"].append({"name": "extra", "containerPort": 7000}), "containerPort 7000")
    for f in failures:
        print(f)
    print(f"{len(failures)} problems")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
