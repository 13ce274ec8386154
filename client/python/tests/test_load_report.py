"""equidiff_client load --json_out --html_out against the real server: the HTML page is well
formed, fetches nothing, and every number it prints (and every bar it draws) equals the JSON
report's. Also the client's refusals: an unknown --sampler, an address list it cannot balance."""
import json
import subprocess
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import pytest


class _Tagged(HTMLParser):
    """Collects the page's tagged cells ({run, pointer, text}) and its SVG shapes' attributes."""

    def __init__(self):
        super().__init__()
        self.cells, self.shapes, self._open, self.attrs_seen = [], [], [], set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.attrs_seen.update(a)
        if tag == "rect" and "class" in a:
            self.shapes.append(a)
        if "data-json" in a:
            self._open.append({"run": int(a["data-run"]), "pointer": a["data-json"], "text": ""})

    def handle_data(self, data):
        if self._open:
            self._open[-1]["text"] += data

    def handle_endtag(self, tag):
        if tag == "td" and self._open:
            self.cells.append(self._open.pop())


def _resolve(obj, pointer):
    for part in pointer.lstrip("/").split("/"):
        obj = obj[int(part)] if isinstance(obj, list) else obj[part]
    return obj


def _matches(text, value):
    if isinstance(value, str):
        return text == value
    decimals = len(text.split(".")[1]) if "." in text else 0
    return abs(float(text) - value) <= 0.5 * 10 ** -decimals + 1e-9


@pytest.fixture(scope="module")
def report(tmp_path_factory, server_address, client_binary, scene_paths):
    out = tmp_path_factory.mktemp("load")
    cmd = [client_binary, "load", "--address", server_address, "--scene", scene_paths[0], "--sampler", "ddim",
           "--ddim_steps", "4", "--samples", "2", "--sweep", "1,3", "--duration", "1.5", "--warmup", "0.2",
           "--json_out", str(out / "r.json"), "--html_out", str(out / "r.html")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    with open(out / "r.json") as f:
        runs = json.load(f)
    with open(out / "r.html") as f:
        page = f.read()
    return runs, page


def test_page_is_well_formed_and_self_contained(report):
    runs, page = report
    root = ET.fromstring(page.split("\n", 1)[1])  # strict XML parse after the <!DOCTYPE html> line
    assert root.tag == "html"
    svgs = [e for e in root.iter() if e.tag == "{http://www.w3.org/2000/svg}svg"]
    assert len(svgs) == 2 + 3 * len(runs)  # sweep: throughput and latency; per run: histogram, timeline, split
    parser = _Tagged()
    parser.feed(page)
    assert not parser.attrs_seen & {"src", "href"}
    assert "url(" not in page and "<script" not in page and "@import" not in page


def test_every_printed_number_equals_the_json(report):
    runs, page = report
    assert len(runs) == 2 and [r["settings"]["concurrency"] for r in runs] == [1, 3]
    parser = _Tagged()
    parser.feed(page)
    seen = set()
    for cell in parser.cells:
        value = _resolve(runs[cell["run"]], cell["pointer"])
        assert _matches(cell["text"], value), cell
        seen.add((cell["run"], cell["pointer"]))
    for i, run in enumerate(runs):
        required = ["/sent", "/completed", "/ok", "/errors", "/requests_per_s", "/samples_per_s", "/window_s"]
        required += [f"/latency_ms/{k}" for k in ("min", "avg", "p50", "p90", "p95", "p99", "max")]
        required += [f"/server_ms/{k}" for k in ("queue", "context", "diffusion")]
        required += [f"/settings/{k}" for k in ("address", "mode", "concurrency", "duration_s", "warmup_s",
                                                 "deadline_s", "scenes", "samples_per_target", "sampler",
                                                 "ddim_steps")]
        required += [f"/by_status_code/{c}" for c in run["by_status_code"]]
        required += [f"/latency_histogram/counts/{b}" for b in range(len(run["latency_histogram"]["counts"]))]
        required += [f"/timeline/by_status_code/{c}/{b}" for c in run["timeline"]["by_status_code"]
                     for b in range(run["timeline"]["buckets"])]
        missing = [p for p in required if (i, p) not in seen]
        assert not missing, (i, missing)
    assert runs[0]["ok"] >= 3 and runs[0]["settings"]["sampler"] == "ddim" and runs[0]["settings"]["ddim_steps"] == 4


def test_bars_are_the_jsons_counts(report):
    runs, page = report
    parser = _Tagged()
    parser.feed(page)
    for i, run in enumerate(runs):
        bins = [s for s in parser.shapes if s["class"] == "bin" and int(s["data-run"]) == i]
        counts = run["latency_histogram"]["counts"]
        assert [int(s["data-value"]) for s in bins] == counts
        top = max(range(len(counts)), key=lambda b: counts[b])
        px_per_call = float(bins[top]["height"]) / counts[top]
        for s, c in zip(bins, counts):  # heights proportional to the counts (drawn to 0.01 px)
            assert abs(float(s["height"]) - px_per_call * c) < 0.02, (s, c)
        ticks = [s for s in parser.shapes if s["class"] == "tick" and int(s["data-run"]) == i]
        for s in ticks:
            assert int(s["data-value"]) == run["timeline"]["by_status_code"][s["data-code"]][int(s["data-bucket"])]
        assert sum(int(s["data-value"]) for s in ticks) == run["completed"]
        split = {s["data-part"]: float(s["data-value"]) for s in parser.shapes if s["class"] == "split"
                 and int(s["data-run"]) == i}
        assert split == pytest.approx(run["server_ms"], abs=1e-6)


def test_unknown_sampler_is_refused(client_binary, server_address, scene_paths):
    for cmd in ("predict", "load"):
        done = subprocess.run([client_binary, cmd, "--address", server_address, "--scene", scene_paths[0],
                               "--sampler", "dim", "--duration", "0.2", "--warmup", "0"],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode != 0, cmd
        assert "--sampler must be ddpm or ddim, got 'dim'" in done.stderr, (cmd, done.stderr)


def test_every_subcommand_takes_an_address_list(client_binary, server_address, scene_paths):
    listed = f"{server_address},{server_address}"
    for cmd in (["health"], ["predict", "--scene", scene_paths[0], "--sampler", "ddim", "--ddim_steps", "4",
                              "--samples", "2"],
                ["stream", "--scene", scene_paths[0], "--sampler", "ddim", "--ddim_steps", "4", "--samples", "2",
                 "--every", "2"]):
        done = subprocess.run([client_binary, *cmd, "--address", listed], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, (cmd, done.stderr)
        bad = subprocess.run([client_binary, *cmd, "--address", f"localhost:1,{server_address}"],
                             capture_output=True, text=True, timeout=60)
        assert bad.returncode != 0 and "entry 'localhost:1'" in bad.stderr, (cmd, bad.stderr)
