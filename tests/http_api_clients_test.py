#!/usr/bin/env python3
"""The HTTP/JSON API with real HTTP clients (docs/http-api.md): the equidiff_server binary with
--http_address on loopback and the shipped weights, called with curl or Python's urllib
(`http_api_clients_test.py SERVER_BIN WEIGHTS REPO curl|urllib`): predict, the stream's events,
GET /v1/model and /healthz, the traceparent echo, malformed JSON (400), a deadline too short
(504) and a body over --max_message_bytes (413). Exits 77 (skipped) when curl is missing."""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

SERVER, WEIGHTS, REPO, CLIENT = sys.argv[1:5]
REQUEST = os.path.join(REPO, "examples", "requests", "us101-test-0.json")
TRACE = "00-4bf92f3577b34da6a3ce929d0e0e4736-00f067aa0ba902b7-01"


def start_server():
    proc = subprocess.Popen([SERVER, "--weights", WEIGHTS, "--address", "127.0.0.1:0", "--metrics_address", "",
                             "--http_address", "127.0.0.1:0", "--max_message_bytes", "65536", "--web_dir", ""],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    port = None
    for line in proc.stdout:  # spdlog writes the start-up lines to stdout
        m = re.search(r"HTTP/JSON API on port (\d+)", line)
        if m:
            port = int(m.group(1))
            break
    if port is None:
        raise SystemExit("the server did not start its HTTP/JSON API")
    threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()  # keep the pipe drained
    for _ in range(600):  # the listener is up before the server is ready: wait for /healthz
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=5) as r:
                if r.status == 200:
                    break
        except urllib.error.HTTPError:
            pass
        time.sleep(0.05)
    return proc, port


def call_urllib(port, method, path, body=None, headers=None):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=body, method=method, headers=headers or {})
    if body is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, {k.lower(): v for k, v in r.headers.items()}, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, {k.lower(): v for k, v in e.headers.items()}, e.read().decode()


def call_curl(port, method, path, body=None, headers=None):
    with tempfile.TemporaryDirectory() as d:
        cmd = ["curl", "-sS", "-N", "-X", method, "-D", f"{d}/h", "-o", f"{d}/b", "-w", "%{http_code}"]
        for k, v in (headers or {}).items():
            cmd += ["-H", f"{k}: {v}"]
        if body is not None:
            with open(f"{d}/req", "wb") as f:
                f.write(body)
            cmd += ["-H", "Content-Type: application/json", "--data-binary", f"@{d}/req"]
        cmd.append(f"http://127.0.0.1:{port}{path}")
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        hdrs = {}
        for line in open(f"{d}/h").read().splitlines()[1:]:
            if ":" in line:
                k, v = line.split(":", 1)
                hdrs[k.strip().lower()] = v.strip()
        return int(out.stdout), hdrs, open(f"{d}/b").read()


def main():
    if CLIENT == "curl" and not shutil.which("curl"):
        print("curl not found: skipped")
        return 77
    call = call_curl if CLIENT == "curl" else call_urllib
    body = open(REQUEST, "rb").read()
    proc, port = start_server()
    try:
        status, hdrs, text = call(port, "POST", "/v1/predict", body, {"traceparent": TRACE})
        assert status == 200, (status, text)
        reply = json.loads(text)
        assert len(reply["targets"]) == 1 and len(reply["targets"][0]["steps"]) == 25, text[:200]
        assert reply["modelVersion"].startswith("equidiff"), reply["modelVersion"]
        echo = hdrs["traceparent"]
        assert echo[:36] == TRACE[:36] and echo[36:52] != TRACE[36:52], echo

        streamed = json.loads(body)
        streamed["snapshotEvery"] = 5
        status, hdrs, text = call(port, "POST", "/v1/predict:stream", json.dumps(streamed).encode())
        assert status == 200 and hdrs["content-type"].startswith("text/event-stream"), (status, hdrs)
        events = [json.loads(l[6:]) for l in text.splitlines() if l.startswith("data: ")]
        assert len(events) > 1 and "result" in events[-1] and all("snapshot" in e for e in events[:-1]), len(events)
        assert events[-1]["result"]["targets"] == reply["targets"]  # same seed, same answer

        status, _, text = call(port, "GET", "/v1/model")
        assert status == 200 and len(json.loads(text)["weightsSha256"]) == 64, text[:200]
        status, _, text = call(port, "GET", "/healthz")
        assert status == 200 and text == "SERVING\n", (status, text)

        status, _, text = call(port, "POST", "/v1/predict", b'{"agents": [')
        err = json.loads(text)
        assert status == 400 and err["code"] == "INVALID_ARGUMENT" and "PredictRequest" in err["message"], text
        ddpm = json.loads(body)
        ddpm["sampler"] = "SAMPLER_DDPM"
        status, _, text = call(port, "POST", "/v1/predict", json.dumps(ddpm).encode(), {"X-Request-Timeout-Ms": "1"})
        assert status == 504 and json.loads(text)["code"] == "DEADLINE_EXCEEDED", (status, text)
        status, _, text = call(port, "POST", "/v1/predict", b" " * (100 << 10))
        assert status == 413 and json.loads(text)["code"] == "RESOURCE_EXHAUSTED", (status, text)
    finally:
        proc.kill()  # no drain needed
        proc.wait(timeout=60)
    print(f"http api with {CLIENT}: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
