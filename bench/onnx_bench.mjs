// ONNX Runtime (CPU, onnxruntime-node) on the denoiser models of training/tools/export_onnx.py:
// checks each model's output against the twin's reference dump, then times session.run on the
// same inputs. Prints one JSON line per model and thread count; exits 1 if any output is off by
// more than the dump's tolerance.
// usage: node bench/onnx_bench.mjs ORT_PREFIX MODEL_DIR [THREADS,...]
//   ORT_PREFIX: where `npm install --prefix` put onnxruntime-node; THREADS default: all cores, 1.
import { createRequire } from "node:module";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";

const [prefix, dir, threadArg] = process.argv.slice(2);
if (!prefix || !dir) {
  console.error("usage: node bench/onnx_bench.mjs ORT_PREFIX MODEL_DIR [THREADS,...]");
  process.exit(2);
}
// Resolve the package from its install prefix, not from this file's folder.
const ort = createRequire(path.resolve(prefix, "package.json"))("onnxruntime-node");
const cores = os.cpus().length;
const threadCounts = threadArg ? threadArg.split(",").map(Number) : [...new Set([cores, 1])];

const ARRAYS = { float32: Float32Array, int64: BigInt64Array, bool: Uint8Array };

// The dump is raw tensors back to back; copy each slice so typed arrays are aligned.
function loadDump(stem) {
  const meta = JSON.parse(fs.readFileSync(`${stem}.json`, "utf8"));
  const bin = fs.readFileSync(`${stem}.bin`);
  const slice = (e) => bin.buffer.slice(bin.byteOffset + e.offset, bin.byteOffset + e.offset + e.bytes);
  const tensor = (e) => new ort.Tensor(e.dtype, new ARRAYS[e.dtype](slice(e)), e.shape);
  const feeds = Object.fromEntries(meta.inputs.map((e) => [e.name, tensor(e)]));
  return { feeds, expected: new Float32Array(slice(meta.output)), tolerance: meta.tolerance };
}

function maxAbsDiff(a, b) {
  if (a.length !== b.length) return Infinity;
  let m = 0;
  for (let i = 0; i < a.length; ++i) m = Math.max(m, Math.abs(a[i] - b[i]));
  return Number.isNaN(m) ? Infinity : m;
}

async function session(file, threads) {
  return ort.InferenceSession.create(file, {
    intraOpNumThreads: threads, interOpNumThreads: 1, executionMode: "sequential",
    graphOptimizationLevel: "all",
  });
}

// Same rule as bench/denoiser_bench.cc: at least 3 runs, then until 1 s or 150 runs.
async function rate(sess, feeds, rows) {
  for (let i = 0; i < 3; ++i) await sess.run(feeds);  // warm-up
  let runs = 0;
  const t0 = process.hrtime.bigint();
  const elapsed = () => Number(process.hrtime.bigint() - t0) / 1e9;
  while (runs < 150 && (runs < 3 || elapsed() < 1.0)) {
    await sess.run(feeds);
    ++runs;
  }
  return rows * runs / elapsed();
}

let failed = false;
const check = async (stem, threads) => {
  const d = loadDump(stem);
  const sess = await session(`${stem}.onnx`, threads);
  const diff = maxAbsDiff((await sess.run(d.feeds)).eps.data, d.expected);
  if (!(diff <= d.tolerance)) {
    console.error(`FAIL ${stem}.onnx: max abs diff to the twin ${diff} > tolerance ${d.tolerance}`);
    failed = true;
  }
  return { d, sess, diff };
};

const { diff } = await check(path.join(dir, "check_gates"), cores);
console.log(JSON.stringify({ check: "check_gates", max_abs_diff: diff }));
const stems = fs.readdirSync(dir).filter((f) => /^denoiser_n\d+_r\d+\.onnx$/.test(f))
  .map((f) => f.match(/^denoiser_n(\d+)_r(\d+)/).slice(1).map(Number))
  .sort((a, b) => a[0] - b[0] || a[1] - b[1]);
if (stems.length === 0) {
  console.error(`no denoiser_n*_r*.onnx in ${dir}`);
  process.exit(1);
}
for (const threads of threadCounts) {
  for (const [n, rows] of stems) {
    const { d, sess, diff } = await check(path.join(dir, `denoiser_n${n}_r${rows}`), threads);
    const r = await rate(sess, d.feeds, rows);
    console.log(JSON.stringify({ neighbours: n, rows, threads, ort_sample_steps_per_s: Number(r.toFixed(1)),
                                 max_abs_diff: diff }));
    await sess.release();
  }
}
process.exit(failed ? 1 : 0);
