// The prediction drawing: SVG in the target's road frame (x metres ahead along its heading now,
// y metres to its left, origin at its position now).
import { roadFrame, wholeSeconds } from './scene.js';

const NS = 'http://www.w3.org/2000/svg';
// The drawing's size in SVG units: narrower on a narrow screen, so that its text stays legible.
function size(svg) {
  return (svg.clientWidth || 800) < 560 ? { W: 420, H: 380 } : { W: 800, H: 440 };
}
const M = { left: 52, right: 12, top: 14, bottom: 46 };
const MAX_LATERAL_EXAGGERATION = 6;

function el(name, attrs = {}, parent = null) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (parent) parent.appendChild(e);
  return e;
}

function niceStep(range, count) {
  const raw = range / Math.max(1, count);
  const p = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

class Bounds {
  constructor() { this.x0 = Infinity; this.x1 = -Infinity; this.y0 = Infinity; this.y1 = -Infinity; }
  add(p, rx = 0, ry = rx) {
    if (!Number.isFinite(p.x) || !Number.isFinite(p.y)) return;
    this.x0 = Math.min(this.x0, p.x - rx); this.x1 = Math.max(this.x1, p.x + rx);
    this.y0 = Math.min(this.y0, p.y - ry); this.y1 = Math.max(this.y1, p.y + ry);
  }
}

// What stays fixed while a stream animates: the histories, the truth and 5 s ahead at the
// target's current speed.
function sceneBounds(scene, target, frame) {
  const b = new Bounds();
  for (const a of scene.agents) for (const p of a.history) b.add(frame.toRoad(p));
  for (const p of scene.truth[target.id] ?? []) b.add(frame.toRoad(p));
  const h = target.history;
  if (h.length >= 2) {
    const v = Math.hypot(Number(h.at(-1).x) - Number(h.at(-2).x), Number(h.at(-1).y) - Number(h.at(-2).y)) / 0.2;
    b.add({ x: v * 5.2, y: 0 });
  }
  b.add({ x: 0, y: 0 }, 4);
  return b;
}

// data: {scene, targetId, samples: [[{x,y}]...] world frame, steps?: StepStatistics[] (final only),
//        frameLabel?: string}
// Returns the lateral exaggeration used (sy / sx).
export function drawPlot(svg, data) {
  const { scene, targetId } = data;
  const target = scene.agents.find((a) => a.id === targetId);
  while (svg.lastChild && svg.lastChild.nodeName !== 'desc') svg.removeChild(svg.lastChild);
  if (!target) return 1;
  const frame = roadFrame(target.history);
  const road = (p) => frame.toRoad(p);
  const { W, H } = size(svg);
  svg.setAttribute('viewBox', `0 0 ${W} ${H}`);

  const b = sceneBounds(scene, target, frame);
  const seconds = data.steps ? wholeSeconds(data.steps) : [];
  if (data.steps) {
    for (const s of data.samples ?? []) for (const p of s) b.add(road(p));
    for (const s of data.steps) b.add(road(s.mean));
    for (const s of seconds) {  // the ellipse's half-extents along the road axes
      const e = s.ellipse95 ?? { semiMajor: 0, semiMinor: 0, angle: 0 };
      const c = Math.cos(e.angle - frame.heading), n = Math.sin(e.angle - frame.heading);
      b.add(road(s.mean), Math.hypot(e.semiMajor * c, e.semiMinor * n), Math.hypot(e.semiMajor * n, e.semiMinor * c));
    }
  }
  const padX = (b.x1 - b.x0) * 0.03 + 1, padY = (b.y1 - b.y0) * 0.06 + 1;
  b.x0 -= padX; b.x1 += padX; b.y0 -= padY; b.y1 += padY;

  const pw = W - M.left - M.right, ph = H - M.top - M.bottom;
  let sx = pw / (b.x1 - b.x0);
  let sy = ph / (b.y1 - b.y0);
  if (sy >= sx) {
    sy = Math.min(sy, sx * MAX_LATERAL_EXAGGERATION);
  } else {
    sx = sy;
  }
  // Centre the content in whichever direction has room left.
  const cx = (b.x0 + b.x1) / 2, cy = (b.y0 + b.y1) / 2;
  const x0 = cx - pw / sx / 2, x1 = cx + pw / sx / 2, y0 = cy - ph / sy / 2, y1 = cy + ph / sy / 2;
  const X = (x) => M.left + (x - x0) * sx;
  const Y = (y) => M.top + (y1 - y) * sy;
  const d = (pts) => pts.map((p, i) => `${i ? 'L' : 'M'}${X(p.x).toFixed(1)},${Y(p.y).toFixed(1)}`).join('');

  // Grid and axes.
  const grid = el('g', { class: 'grid' }, svg);
  el('rect', { x: M.left, y: M.top, width: pw, height: ph, class: 'frame' }, grid);
  const stepX = niceStep(x1 - x0, W / 100), stepY = niceStep(y1 - y0, H / 75);
  for (let v = Math.ceil(x0 / stepX) * stepX; v <= x1; v += stepX) {
    el('line', { x1: X(v), x2: X(v), y1: M.top, y2: M.top + ph, class: Math.abs(v) < 1e-9 ? 'axis' : 'gridline' }, grid);
    el('text', { x: X(v), y: M.top + ph + 16, class: 'tick', 'text-anchor': 'middle' }, grid).textContent = +v.toFixed(6);
  }
  for (let v = Math.ceil(y0 / stepY) * stepY; v <= y1; v += stepY) {
    el('line', { x1: M.left, x2: M.left + pw, y1: Y(v), y2: Y(v), class: Math.abs(v) < 1e-9 ? 'axis' : 'gridline' }, grid);
    el('text', { x: M.left - 6, y: Y(v) + 4, class: 'tick', 'text-anchor': 'end' }, grid).textContent = +v.toFixed(6);
  }
  el('text', { x: M.left + pw / 2, y: H - 8, class: 'axis-label', 'text-anchor': 'middle' }, grid).textContent =
    'metres ahead (along the target\'s heading now)';
  el('text', { x: 14, y: M.top + ph / 2, class: 'axis-label', 'text-anchor': 'middle',
    transform: `rotate(-90 14 ${M.top + ph / 2})` }, grid).textContent = 'metres left';

  const clipId = `${svg.id || 'plot'}-clip`;
  const defs = el('defs', {}, svg);
  const clip = el('clipPath', { id: clipId }, defs);
  el('rect', { x: M.left, y: M.top, width: pw, height: ph }, clip);
  const g = el('g', { 'clip-path': `url(#${clipId})` }, svg);

  // Histories: other agents, then the target.
  for (const a of scene.agents) {
    if (a.id === targetId) continue;
    const pts = a.history.map(road);
    el('path', { d: d(pts), class: 'neighbour', 'data-id': a.id }, g);
    el('circle', { cx: X(pts.at(-1).x), cy: Y(pts.at(-1).y), r: 3.5, class: 'neighbour-now' }, g);
  }
  const now = { x: 0, y: 0 };
  el('path', { d: d(target.history.map(road)), class: 'history', 'data-id': targetId }, g);

  // Samples (one path each, from now), then the statistics.
  const sg = el('g', { class: 'samples', 'data-target': targetId }, g);
  for (const s of data.samples ?? []) el('path', { d: d([now, ...s.map(road)]), class: 'sample' }, sg);
  const truth = scene.truth[targetId];
  if (truth?.length) el('path', { d: d([now, ...truth.map(road)]), class: 'truth' }, g);
  if (data.steps) {
    const rg = el('g', { class: 'regions', 'data-target': targetId }, g);
    for (const s of seconds) {
      const c = road(s.mean), e = s.ellipse95 ?? { semiMajor: 0, semiMinor: 0, angle: 0 };
      const deg = ((e.angle - frame.heading) * 180) / Math.PI;
      el('ellipse', {
        cx: 0, cy: 0, rx: Math.max(e.semiMajor, 1e-6), ry: Math.max(e.semiMinor, 1e-6),
        transform: `translate(${X(c.x).toFixed(2)} ${Y(c.y).toFixed(2)}) scale(${sx.toFixed(5)} ${(-sy).toFixed(5)}) rotate(${deg.toFixed(3)})`,
        class: 'region', 'data-t': s.t, 'vector-effect': 'non-scaling-stroke',
      }, rg);
    }
    el('path', { d: d([now, ...data.steps.map((s) => road(s.mean))]), class: 'mean', 'data-target': targetId }, g);
    let lastLabel = null;
    for (const s of seconds) {
      const c = road(s.mean);
      el('circle', { cx: X(c.x), cy: Y(c.y), r: 3, class: 'mean-dot' }, g);
      // A label only where it does not run into the previous one.
      if (lastLabel && Math.hypot(X(c.x) - lastLabel.x, Y(c.y) - lastLabel.y) < 30) continue;
      el('text', { x: X(c.x), y: Y(c.y) - 8, class: 'mean-label', 'text-anchor': 'middle' }, g).textContent = `${s.t} s`;
      lastLabel = { x: X(c.x), y: Y(c.y) };
    }
  }
  el('circle', { cx: X(0), cy: Y(0), r: 5, class: 'now' }, g);
  if (data.frameLabel) {
    el('text', { x: M.left + pw - 8, y: M.top + 18, class: 'frame-label', 'text-anchor': 'end' }, svg).textContent = data.frameLabel;
  }
  return sy / sx;
}
