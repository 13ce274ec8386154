// Scenes and requests, without the DOM (also imported by tests/browser/web_page_test.mjs).
//
// A scene is the client's scene file (client/src/scene_json.h):
//   {"agents": [{"id": "7", "history": [[x, y], ...]}], "target_ids": ["7"], "truth": {"7": [[x, y], ...]}}
// A PredictRequest in protobuf's JSON mapping ({"agents": [{"id", "history": [{"x", "y"}]}], "targetIds"})
// is taken too. Coordinates are passed to the server as they are written (a string stays a string),
// so that the server, not the page, judges a bad value and names its field.

export class SceneError extends Error {}

function point(p, field) {
  if (Array.isArray(p)) {
    if (p.length !== 2) throw new SceneError(`${field} must be [x, y] (two values)`);
    return { x: p[0], y: p[1] };
  }
  if (p !== null && typeof p === 'object' && 'x' in p && 'y' in p) return { x: p.x, y: p.y };
  throw new SceneError(`${field} must be [x, y] or {"x": .., "y": ..}`);
}

function points(list, field) {
  if (!Array.isArray(list)) throw new SceneError(`${field} must be an array of [x, y] points`);
  return list.map((p, i) => point(p, `${field}[${i}]`));
}

// Text -> {agents: [{id, history: [{x, y}]}], targetIds: [...], truth: {id: [{x, y}]}}.
export function parseScene(text) {
  let j;
  try {
    j = JSON.parse(text);
  } catch (e) {
    throw new SceneError(`the scene is not valid JSON (${e.message})`);
  }
  if (j === null || typeof j !== 'object' || Array.isArray(j)) throw new SceneError('the scene must be a JSON object');
  if (!Array.isArray(j.agents) || j.agents.length === 0) throw new SceneError("the scene needs a non-empty 'agents' array");
  const agents = j.agents.map((a, i) => {
    const f = `agents[${i}]`;
    if (a === null || typeof a !== 'object') throw new SceneError(`${f} must be an object`);
    if (typeof a.id !== 'string' && !Number.isInteger(a.id)) throw new SceneError(`${f}.id must be a string or an integer`);
    if (!('history' in a)) throw new SceneError(`${f}.history is missing`);
    return { id: String(a.id), history: points(a.history, `${f}.history`) };
  });
  const ids = j.target_ids ?? j.targetIds ?? [];
  if (!Array.isArray(ids)) throw new SceneError('target_ids must be an array');
  const targetIds = ids.map((id, i) => {
    if (typeof id !== 'string') throw new SceneError(`target_ids[${i}] must be a string`);
    return id;
  });
  const truth = {};
  if (j.truth !== undefined) {
    if (j.truth === null || typeof j.truth !== 'object' || Array.isArray(j.truth))
      throw new SceneError('truth must be an object of id -> points');
    for (const [id, pts] of Object.entries(j.truth)) truth[id] = points(pts, `truth.${id}`);
  }
  return { agents, targetIds, truth };
}

// The PredictRequest (canonical JSON: lowerCamelCase, 64-bit seed as a string).
// opts: {sampler: 'SAMPLER_DDIM' | 'SAMPLER_DDPM', ddimSteps, samples, seed, snapshotEvery?}
export function buildRequest(scene, opts) {
  const req = {
    agents: scene.agents.map((a) => ({ id: a.id, history: a.history.map((p) => ({ x: p.x, y: p.y })) })),
    targetIds: scene.targetIds,
    samplesPerTarget: opts.samples,
    seed: String(opts.seed),
    sampler: opts.sampler,
    ddimSteps: opts.ddimSteps,
    returnSamples: true,
  };
  if (opts.snapshotEvery !== undefined) req.snapshotEvery = opts.snapshotEvery;
  return req;
}

// The road frame of an agent now: origin at its last position, +x along its last displacement
// (the server's heading: the world x axis when it has not moved), +y to its left.
export function roadFrame(history) {
  const n = history.length;
  const o = { x: Number(history[n - 1].x), y: Number(history[n - 1].y) };
  let c = 1, s = 0;
  if (n >= 2) {
    const dx = o.x - Number(history[n - 2].x), dy = o.y - Number(history[n - 2].y);
    const len = Math.hypot(dx, dy);
    if (len > 1e-9) { c = dx / len; s = dy / len; }
  }
  return {
    origin: o,
    heading: Math.atan2(s, c),
    toRoad(p) {
      const dx = Number(p.x) - o.x, dy = Number(p.y) - o.y;
      return { x: dx * c + dy * s, y: -dx * s + dy * c };
    },
  };
}

// The steps at t = 1, 2, 3, 4, 5 s of a TargetPrediction.
export function wholeSeconds(steps) {
  return [1, 2, 3, 4, 5].map((t) => steps.find((s) => Math.abs(s.t - t) < 1e-6)).filter(Boolean);
}

// The numbers the statistics table shows for one step, as the page formats them.
export const STAT_COLUMNS = [
  ['t', (s) => s.t, 1],
  ['meanX', (s) => s.mean.x, 2],
  ['meanY', (s) => s.mean.y, 2],
  ['ahead', (s, f) => f.toRoad(s.mean).x, 2],
  ['left', (s, f) => f.toRoad(s.mean).y, 2],
  ['semiMajor', (s) => s.ellipse95?.semiMajor ?? 0, 2],
  ['semiMinor', (s) => s.ellipse95?.semiMinor ?? 0, 2],
  ['alongTrackStd', (s) => s.alongTrackStd ?? 0, 2],
  ['crossTrackStd', (s) => s.crossTrackStd ?? 0, 2],
  ['distanceP50', (s) => s.distanceP50 ?? 0, 2],
  ['distanceP90', (s) => s.distanceP90 ?? 0, 2],
];

// A server error body {"code", "message"} (or anything else) as one line for the user. `status`
// is the HTTP status (0 for an error event inside a stream: the code says what happened).
const BY_CODE = {
  INVALID_ARGUMENT: 400, FAILED_PRECONDITION: 400, OUT_OF_RANGE: 400,
  RESOURCE_EXHAUSTED: 429, UNAVAILABLE: 503, DEADLINE_EXCEEDED: 504,
};
export function describeError(status, body) {
  let code = '', message = '';
  try {
    const j = typeof body === 'string' ? JSON.parse(body) : body;
    code = j.code ?? j.error?.code ?? '';
    message = j.message ?? j.error?.message ?? '';
  } catch {
    message = String(body ?? '').trim();
  }
  if (typeof code === 'number') code = String(code);
  const kind = status || BY_CODE[code] || 0;
  const what = {
    400: 'The server refused the request',
    413: 'The request is too large for the server',
    429: 'The server is overloaded: try again later',
    503: 'The server is not serving (starting or shutting down)',
    504: 'The deadline passed before the prediction finished',
  }[kind] ?? (status ? `HTTP ${status}` : 'The prediction failed');
  return `${what}${code ? ` (${code})` : ''}: ${message || 'no message'}`;
}

// Server-sent events from a fetch body: calls onEvent(json, eventName) for each event with data
// (eventName '' when the event has no `event:` line; the server names its errors "error").
export async function readEvents(body, onEvent) {
  const reader = body.getReader();
  const decoder = new TextDecoder();
  let buf = '';
  const flush = (block) => {
    const lines = block.split(/\r?\n/);
    const data = lines.filter((l) => l.startsWith('data:')).map((l) => l.slice(5).replace(/^ /, ''));
    const name = lines.find((l) => l.startsWith('event:'))?.slice(6).trim() ?? '';
    if (data.length) onEvent(JSON.parse(data.join('\n')), name);
  };
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buf += decoder.decode(value, { stream: true });
    let m;
    while ((m = /\r?\n\r?\n/.exec(buf))) {
      flush(buf.slice(0, m.index));
      buf = buf.slice(m.index + m[0].length);
    }
  }
  buf += decoder.decode();
  if (buf.trim()) flush(buf);
}
