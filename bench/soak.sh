#!/usr/bin/env bash
# Overload soak (a separate command, not a test): for DDPM-200 and DDIM-20 in turn, against a
# real server on 127.0.0.1,
#  1. unloaded latency (one request in flight) and saturation (closed loop, SOAK_INFLIGHT in flight,
#     30 s deadlines: nothing refused);
#  2. open loop at 2x the saturation rate for SOAK_SECONDS, every call with a deadline of
#     SOAK_DEADLINE seconds (default: twice the saturation p99 latency, so that the queue cannot
#     absorb the overload and admission has to refuse);
#  3. unloaded latency again once the overload has drained (recovery);
# then, after both samplers, SOAK_IDLE_SECONDS (60) of quiet followed by one minute's worth of
# short-deadline calls (DDIM-10, one in flight, each with 3x the unloaded DDIM-10 latency as its
# deadline, at least 50 ms): the admission estimate must not have locked them out (docs/admission.md).
# Reports the server's RSS growth (VmRSS from /proc/PID/status), failed calls by kind (refused
# at admission, refused when leaving the queue, expired after admission) with their p99 latency, goodput (OK completions/s) under overload against saturation, and recovery; whether the
# server survived. Numbers go to $BUILD/bench/soak.md (docs/admission.md quotes a run).
# usage: bench/soak.sh [weights] [scene.json]   (env: BUILD=build SOAK_SECONDS=60 SOAK_DEADLINE=seconds THREADS=compute threads
#        SOAK_SATURATION_SECONDS=30 SERVER_FLAGS="more server flags", e.g. "--admission_margin 1.25")
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
scene=${2:-examples/scenes/us101-test-0.json}
build=${BUILD:-build}
seconds=${SOAK_SECONDS:-60}
inflight=${SOAK_INFLIGHT:-32}
# Long enough for several waves of completions: with 32 in flight a DDPM call takes ~8 s here.
sat_seconds=${SOAK_SATURATION_SECONDS:-30}
threads=${THREADS:-}  # empty: the server's own default (every usable CPU)
server_flags=${SERVER_FLAGS:-}
metrics_port=50577  # read for the admission margin the server ended each overload with
out=$build/bench/soak
mkdir -p "$out"
cmake --build "$build" -j2 --target equidiff_server equidiff_client >/dev/null
port=50578
source bench/lib.sh
# Waits for the server to exit, so that a soak started right after this one finds its ports free.
trap 'kill ${srv:-} 2>/dev/null && wait ${srv:-} 2>/dev/null; true' EXIT
# shellcheck disable=SC2086
start_server "$build" $port --weights "$weights" --metrics_address 127.0.0.1:$metrics_port \
  ${threads:+--compute_threads "$threads"} --log_level warn $server_flags
rss() { awk '/VmRSS/ {print $2}' /proc/$srv/status; }  # kB
# The load client exits non-zero when calls fail; under overload that is the point.
C="./$build/client/equidiff_client load --address 127.0.0.1:$port --scene $scene --samples 20"
for sampler in ddpm ddim; do
  S="$C --sampler $sampler --ddim_steps 20"
  echo "$sampler: unloaded latency..." >&2
  $S --deadline 30 --concurrency 1 --duration 5 --warmup 1 --json_out "$out/${sampler}_unloaded.json" >/dev/null || true
  echo "$sampler: saturation..." >&2
  $S --deadline 30 --concurrency "$inflight" --duration "$sat_seconds" --warmup 10 --json_out "$out/${sampler}_saturation.json" >/dev/null || true
  rss > "$out/${sampler}_rss_before"
  read -r rate deadline < <(/usr/bin/python3 -c "import json;r=json.load(open('$out/${sampler}_saturation.json'))[0]
print(2 * r['ok'] / r['window_s'], '${SOAK_DEADLINE:-}' or max(0.5, 2 * r['latency_ms']['p99'] / 1e3))")
  echo "$deadline" > "$out/${sampler}_deadline"
  echo "$sampler: open loop at 2x saturation ($rate requests/s, $deadline s deadline) for $seconds s..." >&2
  $S --deadline "$deadline" --rate "$rate" --duration "$seconds" --warmup 0 --json_out "$out/${sampler}_overload.json" >/dev/null || true
  rss > "$out/${sampler}_rss_after"
  /usr/bin/python3 -c "import urllib.request as u
print(next(l.split()[1] for l in u.urlopen('http://127.0.0.1:$metrics_port/metrics').read().decode().splitlines()
           if l.startswith('equidiff_admission_margin ')))" > "$out/${sampler}_margin"
  sleep "$(/usr/bin/python3 -c "print(min(10, $deadline))")"  # what was admitted finishes or expires
  echo "$sampler: recovery..." >&2
  $S --deadline 30 --concurrency 1 --duration 5 --warmup 1 --json_out "$out/${sampler}_recovery.json" >/dev/null || true
done
idle=${SOAK_IDLE_SECONDS:-60}
S="$C --sampler ddim --ddim_steps 10"
$S --deadline 30 --concurrency 1 --duration 5 --warmup 1 --json_out "$out/short_unloaded.json" >/dev/null || true
short=$(/usr/bin/python3 -c "import json;r=json.load(open('$out/short_unloaded.json'))[0];print(max(0.05, 3 * r['latency_ms']['p50'] / 1e3))")
echo "$short" > "$out/short_deadline"
echo "idle for $idle s, then short-deadline calls ($short s)..." >&2
sleep "$idle"  # the phase itself: the server is idle
$S --deadline "$short" --concurrency 1 --duration 20 --warmup 0 --json_out "$out/short_after_idle.json" >/dev/null || true
kill -0 $srv  # still alive: no crash
/usr/bin/python3 - "$out" "${threads:-}" "$seconds" "$server_flags" <<'PY'
import json, os, sys
out, threads, seconds, flags = sys.argv[1:5]
ld = lambda n: json.load(open(f"{out}/{n}.json"))[0]
rd = lambda n: int(open(f"{out}/{n}").read())
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
lines = [f"Machine: {cpu}, {os.cpu_count()} cores; server " + (f"--compute_threads {threads}, " if threads else "") + (f"{flags}, " if flags else "") + "defaults otherwise; "
         f"1 target x 20 samples per call; 2x saturation for {seconds} s.", "",
         "| sampler | saturation OK/s (p99 ms) | overload deadline | overload sent/s | overload OK/s (goodput) | goodput / saturation | "
         "refused at admission (p99 ms) | queued, then refused (p99 ms) | expired after admission | OK p99 ms under overload | RSS growth | unloaded p50 before / after ms | margin after overload |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
for s in ("ddpm", "ddim"):
    sat, ov, u0, u1 = ld(f"{s}_saturation"), ld(f"{s}_overload"), ld(f"{s}_unloaded"), ld(f"{s}_recovery")
    sat_ok = sat["ok"] / sat["window_s"]
    good = ov["ok"] / ov["window_s"]
    f = ov["failures"]
    kind = lambda k: f"{f[k]['count']} ({f[k]['latency_ms']['p99']:.1f})" if f[k]["count"] else "0"
    growth = (rd(f"{s}_rss_after") - rd(f"{s}_rss_before")) / 1024
    dl = float(open(f"{out}/{s}_deadline").read())
    lines.append(f"| {s} | {sat_ok:.2f} ({sat['latency_ms']['p99']:.0f}) | {dl:.1f} s | {ov['sent'] / ov['window_s']:.2f} | {good:.2f} | {good / sat_ok:.2f} | {kind('refused')} | "
                 f"{kind('not_started')} | {f['expired']['count'] + f['other']['count']} | {ov['latency_ms']['p99']:.0f} | {growth:+.1f} MiB | "
                 f"{u0['latency_ms']['p50']:.0f} / {u1['latency_ms']['p50']:.0f} | {float(open(f'{out}/{s}_margin').read()):.2f} |")
sd, si = float(open(f"{out}/short_deadline").read()), ld("short_after_idle")
lines += ["", f"After {os.environ.get('SOAK_IDLE_SECONDS', '60')} s idle: DDIM-10 calls with a {sd * 1e3:.0f} ms deadline (3x unloaded p50), one in flight for 20 s: "
          f"{si['ok']} OK of {si['sent']}, {sum(v['count'] for v in si['failures'].values())} failed, p99 {si['latency_ms']['p99']:.1f} ms."]
lines += ["", "Refused at admission: RESOURCE_EXHAUSTED (a bound) or DEADLINE_EXCEEDED \"cannot finish before the deadline\" "
          "when the call arrives; queued, then refused: DEADLINE_EXCEEDED \"not started\" when it leaves the queue; expired: "
          "the deadline passed during its diffusion (the load client's `failures`, client/src/load_test.h)."]
open(f"{out}/../soak.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
