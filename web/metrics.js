// The metrics view: polls the server's Prometheus text (server/src/ops/metrics.cc) and draws
// the last minutes as small SVG charts.
const NS = 'http://www.w3.org/2000/svg';
export const POLL_MS = 1500;
const WINDOW_S = 300;

// Prometheus text -> Map(name -> [{labels, value}]).
export function parsePrometheus(text) {
  const out = new Map();
  for (const line of text.split('\n')) {
    if (!line || line.startsWith('#')) continue;
    const m = /^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{([^}]*)\})?\s+(\S+)/.exec(line);
    if (!m) continue;
    const labels = {};
    for (const l of (m[3] ?? '').matchAll(/([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"/g)) labels[l[1]] = l[2];
    const v = m[4] === '+Inf' ? Infinity : Number(m[4]);
    if (!out.has(m[1])) out.set(m[1], []);
    out.get(m[1]).push({ labels, value: v });
  }
  return out;
}

const sum = (m, name, pred = () => true) => (m.get(name) ?? []).filter((s) => pred(s.labels)).reduce((a, s) => a + s.value, 0);
const has = (m, name) => m.has(name);

function buckets(m, name) {
  return (m.get(`${name}_bucket`) ?? []).map((s) => ({ le: s.labels.le === '+Inf' ? Infinity : Number(s.labels.le), n: s.value }))
    .sort((a, b) => a.le - b.le);
}

// histogram_quantile over the difference of two cumulative bucket lists.
function quantile(q, now, before) {
  const d = now.map((b, i) => ({ le: b.le, n: b.n - (before[i]?.n ?? 0) }));
  const total = d.at(-1)?.n ?? 0;
  if (!(total > 0)) return NaN;
  const rank = q * total;
  let prevLe = 0, prevN = 0;
  for (const b of d) {
    if (b.n >= rank) {
      if (b.le === Infinity) return prevLe;
      return prevLe + (b.le - prevLe) * ((rank - prevN) / Math.max(b.n - prevN, 1e-12));
    }
    prevLe = b.le; prevN = b.n;
  }
  return prevLe;
}

// One chart per series: [id, title, unit, lines: [[label, class]]].
const CHARTS = [
  ['throughput', 'Throughput', '/s', [['samples/s', 'line-a'], ['requests/s', 'line-b']]],
  ['queue_depth', 'Queue depth', 'requests', [['waiting', 'line-a']]],
  ['active_rows', 'Active rows', 'rows', [['in diffusion', 'line-a']]],
  ['latency', 'Latency', 'ms', [['mean (queue + compute)', 'line-a'], ['p90 compute', 'line-b']]],
];

// Turns successive scrapes into chart points.
export class MetricsSeries {
  constructor() { this.points = []; this.prev = null; }

  add(t, m) {
    const snap = {
      t,
      samples: sum(m, 'equidiff_samples_total'),
      requests: sum(m, 'equidiff_requests_total'),
      queueDepth: sum(m, 'equidiff_queue_depth'),
      activeRows: sum(m, 'equidiff_active_rows'),
      latSum: sum(m, 'equidiff_queue_seconds_sum') + sum(m, 'equidiff_compute_seconds_sum'),
      latCount: sum(m, 'equidiff_compute_seconds_count'),
      computeBuckets: buckets(m, 'equidiff_compute_seconds'),
      known: has(m, 'equidiff_samples_total'),
    };
    const p = this.prev;
    this.prev = snap;
    const point = { t, queue_depth: [snap.queueDepth], active_rows: [snap.activeRows], throughput: [NaN, NaN], latency: [NaN, NaN] };
    if (p && t > p.t && snap.samples >= p.samples && snap.requests >= p.requests) {  // else: a restart
      const dt = (t - p.t) / 1000;
      point.throughput = [(snap.samples - p.samples) / dt, (snap.requests - p.requests) / dt];
      const dn = snap.latCount - p.latCount;
      if (dn > 0) {
        point.latency = [((snap.latSum - p.latSum) / dn) * 1000, quantile(0.9, snap.computeBuckets, p.computeBuckets) * 1000];
      }
    }
    this.points.push(point);
    while (this.points.length && this.points[0].t < t - WINDOW_S * 1000) this.points.shift();
    return snap.known;
  }
}

function svgEl(name, attrs, parent) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (parent) parent.appendChild(e);
  return e;
}

const fmt = (v) => (!Number.isFinite(v) ? '–' : Math.abs(v) >= 100 ? v.toFixed(0) : Math.abs(v) >= 10 ? v.toFixed(1) : v.toFixed(2));

export function renderCharts(container, series, nowMs) {
  if (!container.childElementCount) {
    for (const [id, title, unit, lines] of CHARTS) {
      const f = document.createElement('figure');
      f.className = 'chart';
      f.dataset.metric = id;
      const cap = document.createElement('figcaption');
      cap.innerHTML = `<span class="chart-title"></span> <span class="chart-unit"></span><span class="chart-values"></span>`;
      cap.querySelector('.chart-title').textContent = title;
      cap.querySelector('.chart-unit').textContent = `(${unit})`;
      for (const [label, cls] of lines) {
        const v = document.createElement('span');
        v.className = `value ${cls}`;
        v.innerHTML = '<span class="swatch"></span><span class="label"></span>: <output>–</output>';
        v.querySelector('.label').textContent = label;
        cap.querySelector('.chart-values').appendChild(v);
      }
      f.appendChild(cap);
      const svg = svgEl('svg', { viewBox: '0 0 320 110', role: 'img', 'aria-label': `${title} over the last ${WINDOW_S / 60} minutes` }, f);
      svg.classList.add('chart-svg');
      container.appendChild(f);
    }
  }
  const pts = series.points;
  for (const [id, , , lines] of CHARTS) {
    const f = container.querySelector(`figure[data-metric="${id}"]`);
    const svg = f.querySelector('svg');
    svg.replaceChildren();
    const L = 34, R = 4, T = 6, B = 18, w = 320 - L - R, h = 110 - T - B;
    let max = 0;
    for (const p of pts) for (const v of p[id]) if (Number.isFinite(v)) max = Math.max(max, v);
    max = max > 0 ? max * 1.1 : 1;
    // The time axis grows with the data, from 30 s to the whole window.
    const span = Math.min(WINDOW_S * 1000, Math.max(30000, nowMs - (pts[0]?.t ?? nowMs)));
    const X = (t) => L + w * (1 - (nowMs - t) / span);
    const Y = (v) => T + h * (1 - v / max);
    svgEl('rect', { x: L, y: T, width: w, height: h, class: 'frame' }, svg);
    svgEl('text', { x: L - 4, y: T + 8, class: 'tick', 'text-anchor': 'end' }, svg).textContent = fmt(max);
    svgEl('text', { x: L - 4, y: T + h, class: 'tick', 'text-anchor': 'end' }, svg).textContent = '0';
    svgEl('text', { x: L, y: 110 - 4, class: 'tick' }, svg).textContent =
      span >= 120000 ? `−${(span / 60000).toFixed(1)} min` : `−${Math.round(span / 1000)} s`;
    svgEl('text', { x: L + w, y: 110 - 4, class: 'tick', 'text-anchor': 'end' }, svg).textContent = 'now';
    lines.forEach(([, cls], k) => {
      const segs = [];
      let cur = [];
      for (const p of pts) {
        const v = p[id][k];
        if (Number.isFinite(v)) cur.push(`${X(p.t).toFixed(1)},${Y(v).toFixed(1)}`);
        else if (cur.length) { segs.push(cur); cur = []; }
      }
      if (cur.length) segs.push(cur);
      for (const s of segs) {
        if (s.length === 1) {  // a lone point: a dot
          const [x, y] = s[0].split(',');
          svgEl('circle', { cx: x, cy: y, r: 1.8, class: `dot ${cls}` }, svg);
        } else {
          svgEl('polyline', { points: s.join(' '), class: `series ${cls}` }, svg);
        }
      }
      const last = pts.at(-1)?.[id][k];
      const out = f.querySelectorAll('output')[k];
      out.textContent = fmt(last);
      out.dataset.value = Number.isFinite(last) ? String(last) : '';
    });
    f.dataset.points = String(pts.length);
  }
}
