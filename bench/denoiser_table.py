"""Markdown tables of bench/run_denoiser_bench.sh from its runs' JSON lines.
usage: denoiser_table.py OUT_DIR RUNS ORT_NOTE   (reads OUT_DIR/run1 .. runRUNS; ORT_NOTE: '' when
ONNX Runtime ran, else why it did not). With several runs each cell is the median (min–max),
and each ratio is taken within one run (same machine state), then summarised the same way."""
import json
import os
import statistics
import sys

NA = "n/a"


def load(path):
    if not os.path.exists(path):
        return []
    return [json.loads(line) for line in open(path) if line.strip().startswith("{")]


def cell(values, digits=0):
    """median (min–max) of a list, or the value for one run, or n/a for none."""
    values = [v for v in values if v is not None]
    if not values:
        return NA
    f = f"{{:.{digits}f}}"
    if len(values) == 1:
        return f.format(values[0])
    return f"{f.format(statistics.median(values))} ({f.format(min(values))}–{f.format(max(values))})"


def ratio(a, b):
    return a / b if a is not None and b else None


def index(runs, name, key, value):
    """[{key tuple: value}] per run, for the JSON lines of one tool."""
    return [{tuple(r.get(k) for k in key): r[value] for r in run[name] if value in r} for run in runs]


def cpp_table(runs, precision, cores):
    cpp = [{(r["threads"], r["neighbours"], r["rows"]): r for r in run["cpp"]
            if "rows" in r and r.get("precision", "fp32") == precision} for run in runs]
    ort = index(runs, "ort", ("threads", "neighbours", "rows"), "ort_sample_steps_per_s")
    rate = lambda i, th, n, rows: cpp[i].get((th, n, rows), {}).get("sample_steps_per_s")  # noqa: E731
    ort_head = "ONNX Runtime"
    lines = [f"| neighbours | rows | C++ 1 thread | C++ {cores} threads | {ort_head} 1 thread | "
             f"{ort_head} {cores} threads | C++ / ONNX Runtime, 1 thread | C++ / ONNX Runtime, {cores} threads | "
             f"fraction of GEMM peak (C++ {cores} threads) | fraction of FMA peak (C++ {cores} threads) |", "| --- " * 10 + "|"]
    shapes = sorted({(n, rows) for run in cpp for (_, n, rows) in run})
    for n, rows in shapes:
        rng = range(len(runs))
        c1, cn = [rate(i, 1, n, rows) for i in rng], [rate(i, cores, n, rows) for i in rng]
        o1, on = [ort[i].get((1, n, rows)) for i in rng], [ort[i].get((cores, n, rows)) for i in rng]
        frac = [cpp[i].get((cores, n, rows), {}).get("fraction_of_gemm_peak") for i in rng]
        frac_fma = [cpp[i].get((cores, n, rows), {}).get("fraction_of_fma_peak") or None for i in rng]
        lines.append(f"| {n} | {rows} | {cell(c1)} | {cell(cn)} | {cell(o1)} | {cell(on)} | "
                     f"{cell(list(map(ratio, c1, o1)), 2)} | {cell(list(map(ratio, cn, on)), 2)} | {cell(frac, 2)} | {cell(frac_fma, 2)} |")
    return lines


def twin_table(runs, cores):
    cpp = [{(r["threads"], r["neighbours"], r["rows"]): r["sample_steps_per_s"] for r in run["cpp"]
            if "rows" in r and r.get("precision", "fp32") == "fp32"} for run in runs]
    twin = [{(r["neighbours"], r["rows"]): r for r in run["twin"] if "rows" in r} for run in runs]
    keys = ("twin_sample_steps_per_s", "twin_grouped_sample_steps_per_s", "twin_grouped_jit_sample_steps_per_s")
    lines = [f"| neighbours | rows | C++ {cores} threads | twin as written | twin grouped | "
             f"twin grouped, TorchScript | C++ / twin as written | C++ / fastest twin | grouped vs model.denoise, max abs diff |",
             "| --- " * 9 + "|"]
    for n, rows in sorted({s for run in twin for s in run}):
        rng = range(len(runs))
        cn = [cpp[i].get((cores, n, rows)) for i in rng]
        t = [[twin[i].get((n, rows), {}).get(k) for i in rng] for k in keys]
        fastest = [max((v for v in col if v is not None), default=None) for col in zip(*t)]
        diff = max((twin[i].get((n, rows), {}).get("grouped_max_abs_diff", 0) for i in rng), default=0)
        lines.append(f"| {n} | {rows} | {cell(cn)} | {cell(t[0])} | {cell(t[1])} | {cell(t[2])} | "
                     f"{cell(list(map(ratio, cn, t[0])), 2)} | {cell(list(map(ratio, cn, fastest)), 2)} | {diff:.1e} |")
    return lines


def main(out, nruns, ort_note):
    runs = [{k: load(f"{out}/run{i}/{k}.jsonl") for k in ("cpp", "twin", "ort")} for i in range(1, nruns + 1)]
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    cores = os.cpu_count()
    peak = [r["gemm_peak_flops"] / 1e9 for run in runs for r in run["cpp"] if "gemm_peak_flops" in r]
    fma = [r["fma_peak_flops"] / 1e9 for run in runs for r in run["cpp"] if r.get("fma_peak_flops")]
    isa = next((r["kernel_isa"] for run in runs for r in run["cpp"] if "kernel_isa" in r), "?")
    lines = [f"Machine: {cpu}, {cores} cores, kernels {isa}; {nruns} run(s), cells are the median (min–max) over runs.",
             f"GEMM peak (OpenBLAS sgemm 1536^3, all cores): {cell(peak, 1)} GFLOP/s."]
    if fma:
        lines.append(f"FMA peak (registers only, {isa} fused multiply-adds, all cores): {cell(fma, 1)} GFLOP/s.")
    if ort_note:
        lines.append(f"ONNX Runtime NOT MEASURED: {ort_note}.")
    checks = [r["max_abs_diff"] for run in runs for r in run["ort"] if "max_abs_diff" in r]
    if checks:
        lines.append(f"ONNX Runtime vs the twin (model.denoise), max abs diff over every model: {max(checks):.1e}.")
    # fp32 first: the precision ONNX Runtime and the twin run at.
    precisions = sorted({r.get("precision", "fp32") for run in runs for r in run["cpp"] if "rows" in r},
                        key=lambda p: (p != "fp32", p))
    for p in precisions:
        lines += ["", f"C++ engine ({p}) vs ONNX Runtime (fp32), sample-steps/s:", ""]
        lines += cpp_table(runs, p, cores)
    lines += ["", "C++ engine vs the PyTorch twin, sample-steps/s:", ""] + twin_table(runs, cores)
    for i, run in enumerate(runs, 1):
        for e in (r for r in run["cpp"] if "end_to_end_20_samples_ddpm200_ms" in r):
            lines.append(f"\nRun {i}{' (' + e['precision'] + ')' if 'precision' in e else ''}: one scene, 20 samples, "
                         f"DDPM-200, 8 neighbours: {e['end_to_end_20_samples_ddpm200_ms']:.0f} ms on one thread, "
                         f"{e['end_to_end_threads_ms']:.0f} ms on {e['threads']}; peak RSS {e['peak_rss_mib']:.0f} MiB")
    text = "\n".join(lines) + "\n"
    open(f"{out}/denoiser.md", "w").write(text)
    print(text)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3] if len(sys.argv) > 3 else "")
