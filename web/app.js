// The page's controller: scenes, the prediction (POST /v1/predict or /v1/predict:stream), the
// drawing and tables, and the metrics view. docs/web-page.md says what it shows.
import { SceneError, parseScene, buildRequest, roadFrame, wholeSeconds, STAT_COLUMNS, describeError, readEvents } from './scene.js';
import { drawPlot } from './plot.js';
import { MetricsSeries, renderCharts, parsePrometheus, POLL_MS } from './metrics.js';

const $ = (id) => document.getElementById(id);
const svg = $('plot');
const MIN_FRAME_MS = 60;  // a stream's snapshots are shown at least this long each

let lastScene = null;   // the parsed scene of the latest prediction
let lastReply = null;   // its PredictResponse
let running = null;     // AbortController of the prediction in flight

function setStatus(text) { $('status').textContent = text; }
function showError(text) {
  const e = $('error');
  e.textContent = text;
  e.hidden = !text;
}

// ---- scenes ----

async function loadSceneList() {
  const sel = $('scene-select');
  try {
    const r = await fetch('/web/scenes/index.json');
    if (!r.ok) throw new Error(`HTTP ${r.status}`);
    for (const s of await r.json()) sel.add(new Option(s.label, s.file));
  } catch (e) {
    setStatus(`Example scenes not available (${e.message}): paste or upload one.`);
  }
  sel.add(new Option('Pasted or uploaded (the text below)', ''));
  const want = new URLSearchParams(location.search).get('scene');
  if (want && [...sel.options].some((o) => o.value === `${want}.json`)) sel.value = `${want}.json`;
  if (sel.value) await loadExample(sel.value);
}

async function loadExample(file) {
  if (!file) return;
  const r = await fetch(`/web/scenes/${encodeURIComponent(file)}`);
  if (!r.ok) { showError(`Cannot load scene ${file}: HTTP ${r.status}`); return; }
  $('scene-text').value = await r.text();
}

$('scene-select').addEventListener('change', (e) => {
  if (e.target.value) $('scene-file').value = '';
  loadExample(e.target.value);
});
$('scene-file').addEventListener('change', async (e) => {
  const f = e.target.files?.[0];
  if (!f) return;
  $('scene-text').value = await f.text();
  $('scene-select').value = '';
});
$('scene-text').addEventListener('input', () => { $('scene-select').value = ''; });

// ---- model info ----

async function loadModelInfo() {
  try {
    const r = await fetch('/v1/model');
    if (!r.ok) throw new Error(describeError(r.status, await r.text()));
    const m = await r.json();
    $('model-info').textContent = `Model ${m.modelVersion ?? '?'} · ${m.precision ?? ''} ${m.kernelIsa ?? ''} · up to ${m.maxSamples ?? '?'} samples`;
    if (m.maxSamples) $('samples').max = String(m.maxSamples);
  } catch (e) {
    $('model-info').textContent = `Model: not reachable (${e.message})`;
  }
}

// ---- prediction ----

function intField(id, lo, hi, name) {
  const raw = $(id).value.trim();
  const v = Number(raw);
  if (raw === '' || !Number.isInteger(v) || v < lo || v > hi) throw new SceneError(`${name} must be a whole number from ${lo} to ${hi}`);
  return v;
}

function readOptions() {
  const sampler = $('sampler').value;
  const ddimSteps = intField('ddim-steps', 2, 200, 'DDIM steps');
  const samples = intField('samples', 1, Number($('samples').max) || 100, 'Samples per target');
  const seedRaw = $('seed').value.trim();
  if (!/^\d{1,20}$/.test(seedRaw)) throw new SceneError('Seed must be a whole number ≥ 0');
  const opts = { sampler, ddimSteps, samples, seed: seedRaw };
  // Sent as the HTTP API's X-Request-Timeout-Ms header, not in the body.
  opts.deadlineMs = $('deadline').value.trim() === '' ? 0 : intField('deadline', 1, 3600000, 'Deadline');
  if ($('stream').checked) {
    const iters = sampler === 'SAMPLER_DDIM' ? ddimSteps : 200;
    opts.snapshotEvery = $('snapshot-every').value.trim() === ''
      ? Math.max(1, Math.round(iters / 10))
      : intField('snapshot-every', 1, 200, 'Snapshot every');
  }
  return opts;
}

function targetIdsOf(reply, scene) {
  const ids = (reply?.targets ?? []).map((t) => t.id);
  if (ids.length) return ids;
  if (scene.targetIds.length) return scene.targetIds;
  return scene.agents.filter((a) => a.history.length >= 15).map((a) => a.id);
}

function fillTargetSelect(ids) {
  const sel = $('target-select');
  const keep = sel.value;
  sel.replaceChildren(...ids.map((id) => new Option(`Vehicle ${id}`, id)));
  if (ids.includes(keep)) sel.value = keep;
  sel.hidden = $('target-label').hidden = ids.length < 2;
}

function noteScale(k) {
  $('scale-note').textContent = k > 1.05
    ? `The lateral (left) axis is drawn ${k.toFixed(1)}× the scale of the ahead axis; the 95 % regions are shown in the same scaled frame.`
    : 'Both axes at the same scale.';
}

function countFrame(state) {
  svg.dataset.frames = String(Number(svg.dataset.frames) + 1);
  if (state) svg.dataset.state = state;
}

function drawFinal() {
  if (!lastReply || !lastScene) return;
  const id = $('target-select').value;
  const t = lastReply.targets.find((x) => x.id === id) ?? lastReply.targets[0];
  if (!t) return;
  const k = drawPlot(svg, { scene: lastScene, targetId: t.id, samples: (t.samples ?? []).map((s) => s.points), steps: t.steps });
  noteScale(k);
  fillStats(t);
}

function fillStats(t) {
  const target = lastScene.agents.find((a) => a.id === t.id);
  const frame = roadFrame(target.history);
  const body = $('stats').tBodies[0];
  body.replaceChildren();
  for (const s of wholeSeconds(t.steps)) {
    const tr = body.insertRow();
    tr.dataset.t = String(s.t);
    STAT_COLUMNS.forEach(([name, get, digits], i) => {
      const v = get(s, frame);
      const cell = i === 0 ? document.createElement('th') : document.createElement('td');
      if (i === 0) cell.scope = 'row';
      cell.dataset.field = name;
      cell.dataset.value = String(v);
      cell.textContent = v.toFixed(digits);
      tr.appendChild(cell);
    });
  }
  $('stats').dataset.target = t.id;
  const tm = lastReply.timings ?? {};
  const rows = [
    ['Queue', tm.queueMs, 'ms', 'queueMs'],
    ['Context encoder', tm.contextMs, 'ms', 'contextMs'],
    ['Diffusion', tm.diffusionMs, 'ms', 'diffusionMs'],
    ['Total (server)', tm.totalMs, 'ms', 'totalMs'],
    ['Round trip (browser)', lastReply.roundTripMs, 'ms', 'roundTripMs'],
    ['Neighbours used', t.numNeighbours ?? 0, '', 'numNeighbours'],
    ['Samples', (t.samples ?? []).length, '', 'samples'],
    ['Model', lastReply.modelVersion ?? '', '', 'modelVersion'],
  ];
  for (const a of lastReply.ignoredAgents ?? []) rows.push([`Ignored ${a.id}`, a.reason, '', 'ignored']);
  const tb = $('timings').tBodies[0];
  tb.replaceChildren();
  for (const [label, v, unit, field] of rows) {
    const tr = tb.insertRow();
    const th = document.createElement('th');
    th.scope = 'row';
    th.textContent = label;
    tr.appendChild(th);
    const td = tr.insertCell();
    td.dataset.field = field;
    td.textContent = typeof v === 'number' ? `${unit === 'ms' ? v.toFixed(2) : v}${unit ? ` ${unit}` : ''}` : String(v ?? '');
  }
}

async function errorFrom(res) {
  const text = await res.text();
  return describeError(res.status, text);
}

// Plays a stream's snapshots no faster than MIN_FRAME_MS each, in arrival order.
class Player {
  constructor() { this.queue = []; this.running = false; this.done = null; this.last = 0; }
  push(item) {
    this.queue.push(item);
    if (!this.running) {
      this.running = true;
      this.done = this.run();
    }
  }
  async run() {
    await null;  // never finish inside push(): `done` is assigned first
    while (this.queue.length) {
      const wait = this.last + MIN_FRAME_MS - performance.now();
      if (wait > 0) await new Promise((r) => setTimeout(r, wait));
      this.queue.shift()();
      this.last = performance.now();
    }
    this.running = false;  // in the same task as the loop's last check: no push falls between
  }
  async drain() { while (this.running) await this.done; }
}

async function predict() {
  if (running) running.abort();
  const ctrl = new AbortController();
  running = ctrl;
  svg.dataset.run = String(Number(svg.dataset.run ?? 0) + 1);  // which prediction data-state is about
  showError('');
  let scene, opts;
  try {
    scene = parseScene($('scene-text').value);
    opts = readOptions();
  } catch (e) {
    if (!(e instanceof SceneError)) throw e;
    showError(`Scene or settings: ${e.message}`);
    svg.dataset.state = 'error';
    running = null;
    return;
  }
  const req = buildRequest(scene, opts);
  $('request-json').textContent = JSON.stringify(req);
  svg.dataset.frames = '0';
  svg.dataset.state = 'running';
  const stream = opts.snapshotEvery !== undefined;
  setStatus(stream ? 'Streaming the denoising…' : 'Predicting…');
  const t0 = performance.now();
  try {
    const res = await fetch(stream ? '/v1/predict:stream' : '/v1/predict', {
      method: 'POST',
      headers: {
        'Content-Type': 'application/json', Accept: stream ? 'text/event-stream' : 'application/json',
        ...(opts.deadlineMs ? { 'X-Request-Timeout-Ms': String(opts.deadlineMs) } : {}),
      },
      body: JSON.stringify(req),
      signal: ctrl.signal,
    });
    if (!res.ok) throw new Error(await errorFrom(res));
    let reply = null;
    if (stream) {
      const ids = scene.targetIds.length ? scene.targetIds : targetIdsOf(null, scene);
      fillTargetSelect(ids);
      const player = new Player();
      let streamError = null;
      await readEvents(res.body, (ev, name) => {
        if (name === 'error' || (!ev.snapshot && !ev.result)) {
          streamError = describeError(0, ev);
        } else if (ev.snapshot) {
          const snap = ev.snapshot;
          player.push(() => {
            if (ctrl.signal.aborted) return;  // a newer prediction owns the drawing
            const id = $('target-select').value || ids[0];
            const t = (snap.targets ?? []).find((x) => x.id === id) ?? snap.targets?.[0];
            if (!t) return;
            const k = drawPlot(svg, {
              scene, targetId: t.id, samples: (t.samples ?? []).map((s) => s.points),
              frameLabel: `denoising: ${snap.iteration ?? 0} iterations`,
            });
            noteScale(k);
            countFrame();
            setStatus(`Denoising: ${snap.iteration ?? 0} iterations done…`);
          });
        } else {
          reply = ev.result;
        }
      });
      await player.drain();
      if (ctrl.signal.aborted) return;
      if (streamError) throw new Error(streamError);
      if (!reply) throw new Error('the stream ended without a result');
    } else {
      reply = await res.json();
    }
    if (ctrl.signal.aborted) return;
    reply.roundTripMs = performance.now() - t0;
    lastScene = scene;
    lastReply = reply;
    fillTargetSelect(targetIdsOf(reply, scene));
    drawFinal();
    countFrame('done');
    const n = reply.targets.length;
    setStatus(`Done: ${n} target${n === 1 ? '' : 's'}, ${opts.samples} samples each, ${reply.timings?.totalMs?.toFixed(1) ?? '?'} ms on the server.`);
  } catch (e) {
    if (ctrl.signal.aborted) return;  // replaced by a newer prediction
    showError(e.name === 'TypeError' ? `Cannot reach the server (${e.message})` : e.message);
    setStatus('');
    svg.dataset.state = 'error';
  } finally {
    if (running === ctrl) running = null;
  }
}

$('predict-form').addEventListener('submit', (e) => {
  e.preventDefault();
  predict();
});
// Enter in the scene text adds a line; Ctrl+Enter (or Cmd+Enter) predicts from there too.
$('scene-text').addEventListener('keydown', (e) => {
  if (e.key === 'Enter' && (e.ctrlKey || e.metaKey)) { e.preventDefault(); predict(); }
});
$('target-select').addEventListener('change', drawFinal);
// The drawing picks its size from its width (plot.js): redraw when that changes sides of 560 px.
let wide = null;
new ResizeObserver(() => {
  const w = svg.clientWidth >= 560;
  if (wide !== null && w !== wide && svg.dataset.state === 'done') drawFinal();
  wide = w;
}).observe(svg);

// ---- tabs ----

const tabs = [$('tab-predict'), $('tab-metrics')];
function selectTab(tab, focus) {
  for (const t of tabs) {
    const on = t === tab;
    t.setAttribute('aria-selected', String(on));
    t.tabIndex = on ? 0 : -1;
    $(t.getAttribute('aria-controls')).hidden = !on;
  }
  if (focus) tab.focus();
  if (tab.id === 'tab-metrics') startMetrics(); else stopMetrics();
  history.replaceState(null, '', tab.id === 'tab-metrics' ? '#metrics' : '#predict');
}
tabs.forEach((t, i) => {
  t.addEventListener('click', () => selectTab(t, false));
  t.addEventListener('keydown', (e) => {
    const k = { ArrowRight: 1, ArrowLeft: -1 }[e.key];
    if (k) { e.preventDefault(); selectTab(tabs[(i + k + tabs.length) % tabs.length], true); }
    if (e.key === 'Home') { e.preventDefault(); selectTab(tabs[0], true); }
    if (e.key === 'End') { e.preventDefault(); selectTab(tabs.at(-1), true); }
  });
});

// ---- metrics ----

const series = new MetricsSeries();
let metricsTimer = null;
let metricsUrl = new URLSearchParams(location.search).get('metrics') || '/metrics';
$('metrics-url').value = metricsUrl;

let metricsOn = false, metricsInFlight = false;
async function pollMetrics() {
  metricsTimer = null;
  metricsInFlight = true;
  const charts = $('charts');
  try {
    const r = await fetch(metricsUrl, { cache: 'no-store' });
    if (!r.ok) throw new Error(`HTTP ${r.status}`);
    const known = series.add(Date.now(), parsePrometheus(await r.text()));
    if (!known) throw new Error('no equidiff_* metrics in the reply');
    renderCharts(charts, series, Date.now());
    charts.dataset.polls = String(Number(charts.dataset.polls) + 1);
    $('metrics-status').textContent = `Live from ${metricsUrl}, every ${POLL_MS / 1000} s; the last 5 minutes.`;
  } catch (e) {
    $('metrics-status').textContent = `Cannot read metrics from ${metricsUrl} (${e.message}). ` +
      'Enter the URL of the server\'s /metrics (--metrics_address): from another origin it must allow cross-origin reads.';
  } finally {
    metricsInFlight = false;
  }
  if (metricsOn && metricsTimer === null) metricsTimer = setTimeout(pollMetrics, POLL_MS);
}
function startMetrics() {
  metricsOn = true;
  if (!metricsInFlight && metricsTimer === null) pollMetrics();
}
function stopMetrics() {
  metricsOn = false;
  if (metricsTimer !== null) { clearTimeout(metricsTimer); metricsTimer = null; }
}
$('metrics-form').addEventListener('submit', (e) => {
  e.preventDefault();
  metricsUrl = $('metrics-url').value.trim() || '/metrics';
  series.points = [];
  series.prev = null;
  $('charts').dataset.polls = '0';
  stopMetrics();
  startMetrics();
});

// ---- start ----

loadModelInfo();
loadSceneList().then(() => { document.body.dataset.ready = 'true'; });
if (location.hash === '#metrics') selectTab($('tab-metrics'), false);
