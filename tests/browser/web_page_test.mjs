// The web page (web/) in a real browser: Debian's Chromium driven headless by playwright-core,
// against the real equidiff_server's HTTP listener (docs/web-page.md).
//
//   node tests/browser/web_page_test.mjs --server build/server/equidiff_server --out DIR
//   node tests/browser/web_page_test.mjs --url http://127.0.0.1:8080   (a server already running)
//
// Exit 0: all checks passed; 1: a check failed; 77 (CTest's skip): Chromium is not installed or
// cannot start, or the server has no HTTP listener (--http_address). Every wait is for an
// observable state (a selector, an attribute, a counter the page exposes), never a fixed sleep.
import { spawn, spawnSync } from 'node:child_process';
import { existsSync, mkdirSync, readFileSync, readdirSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import net from 'node:net';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import assert from 'node:assert/strict';

const here = path.dirname(fileURLToPath(import.meta.url));
const repo = path.resolve(here, '..', '..');
const SKIP = 77;

function arg(name, fallback = '') {
  const i = process.argv.indexOf(`--${name}`);
  if (i >= 0 && i + 1 < process.argv.length) return process.argv[i + 1];
  const eq = process.argv.find((a) => a.startsWith(`--${name}=`));
  return eq ? eq.slice(name.length + 3) : fallback;
}
const serverBin = arg('server', process.env.EQUIDIFF_SERVER_BIN ?? '');
const outDir = path.resolve(arg('out', path.join(repo, 'build-web', 'web_page_test')));
const givenUrl = arg('url', '');
const chromiumPath = arg('chromium', process.env.CHROMIUM ?? ['/usr/bin/chromium', '/usr/bin/chromium-browser'].find(existsSync) ?? '');

let passed = 0, failed = 0;
const failures = [];
async function check(name, fn) {
  try {
    await fn();
    passed++;
    console.log(`ok    ${name}`);
  } catch (e) {
    failed++;
    failures.push(name);
    console.log(`FAIL  ${name}\n      ${String(e?.stack ?? e).split('\n').slice(0, 6).join('\n      ')}`);
  }
}
function skip(why) {
  if (failed) {  // a skip must not hide the checks that ran and failed
    console.log(`cannot go on (${why}); failed: ${failures.join('; ')}`);
    console.log(`${passed} passed, ${failed} failed`);
    process.exit(1);
  }
  console.log(`SKIP: ${why}`);
  process.exit(SKIP);
}

// ---- the page's pure parts in node (no browser needed) ----
const scene = await import(pathToFileURL(path.join(repo, 'web', 'scene.js')).href);
const metricsJs = await import(pathToFileURL(path.join(repo, 'web', 'metrics.js')).href);

await check('unit: overload, deadline and refusal messages say so and keep the server message', () => {
  assert.match(scene.describeError(429, '{"code":"RESOURCE_EXHAUSTED","message":"queue full"}'), /overloaded.*RESOURCE_EXHAUSTED.*queue full/);
  assert.match(scene.describeError(504, '{"code":"DEADLINE_EXCEEDED","message":"late"}'), /deadline.*DEADLINE_EXCEEDED.*late/);
  assert.match(scene.describeError(400, '{"code":"INVALID_ARGUMENT","message":"agents[0].history[3] is not finite"}'),
    /refused.*agents\[0\]\.history\[3\] is not finite/);
  assert.match(scene.describeError(502, 'Bad Gateway'), /HTTP 502.*Bad Gateway/);
  assert.match(scene.describeError(0, { code: 'RESOURCE_EXHAUSTED', message: 'queue full' }), /overloaded.*queue full/);
  assert.match(scene.describeError(0, { code: 'DEADLINE_EXCEEDED', message: 'late' }), /deadline/);
});
await check('unit: scene files and PredictRequest JSON both parse; bad structure names its field', () => {
  const s = scene.parseScene('{"agents":[{"id":7,"history":[[1,2],[3,"abc"]]}],"target_ids":["7"],"truth":{"7":[[5,6]]}}');
  assert.deepEqual(s.agents, [{ id: '7', history: [{ x: 1, y: 2 }, { x: 3, y: 'abc' }] }]);
  assert.deepEqual(s.truth, { 7: [{ x: 5, y: 6 }] });
  const r = scene.parseScene('{"agents":[{"id":"a","history":[{"x":1,"y":2}]}],"targetIds":["a"]}');
  assert.deepEqual(r.targetIds, ['a']);
  assert.throws(() => scene.parseScene('{"agents":[{"id":"a","history":[[1,2],[3]]}]}'), /agents\[0\]\.history\[1\]/);
  assert.throws(() => scene.parseScene('{"agents":[]}'), /agents/);
  assert.throws(() => scene.parseScene('{'), /not valid JSON/);
});
await check('unit: the road frame puts the last displacement along +x', () => {
  const f = scene.roadFrame([{ x: 0, y: 0 }, { x: 0, y: 2 }]);
  const p = f.toRoad({ x: -1, y: 5 });
  assert.ok(Math.abs(p.x - 3) < 1e-12 && Math.abs(p.y - 1) < 1e-12, JSON.stringify(p));
});
await check('unit: server-sent events split across chunks', async () => {
  const text = 'data: {"snapshot":{"iteration":1}}\n\ndata: {"snap';
  const rest = 'shot":{"iteration":2}}\r\n\r\ndata: {"result":{"targets":[]}}\n\nevent: error\ndata: {"code":"X"}\n\n';
  const enc = new TextEncoder();
  const body = new ReadableStream({ start(c) { c.enqueue(enc.encode(text)); c.enqueue(enc.encode(rest)); c.close(); } });
  const got = [];
  await scene.readEvents(body, (e, name) => got.push(name ? { [name]: e } : e));
  assert.deepEqual(got, [{ snapshot: { iteration: 1 } }, { snapshot: { iteration: 2 } }, { result: { targets: [] } }, { error: { code: 'X' } }]);
});
await check('unit: metrics rates and latency from two scrapes', () => {
  const s = new metricsJs.MetricsSeries();
  const scrape = (n) => metricsJs.parsePrometheus(
    `equidiff_samples_total ${n * 20}\nequidiff_requests_total{method="Predict",code="OK"} ${n}\n` +
    `equidiff_queue_depth 2\nequidiff_active_rows 40\nequidiff_queue_seconds_sum ${n * 0.001}\n` +
    `equidiff_compute_seconds_sum ${n * 0.002}\nequidiff_compute_seconds_count ${n}\n` +
    `equidiff_compute_seconds_bucket{le="0.001"} 0\nequidiff_compute_seconds_bucket{le="0.005"} ${n}\nequidiff_compute_seconds_bucket{le="+Inf"} ${n}\n`);
  s.add(1000, scrape(1));
  s.add(3000, scrape(5));
  const p = s.points.at(-1);
  assert.equal(p.throughput[0], 40);
  assert.equal(p.throughput[1], 2);
  assert.ok(Math.abs(p.latency[0] - 3) < 1e-9, String(p.latency[0]));
  assert.deepEqual([p.queue_depth[0], p.active_rows[0]], [2, 40]);
});

// Byte-for-byte copies of the example scenes.
await check('web/scenes/ holds every example scene, byte for byte, listed in index.json', () => {
  const ex = readdirSync(path.join(repo, 'examples', 'scenes')).filter((f) => f.endsWith('.json')).sort();
  const idx = JSON.parse(readFileSync(path.join(repo, 'web', 'scenes', 'index.json'), 'utf8')).map((s) => s.file).sort();
  assert.deepEqual(idx, ex);
  for (const f of ex) assert.ok(readFileSync(path.join(repo, 'web', 'scenes', f)).equals(readFileSync(path.join(repo, 'examples', 'scenes', f))), f);
});

// ---- the browser and the server ----
if (!chromiumPath || !existsSync(chromiumPath)) skip('Chromium is not installed (apt-get install chromium, or --chromium PATH)');

if (!existsSync(path.join(here, 'node_modules', 'playwright-core'))) {
  const env = { ...process.env, PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD: '1', PUPPETEER_SKIP_DOWNLOAD: '1' };
  const opts = { cwd: here, stdio: 'inherit', env };
  // Last, for a network whose TLS is intercepted by a proxy this machine's CA list does not
  // know (a fresh chroot behind such a proxy): without TLS verification, which is safe here
  // because npm ci checks the tarball against the sha512 integrity pinned in package-lock.json.
  const ci = (...extra) => spawnSync('npm', ['ci', '--no-audit', '--no-fund', ...extra], opts).status === 0;
  if (!ci('--offline') && !ci() && !(console.log('npm ci failed; retrying without TLS verification ' +
                                                 '(the lockfile\'s sha512 integrity still checks the package)'),
                                     ci('--strict-ssl=false'))) {
    console.log('FAIL  npm ci in tests/browser (playwright-core) failed');
    console.log('0 passed, 1 failed');
    process.exit(1);
  }
}
const { chromium } = createRequire(path.join(here, 'package.json'))('playwright-core');

let server = null;
let base = givenUrl.replace(/\/$/, '');
let metricsPort = 0;
function stopServer() {
  if (server && server.exitCode === null) server.kill('SIGTERM');
}
process.on('exit', stopServer);

if (!base) {
  if (!serverBin || !existsSync(serverBin)) {
    console.log(`FAIL  no server binary (--server PATH; got '${serverBin}')`);
    process.exit(1);
  }
  const help = spawnSync(serverBin, ['--helpfull'], { encoding: 'utf8' });
  if (!/--http_address/.test(`${help.stdout}${help.stderr}`)) skip(`${serverBin} has no --http_address flag (the HTTP/JSON API is not built in)`);
  // The metrics endpoint does not print its port: give it a free one.
  metricsPort = await new Promise((resolve) => {
    const srv = net.createServer().listen(0, '127.0.0.1', () => { const p = srv.address().port; srv.close(() => resolve(p)); });
  });
  const args = ['--address=127.0.0.1:0', `--metrics_address=127.0.0.1:${metricsPort}`, '--http_address=127.0.0.1:0',
    `--web_dir=${path.join(repo, 'web')}`, '--compute_threads=1'];
  server = spawn(serverBin, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  const port = await new Promise((resolve, reject) => {
    const t = setTimeout(() => reject(new Error(`no HTTP port printed within 120 s\n${out}`)), 120000);
    server.on('exit', (c) => { clearTimeout(t); reject(new Error(`server exited (${c})\n${out}`)); });
    const read = (d) => {
      out += d;
      const http = /HTTP\/JSON API on port (\d+)/.exec(out);  // InferenceServer's log line (spdlog, stdout)
      if (http && /^listening on port \d+/m.test(out)) { clearTimeout(t); resolve(Number(http[1])); }
    };
    server.stdout.on('data', read);
    server.stderr.on('data', read);
  }).catch((e) => { console.log(`FAIL  server start: ${e.message}`); console.log('0 passed, 1 failed'); process.exit(1); });
  base = `http://127.0.0.1:${port}`;
  console.log(`server: ${base} (${serverBin})`);
}

let browser;
try {
  browser = await chromium.launch({ executablePath: chromiumPath, headless: true, args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage'] });
} catch (e) {
  skip(`Chromium (${chromiumPath}) cannot start: ${String(e.message).split('\n')[0]}`);
}
mkdirSync(outDir, { recursive: true });

// ---- the request the page should send, built here independently of web/scene.js ----
const SCENE_FILE = 'us101-test-0.json';
const sceneText = readFileSync(path.join(repo, 'examples', 'scenes', SCENE_FILE), 'utf8');
const sceneJson = JSON.parse(sceneText);
function requestFor(j, { sampler, ddimSteps, samples, seed, snapshotEvery }) {
  const r = {
    agents: j.agents.map((a) => ({ id: String(a.id), history: a.history.map(([x, y]) => ({ x, y })) })),
    targetIds: j.target_ids ?? [],
    samplesPerTarget: samples, seed: String(seed), sampler, ddimSteps, returnSamples: true,
  };
  if (snapshotEvery !== undefined) r.snapshotEvery = snapshotEvery;
  return r;
}
async function post(p, body) {
  const r = await fetch(`${base}${p}`, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
  return { status: r.status, text: await r.text() };
}
async function streamEvents(body) {
  const r = await fetch(`${base}/v1/predict:stream`, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
  assert.equal(r.status, 200);
  const got = [];
  await scene.readEvents(r.body, (e) => got.push(e));
  return got;
}

const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
page.setDefaultTimeout(120000);  // a sanitizer build's server is slow; every wait still ends on a state
const consoleErrors = [];
page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
page.on('pageerror', (e) => consoleErrors.push(String(e)));

async function setOptions(p, { sampler, ddimSteps, samples, seed, stream, snapshotEvery, deadlineMs }) {
  await p.fill('#deadline', deadlineMs ? String(deadlineMs) : '');
  await p.selectOption('#sampler', sampler);
  await p.fill('#ddim-steps', String(ddimSteps));
  await p.fill('#samples', String(samples));
  await p.fill('#seed', String(seed));
  await p.setChecked('#stream', !!stream);
  await p.fill('#snapshot-every', snapshotEvery === undefined ? '' : String(snapshotEvery));
}
// Predict (by `how`: a click, or a key already focused) and wait for that run's end state.
async function predictAndWait(p, how = () => p.click('#predict')) {
  const run = Number(await p.$eval('#plot', (s) => s.dataset.run));
  await how();
  await p.waitForFunction((r) => {
    const s = document.getElementById('plot').dataset;
    return Number(s.run) > r && (s.state === 'done' || s.state === 'error');
  }, run);
  return p.$eval('#plot', (s) => s.dataset.state);
}

await check('the page loads from GET / with its scenes and the model info', async () => {
  const res = await page.goto(`${base}/`);
  assert.equal(res.status(), 200);
  await page.waitForSelector('body[data-ready="true"]');
  const opts = await page.$$eval('#scene-select option', (o) => o.map((x) => x.value));
  assert.deepEqual(opts.filter(Boolean).sort(), ['us101-test-0.json', 'us101-test-1.json', 'us101-test-2.json']);
  await page.waitForFunction(() => /Model \S+/.test(document.getElementById('model-info').textContent));
  assert.equal(await page.inputValue('#scene-text'), sceneText);
});

const OPTS = { sampler: 'SAMPLER_DDIM', ddimSteps: 20, samples: 20, seed: 1 };
let reply = null;
await check('keyboard: Tab reaches every control in order and Enter in a field submits', async () => {
  await setOptions(page, { ...OPTS, stream: false });
  await page.focus('#tab-predict');
  const order = [];
  for (let i = 0; i < 14; i++) {
    await page.keyboard.press('Tab');
    order.push(await page.evaluate(() => document.activeElement?.id || document.activeElement?.tagName));
  }
  const want = ['scene-select', 'scene-file', 'scene-text', 'sampler', 'ddim-steps', 'samples', 'seed', 'deadline', 'stream', 'snapshot-every', 'predict'];
  assert.deepEqual(order.filter((id) => want.includes(id)).slice(0, want.length), want, `focus order: ${order.join(' ')}`);
  await page.focus('#tab-predict');
  for (const id of want.slice(0, want.indexOf('seed') + 1)) await page.keyboard.press('Tab');
  assert.equal(await page.evaluate(() => document.activeElement.id), 'seed');
  const outline = await page.evaluate(() => getComputedStyle(document.activeElement).outlineStyle + ' ' + getComputedStyle(document.activeElement).outlineWidth);
  assert.match(outline, /^solid [2-9]/, `focus style: ${outline}`);
  assert.equal(await predictAndWait(page, () => page.keyboard.press('Enter')), 'done', await page.textContent('#error'));
});

await check('the drawing holds one path per sample, five 95 % regions, the mean, the truth and every agent', async () => {
  const target = sceneJson.target_ids[0];
  assert.equal(await page.locator(`#plot g.samples[data-target="${target}"] path.sample`).count(), 20);
  assert.equal(await page.locator(`#plot g.regions[data-target="${target}"] ellipse.region`).count(), 5);
  assert.deepEqual(await page.$$eval('#plot ellipse.region', (e) => e.map((x) => Number(x.dataset.t))), [1, 2, 3, 4, 5]);
  assert.equal(await page.locator('#plot path.mean').count(), 1);
  assert.equal(await page.locator('#plot path.truth').count(), 1);
  assert.equal(await page.locator('#plot path.history').count(), 1);
  assert.equal(await page.locator('#plot path.neighbour').count(), sceneJson.agents.length - 1);
  const box = await page.locator('#plot ellipse.region[data-t="5"]').boundingBox();
  assert.ok(box && box.width > 1 && box.height > 1, `5 s region drawn: ${JSON.stringify(box)}`);
});

await check('the page sent the same request the test builds', async () => {
  assert.deepEqual(JSON.parse(await page.textContent('#request-json')), requestFor(sceneJson, OPTS));
});

await check('the numbers shown equal the JSON API\'s reply to the same request', async () => {
  const r = await post('/v1/predict', requestFor(sceneJson, OPTS));
  assert.equal(r.status, 200, r.text);
  reply = JSON.parse(r.text);
  const t = reply.targets.find((x) => x.id === sceneJson.target_ids[0]);
  assert.equal(t.samples.length, 20);
  const h = sceneJson.agents.find((a) => String(a.id) === t.id).history;
  const [ox, oy] = h.at(-1), [px, py] = h.at(-2);
  const len = Math.hypot(ox - px, oy - py), c = (ox - px) / len, s = (oy - py) / len;
  const shown = await page.$$eval('#stats tbody tr', (rows) => rows.map((r) => Object.fromEntries(
    [...r.cells].map((c) => [c.dataset.field, { text: c.textContent, value: c.dataset.value }]))));
  assert.equal(shown.length, 5);
  for (const [i, sec] of [1, 2, 3, 4, 5].entries()) {
    const st = t.steps.find((x) => Math.abs(x.t - sec) < 1e-6);
    const want = {
      meanX: st.mean.x, meanY: st.mean.y, semiMajor: st.ellipse95.semiMajor, semiMinor: st.ellipse95.semiMinor,
      alongTrackStd: st.alongTrackStd, crossTrackStd: st.crossTrackStd, distanceP50: st.distanceP50, distanceP90: st.distanceP90,
    };
    for (const [k, v] of Object.entries(want)) {
      assert.equal(shown[i][k].text, v.toFixed(2), `t=${sec} ${k}`);
      assert.equal(Number(shown[i][k].value), v, `t=${sec} ${k} (full precision)`);
    }
    const dx = st.mean.x - ox, dy = st.mean.y - oy;
    assert.equal(shown[i].ahead.text, (dx * c + dy * s).toFixed(2), `t=${sec} ahead`);
    assert.equal(shown[i].left.text, (-dx * s + dy * c).toFixed(2), `t=${sec} left`);
    assert.equal(shown[i].t.text, sec.toFixed(1));
  }
  const timings = await page.$$eval('#timings td', (c) => Object.fromEntries(c.map((x) => [x.dataset.field, x.textContent])));
  for (const k of ['queueMs', 'contextMs', 'diffusionMs', 'totalMs']) assert.match(timings[k], /^\d+\.\d\d ms$/, k);
  assert.equal(timings.modelVersion, reply.modelVersion);
  assert.equal(timings.numNeighbours, String(t.numNeighbours));
});

await page.screenshot({ path: path.join(outDir, 'web-page-1280.png'), fullPage: true });

// Visible texts under 4.5:1 against their background (WCAG AA for normal text).
async function lowContrastTexts(page) {
  return page.evaluate(() => {
    const rgb = (s) => { const m = s.match(/[\d.]+/g)?.map(Number) ?? [0, 0, 0, 0]; return { r: m[0], g: m[1], b: m[2], a: m.length > 3 ? m[3] : 1 }; };
    const lum = ({ r, g, b }) => { const f = (v) => { v /= 255; return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; }; return 0.2126 * f(r) + 0.7152 * f(g) + 0.0722 * f(b); };
    const over = (top, bottom) => ({ r: top.r * top.a + bottom.r * (1 - top.a), g: top.g * top.a + bottom.g * (1 - top.a), b: top.b * top.a + bottom.b * (1 - top.a), a: 1 });
    const background = (el) => {
      const layers = [];
      for (let e = el; e && e.nodeType === 1; e = e.parentElement) {
        const c = rgb(getComputedStyle(e).backgroundColor);
        if (c.a > 0) layers.push(c);
        if (c.a >= 1) break;
      }
      let bg = { r: 255, g: 255, b: 255, a: 1 };
      for (const c of layers.reverse()) bg = over(c, bg);
      return bg;
    };
    const out = [];
    const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
    for (let n = walker.nextNode(); n; n = walker.nextNode()) {
      if (!n.textContent.trim()) continue;
      const el = n.parentElement;
      if (!el || el.closest('[hidden], option, script, style, desc')) continue;
      const r = el.getBoundingClientRect();
      if (r.width === 0 || r.height === 0) continue;
      const cs = getComputedStyle(el);
      if (cs.visibility === 'hidden') continue;
      const isSvg = el instanceof SVGElement;
      let fg = rgb(isSvg ? cs.fill : cs.color);
      const bg = background(isSvg ? el.ownerSVGElement : el);
      fg = over(fg, bg);
      const L1 = lum(fg), L2 = lum(bg);
      const ratio = (Math.max(L1, L2) + 0.05) / (Math.min(L1, L2) + 0.05);
      if (ratio < 4.5) out.push(`${el.tagName}.${el.className?.baseVal ?? el.className} "${n.textContent.trim().slice(0, 30)}" ${ratio.toFixed(2)}`);
    }
    return out;
  });
}

await check('readable colours: every visible text is at least 4.5:1 against its background', async () => {
  assert.deepEqual(await lowContrastTexts(page), []);
});

await check('a stream animates the denoising: more than one frame, one per snapshot plus the result', async () => {
  const o = { sampler: 'SAMPLER_DDPM', ddimSteps: 20, samples: 20, seed: 3, snapshotEvery: 25 };
  await setOptions(page, { ...o, stream: true });
  assert.equal(await predictAndWait(page), 'done', await page.textContent('#error'));
  const frames = Number(await page.$eval('#plot', (s) => s.dataset.frames));
  const events = await streamEvents(requestFor(sceneJson, o));
  const snapshots = events.filter((e) => e.snapshot).length;
  assert.ok(events.at(-1).result, 'the stream ends with the result');
  assert.ok(snapshots >= 2, `server sent ${snapshots} snapshots`);
  assert.ok(frames > 1, `frames ${frames}`);
  assert.equal(frames, snapshots + 1);
  assert.equal(await page.locator('#plot path.sample').count(), 20);
  assert.equal(await page.locator('#plot ellipse.region').count(), 5);
  // The final table is the stream's result.
  const st = events.at(-1).result.targets[0].steps.find((x) => Math.abs(x.t - 5) < 1e-6);
  assert.equal(await page.textContent('#stats tbody tr[data-t="5"] td[data-field="meanX"]'), st.mean.x.toFixed(2));
  await page.screenshot({ path: path.join(outDir, 'web-page-stream.png'), fullPage: true });
});

await check('a stream shows its snapshots while it runs (an intermediate frame is on screen)', async () => {
  await setOptions(page, { sampler: 'SAMPLER_DDPM', ddimSteps: 20, samples: 20, seed: 4, stream: true, snapshotEvery: 20 });
  const run = Number(await page.$eval('#plot', (s) => s.dataset.run));
  await page.click('#predict');
  await page.waitForFunction((r) => Number(document.getElementById('plot').dataset.run) > r &&
    /denoising: \d+ iterations/.test(document.querySelector('#plot .frame-label')?.textContent ?? ''), run);
  assert.equal(await page.locator('#plot path.sample').count(), 20);
  await page.waitForFunction(() => document.getElementById('plot').dataset.state === 'done');
});

for (const [what, bad] of [['a non-finite value', 'NaN'], ['a value that is not a number ("abc")', 'abc']]) {
  await check(`a malformed scene (${what} in a history point) shows the server's message naming the field`, async () => {
    const j = JSON.parse(sceneText);
    j.agents[0].history[3][0] = bad;
    await setOptions(page, { ...OPTS, stream: false });
    await page.fill('#scene-text', JSON.stringify(j));
    assert.equal(await predictAndWait(page), 'error');
    const shown = await page.textContent('#error');
    const r = await post('/v1/predict', requestFor(j, OPTS));
    assert.equal(r.status, 400, r.text);
    const body = JSON.parse(r.text);
    assert.equal(body.code, 'INVALID_ARGUMENT');
    assert.match(body.message, /agents\[0\]\.history\[3\]/);
    assert.ok(shown.includes(body.message), `shown: ${shown}\nserver: ${body.message}`);
    assert.match(shown, /refused the request \(INVALID_ARGUMENT\)/);
    assert.ok(await page.isVisible('#error'));
    assert.deepEqual(await lowContrastTexts(page), [], 'contrast with the error shown');
  });
}

for (const stream of [false, true]) {
  await check(`a deadline that passes says so with the server's code and message (${stream ? 'stream: error event' : 'HTTP 504'})`, async () => {
    const o = { sampler: 'SAMPLER_DDPM', ddimSteps: 20, samples: 100, seed: 5, deadlineMs: 1 };
    await page.fill('#scene-text', sceneText);
    await setOptions(page, { ...o, stream, snapshotEvery: stream ? 50 : undefined });
    assert.equal(await predictAndWait(page), 'error');
    const shown = await page.textContent('#error');
    assert.match(shown, /^The deadline passed before the prediction finished \(DEADLINE_EXCEEDED\): \S/);
    const r = await fetch(`${base}/v1/predict`, { method: 'POST', body: JSON.stringify(requestFor(sceneJson, o)),
      headers: { 'Content-Type': 'application/json', 'X-Request-Timeout-Ms': '1' } });
    assert.equal(r.status, 504);
    assert.equal((await r.json()).code, 'DEADLINE_EXCEEDED');
  });
}

await check('an uploaded scene file fills the scene text and predicts', async () => {
  const f = path.join(repo, 'examples', 'scenes', 'us101-test-2.json');
  await page.setInputFiles('#scene-file', f);
  await page.waitForFunction((t) => document.getElementById('scene-text').value === t, readFileSync(f, 'utf8'));
  assert.equal(await page.inputValue('#scene-select'), '');
  await setOptions(page, { ...OPTS, stream: false });
  assert.equal(await predictAndWait(page), 'done', await page.textContent('#error'));
  assert.equal(await page.$eval('#stats', (t) => t.dataset.target), JSON.parse(readFileSync(f, 'utf8')).target_ids[0]);
  assert.equal(await page.locator('#plot path.sample').count(), 20);
});

await check('several targets: a selector picks each, and each has one path per sample and five regions', async () => {
  const j = JSON.parse(readFileSync(path.join(repo, 'examples', 'scenes', 'us101-test-1.json'), 'utf8'));
  delete j.target_ids;  // every agent with a full history is a target
  await page.fill('#scene-text', JSON.stringify(j));
  await setOptions(page, { ...OPTS, samples: 8, stream: false });
  assert.equal(await predictAndWait(page), 'done', await page.textContent('#error'));
  const r = await post('/v1/predict', requestFor(j, { ...OPTS, samples: 8 }));
  const ids = JSON.parse(r.text).targets.map((t) => t.id);
  assert.ok(ids.length >= 2, `targets: ${ids}`);
  assert.ok(await page.isVisible('#target-select'));
  assert.deepEqual(await page.$$eval('#target-select option', (o) => o.map((x) => x.value)), ids);
  for (const id of ids) {
    await page.selectOption('#target-select', id);
    await page.waitForSelector(`#plot g.samples[data-target="${id}"]`);
    assert.equal(await page.locator(`#plot g.samples[data-target="${id}"] path.sample`).count(), 8, id);
    assert.equal(await page.locator(`#plot g.regions[data-target="${id}"] ellipse.region`).count(), 5, id);
    assert.equal(await page.$eval('#stats', (t) => t.dataset.target), id);
  }
});

await check('layout at a phone width (375 px): the controls and the drawing stack, nothing overflows', async () => {
  await page.selectOption('#scene-select', SCENE_FILE);
  await page.waitForFunction((t) => document.getElementById('scene-text').value === t, sceneText);
  await setOptions(page, { ...OPTS, stream: false });
  assert.equal(await predictAndWait(page), 'done');
  await page.setViewportSize({ width: 375, height: 800 });
  await page.waitForFunction(() => document.documentElement.clientWidth === 375);
  // The drawing redraws itself narrower (bigger text) on a narrow screen.
  await page.waitForFunction(() => document.getElementById('plot').getAttribute('viewBox') === '0 0 420 380');
  assert.equal(await page.locator('#plot path.sample').count(), 20);
  assert.equal(await page.locator('#plot ellipse.region').count(), 5);
  const f = await page.locator('#predict-form').boundingBox(), p = await page.locator('#plot').boundingBox();
  assert.ok(p.y >= f.y + f.height - 1, `plot ${JSON.stringify(p)} below form ${JSON.stringify(f)}`);
  assert.ok(p.width > 300 && p.x >= 0 && p.x + p.width <= 375, `plot width ${JSON.stringify(p)}`);
  const sw = await page.evaluate(() => document.documentElement.scrollWidth);
  assert.ok(sw <= 375, `page scrolls sideways: ${sw}px`);
  await page.screenshot({ path: path.join(outDir, 'web-page-375.png'), fullPage: true });
  await page.setViewportSize({ width: 1280, height: 800 });
  await page.waitForFunction(() => document.documentElement.clientWidth === 1280);
  await page.waitForFunction(() => document.getElementById('plot').getAttribute('viewBox') === '0 0 800 440');
  const f2 = await page.locator('#predict-form').boundingBox(), p2 = await page.locator('#plot').boundingBox();
  assert.ok(p2.x >= f2.x + f2.width - 1 && p2.y < f2.y + f2.height, 'side by side at 1280 px');
  assert.ok(await page.evaluate(() => document.documentElement.scrollWidth) <= 1280);
});

await check('the metrics view charts throughput, queue depth, active rows and latency, live', async () => {
  // The page reads /metrics on its own origin. Where the HTTP listener has no such route, the
  // test serves it there from the metrics port (--metrics_address), as a reverse proxy would.
  if (!(await fetch(`${base}/metrics`)).ok) {
    if (!metricsPort) throw new Error(`GET ${base}/metrics fails and the metrics port is unknown`);
    console.log(`      (GET /metrics is not on the HTTP listener: the test proxies it from port ${metricsPort})`);
    await page.route(`${base}/metrics`, async (route) => {
      const r = await fetch(`http://127.0.0.1:${metricsPort}/metrics`);
      await route.fulfill({ status: r.status, contentType: 'text/plain', body: await r.text() });
    });
  }
  await page.focus('#tab-predict');
  await page.keyboard.press('ArrowRight');
  assert.equal(await page.evaluate(() => document.activeElement.id), 'tab-metrics');
  assert.ok(await page.isVisible('#view-metrics'));
  await page.waitForFunction(() => Number(document.getElementById('charts').dataset.polls) >= 2);
  const ids = await page.$$eval('#charts figure.chart', (f) => f.map((x) => x.dataset.metric));
  assert.deepEqual(ids, ['throughput', 'queue_depth', 'active_rows', 'latency']);
  // Load while it polls; the throughput and latency lines see it. Bounded: at most 60 requests.
  let stop = false, sent = 0;
  const load = (async () => {
    while (!stop && sent < 60) { sent++; await post('/v1/predict', requestFor(sceneJson, { ...OPTS, seed: 100 + sent })); }
  })();
  await page.waitForFunction(() => {
    const v = (m, k) => Number(document.querySelectorAll(`figure[data-metric="${m}"] output`)[k]?.dataset.value || 0);
    return v('throughput', 0) > 0 && v('throughput', 1) > 0 && v('latency', 0) > 0;
  }, null, { timeout: 60000 });
  stop = true;
  await load;
  assert.ok(await page.locator('#charts figure[data-metric="throughput"] :is(polyline, circle)').count() >= 1);
  assert.deepEqual(await lowContrastTexts(page), [], 'contrast in the metrics view');
  await page.screenshot({ path: path.join(outDir, 'web-page-metrics.png'), fullPage: true });
});

await check('no script errors in the page', () => {
  assert.deepEqual(consoleErrors.filter((e) => !/status of 400|Failed to load resource/.test(e)), []);
});

await browser.close();
stopServer();
console.log(`screenshots: ${outDir}`);
if (failures.length) console.log(`failed: ${failures.join('; ')}`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
