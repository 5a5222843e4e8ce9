// primereach view — the page's front-end (bundled with three.js by esbuild into the page).
//
// Reads the data from <script id="pr-data"> (format "primereach-view 2", see viewer/view_page.hpp),
// lists the sequences (filters, sortable columns) and, for the chosen one, plays every method's
// 22-joint skeleton in a three.js scene with the target, the recorded gaze ray, the joint-derived
// head ray, a timeline with the prime frame and each method's reach moment, and its metrics.
// Motion stays packed (base64 of zlib) until a sequence is chosen; only that sequence is inflated
// (DecompressionStream, built into the browser) and decoded, and the next one in the list ahead.
//
// Automation (tests, users' scripts): window.primereach = { ready, readyMs, timings, sequences(),
// select(id), setFrame(k), state(), joints(methodIndexOrName, frame), steps(), setOverlay(on),
// setPlaying(on) }. select(id) is async: its promise resolves (true) once the sequence is decoded
// and drawn. setFrame and the rest draw synchronously, so the canvas shows the new state when
// they return. ready turns true once the list is built and the first sequence drawn.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

// HumanML3D's kinematic tree (nodes/motion/motion.cpp kParents).
const PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19];
const HEAD = 15;
const J = 22;
const COLORS = ['#f1f3f5', '#ff6b6b', '#4dabf7', '#69db7c', '#da77f2', '#ff922b', '#22b8cf', '#a9e34b', '#f783ac'];
const GAZE_COLOR = '#ffe066';
const SPEEDS = [0.25, 0.5, 1, 2, 4];
const METRICS = [
  { key: 'prime_success', label: 'Prime ✓', kind: 'bool', good: 1 },
  { key: 'reach_success', label: 'Reach ✓', kind: 'bool', good: 1 },
  { key: 'loc_err', label: 'Loc Err', kind: 'bool', good: 0 },
  { key: 'goal_mpjpe', label: 'Goal MPJPE', kind: 'num' },
  { key: 'mpjpe', label: 'MPJPE', kind: 'num' },
  { key: 'foot_skating', label: 'Foot skat.', kind: 'num' },
  { key: 'max_joint_jump', label: 'Max jump (ours)', kind: 'num' },
  { key: 'flip_frames', label: 'Flip frames (ours)', kind: 'count' },
];

const $ = (id) => document.getElementById(id);
const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' })[c]);

function b64bytes(s) {
  if (Uint8Array.fromBase64) return Uint8Array.fromBase64(s);
  const bin = atob(s);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; ++i) out[i] = bin.charCodeAt(i);
  return out;
}
// A packed block (view_page.hpp: base64, zlib, residual byte planes) → Int16Array [n*channels],
// frame-major: the residuals undone with the same mod 2¹⁶ prediction, so the values are exact.
async function unpack(s, channels, n) {
  const ds = new DecompressionStream('deflate');
  const w = ds.writable.getWriter();
  w.write(b64bytes(s));
  w.close();
  const u = new Uint8Array(await new Response(ds.readable).arrayBuffer());
  const count = n * channels;
  if (u.length !== 2 * count) throw new Error(`packed block: ${u.length} bytes, expected ${2 * count}`);
  const out = new Int16Array(count);
  for (let c = 0, i = 0; c < channels; ++c) {
    let v1 = 0, v2 = 0;  // v_{t−1}, v_{t−2}
    for (let t = 0; t < n; ++t, ++i) {
      const pred = t === 0 ? 0 : t === 1 ? v1 : 2 * v1 - v2;
      const v = (pred + (u[i] | (u[count + i] << 8))) & 0xffff;
      out[t * channels + c] = v;  // Int16Array stores it mod 2¹⁶: the signed value
      v2 = v1; v1 = v;
    }
  }
  return out;
}
const MOTION_CHANNELS = J * 3 + 3;  // per frame: the 66 joint values, then the head ray
// A method's packed motion → joints Float64Array [N*22*3] (offset + (q + 32767)·step per axis) and
// head rays Float32Array [N*3] (q/32767, NaN where the sentinel −32768 is).
async function decodeMotion(entry, n) {
  const q = await unpack(entry.motion, MOTION_CHANNELS, n);
  const joints = new Float64Array(n * J * 3), head = new Float32Array(n * 3);
  const o = entry.offset, st = entry.step;
  for (let t = 0; t < n; ++t) {
    const b = t * MOTION_CHANNELS;
    for (let k = 0; k < J * 3; ++k) joints[t * J * 3 + k] = o[k % 3] + (q[b + k] + 32767) * st[k % 3];
    for (let a = 0; a < 3; ++a) { const v = q[b + J * 3 + a]; head[3 * t + a] = v === -32768 ? NaN : v / 32767; }
  }
  return { joints, head };
}
async function decodeUnits(s, n) {
  const q = await unpack(s, 3, n);
  const out = new Float32Array(n * 3);
  for (let i = 0; i < 3 * n; ++i) out[i] = q[i] === -32768 ? NaN : q[i] / 32767;
  return out;
}

function fmtMetric(m, v) {
  if (v === null || v === undefined) return '--';
  if (m.kind === 'bool') return v ? 'yes' : 'no';
  if (m.kind === 'count') return String(v);
  return v.toFixed(3);
}
function metricClass(m, v) {
  if (m.kind !== 'bool' || v === null || v === undefined) return 'num';
  return v === m.good ? 'yes' : 'no';
}

// The script runs before the parser reaches the data (page.html): the WebGL context is created
// while the rest of the file is read; start() reads the data once the document is parsed.
const timings = { script_start: performance.now() };
let data = null, methods = [], fps = 20;

// ---------------------------------------------------------------- the list
const ui = {
  filters: { dataset: '', action: '', split: '' },
  method: 0,  // whose metrics the list shows (and who must be present); the first prediction
  sortKey: 'id',
  sortDir: 1,
  visible: [],  // the filtered, sorted sequences; only the rows near the scrolled-to place are in the DOM
  window: [0, 0],
  rowHeight: 22,  // measured once the first row is laid out
};

function fillSelect(sel, values, labels, any) {
  sel.innerHTML = (any ? '<option value="">all</option>' : '') +
    values.map((v, i) => `<option value="${esc(v)}">${esc(labels ? labels[i] : v)}</option>`).join('');
}
function distinct(key) { return [...new Set(data.sequences.map((s) => s[key]))].sort(); }

function entryOf(seq, mi) {
  for (const e of seq.methods) if (e.m === mi) return e;
  return null;
}

const COLUMNS = [
  { key: 'id', label: 'id', get: (s) => s.id },
  { key: 'dataset', label: 'dataset', get: (s) => s.dataset },
  { key: 'action', label: 'action', get: (s) => s.action },
  { key: 'split', label: 'split', get: (s) => s.split },
  { key: 'n_frames', label: 'N', get: (s) => s.n_frames, num: true },
  ...METRICS.map((m) => ({ key: m.key, label: m.label, metric: m, num: true,
    get: (s) => { const e = entryOf(s, ui.method); return e ? e.metrics[m.key] : null; } })),
  { key: 'reach', label: 'reach', num: true, get: (s) => { const e = entryOf(s, ui.method); return e ? e.reach : null; } },
];

function renderHead() {
  $('list').tHead.innerHTML = '<tr>' + COLUMNS.map((c) =>
    `<th data-key="${c.key}"${c.key === ui.sortKey ? ` data-sort="${ui.sortDir > 0 ? 'asc' : 'desc'}"` : ''}` +
    ` title="sort by ${esc(c.label)}">${esc(c.label)}</th>`).join('') + '</tr>';
}

function renderList() {
  const f = ui.filters;
  const col = COLUMNS.find((c) => c.key === ui.sortKey) || COLUMNS[0];
  const rows = data.sequences.filter((s) => (!f.dataset || s.dataset === f.dataset) &&
    (!f.action || s.action === f.action) && (!f.split || s.split === f.split) && entryOf(s, ui.method));
  rows.sort((a, b) => {
    const x = col.get(a), y = col.get(b);
    if (x === y) return a.id < b.id ? -1 : a.id > b.id ? 1 : 0;
    if (x === null || x === undefined) return 1;  // missing values last, either way
    if (y === null || y === undefined) return -1;
    return (x < y ? -1 : 1) * ui.sortDir;
  });
  ui.visible = rows;
  renderRows(true);
  $('count').textContent = `${rows.length} of ${data.sequences.length} sequences · metrics of ${methods[ui.method].name}` +
    ` · from ${data.metrics_from === 'computed' ? 'this page\'s evaluation' : data.metrics_from}`;
  renderHead();
}

function rowHtml(s) {
  const cells = COLUMNS.map((c) => {
    const v = c.get(s);
    if (c.metric) return `<td class="${metricClass(c.metric, v)}">${fmtMetric(c.metric, v)}</td>`;
    if (c.key === 'reach') return `<td class="num">${v === null ? '--' : v < 0 ? 'none' : v}</td>`;
    return `<td${c.num ? ' class="num"' : ''}>${esc(v)}</td>`;
  });
  return `<tr data-id="${esc(s.id)}"${current && current.seq.id === s.id ? ' class="chosen"' : ''}>${cells.join('')}</tr>`;
}

// The list is virtual: the rows around the scrolled-to place (a screen and ROWS_AROUND either side)
// are in the table, between two empty rows as tall as the rest, so a thousand sequences cost what
// a hundred do to lay out.
const ROWS_AROUND = 40;
function renderRows(force) {
  const wrap = $('list-wrap'), n = ui.visible.length, h = ui.rowHeight;
  const top = wrap.scrollTop, height = wrap.clientHeight || 800;
  const first = Math.max(0, Math.min(n, Math.floor(top / h) - ROWS_AROUND));
  const last = Math.min(n, Math.ceil((top + height) / h) + ROWS_AROUND);
  if (!force && first === ui.window[0] && last === ui.window[1]) return;
  ui.window = [first, last];
  const html = [`<tr class="pad" style="height:${first * h}px"></tr>`];
  for (let i = first; i < last; ++i) html.push(rowHtml(ui.visible[i]));
  html.push(`<tr class="pad" style="height:${(n - last) * h}px"></tr>`);
  $('list').tBodies[0].innerHTML = html.join('');
}
function measureRows() {  // the mean over the rows laid out (with collapsed borders they differ by a fraction)
  const rows = $('list').tBodies[0].querySelectorAll('tr[data-id]');
  const h = rows.length ? (rows[rows.length - 1].getBoundingClientRect().bottom - rows[0].getBoundingClientRect().top) / rows.length : 0;
  if (h > 0 && Math.abs(h - ui.rowHeight) > 0.01) { ui.rowHeight = h; renderRows(true); }
}

function setupList() {
  $('dataset-name').textContent = `${data.dataset} (${data.split})`;
  fillSelect($('f-dataset'), distinct('dataset'), null, true);
  fillSelect($('f-action'), distinct('action'), null, true);
  fillSelect($('f-split'), distinct('split'), null, true);
  fillSelect($('f-method'), methods.map((m) => String(m.index)), methods.map((m) => m.name), false);
  $('f-method').value = String(ui.method);
  for (const k of ['dataset', 'action', 'split'])
    $('f-' + k).addEventListener('change', (e) => { ui.filters[k] = e.target.value; renderList(); });
  $('f-method').addEventListener('change', (e) => { ui.method = Number(e.target.value); renderList(); });
  $('list').tHead.addEventListener('click', (e) => {
    const th = e.target.closest('th');
    if (!th) return;
    if (ui.sortKey === th.dataset.key) ui.sortDir = -ui.sortDir;
    else { ui.sortKey = th.dataset.key; ui.sortDir = th.dataset.key === 'id' ? 1 : -1; }
    renderList();
  });
  $('list').tBodies[0].addEventListener('click', (e) => {
    const tr = e.target.closest('tr[data-id]');
    if (tr) select(tr.dataset.id);
  });
  let pending = false;
  $('list-wrap').addEventListener('scroll', () => {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => { pending = false; renderRows(false); });
  });
}

// ---------------------------------------------------------------- the scene
const view = $('view');
let renderer;
try {
  renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
} catch (err) {
  $('error').style.display = 'block';
  $('error').textContent = `WebGL is not available here (${err.message}); the list and metrics still work.`;
}
const scene = new THREE.Scene();
scene.background = new THREE.Color('#16171b');
const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
let controls = null;
if (renderer) {
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  view.appendChild(renderer.domElement);
  controls = new OrbitControls(camera, renderer.domElement);
  controls.addEventListener('change', () => draw());
}
const grid = new THREE.GridHelper(20, 40, '#5c606b', '#30333b');
scene.add(grid);

const BONES = [];
for (let j = 1; j < J; ++j) BONES.push([PARENTS[j], j]);

// One group per method: bones, joints, head ray, its target copy (and, for the ground truth, gaze).
function makeRig(method) {
  const g = new THREE.Group();
  const color = new THREE.Color(method.color);
  const boneGeo = new THREE.BufferGeometry();
  boneGeo.setAttribute('position', new THREE.BufferAttribute(new Float32Array(BONES.length * 6), 3));
  const bones = new THREE.LineSegments(boneGeo, new THREE.LineBasicMaterial({ color }));
  bones.frustumCulled = false;
  const jointMesh = new THREE.InstancedMesh(new THREE.SphereGeometry(0.022, 10, 8), new THREE.MeshBasicMaterial({ color }), J);
  jointMesh.frustumCulled = false;
  const rayGeo = new THREE.BufferGeometry();
  rayGeo.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6), 3));
  const headRay = new THREE.Line(rayGeo, new THREE.LineDashedMaterial({ color, dashSize: 0.06, gapSize: 0.04, transparent: true, opacity: 0.85 }));
  headRay.frustumCulled = false;
  const gazeGeo = new THREE.BufferGeometry();
  gazeGeo.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6), 3));
  const gaze = new THREE.Line(gazeGeo, new THREE.LineBasicMaterial({ color: GAZE_COLOR }));
  gaze.frustumCulled = false;
  const target = new THREE.Group();
  g.add(bones, jointMesh, headRay, gaze, target);
  scene.add(g);
  return { method, group: g, bones, jointMesh, headRay, gaze, target };
}
let rigs = [];

function setTarget(rig, t) {
  for (const c of rig.target.children) { c.geometry.dispose(); c.material.dispose(); }
  rig.target.clear();
  const mat = new THREE.LineBasicMaterial({ color: '#ffa94d' });
  if (t.min && t.max) {
    const size = t.max.map((v, a) => Math.max(v - t.min[a], 0.01));
    const box = new THREE.LineSegments(new THREE.EdgesGeometry(new THREE.BoxGeometry(...size)), mat);
    box.position.set((t.min[0] + t.max[0]) / 2, (t.min[1] + t.max[1]) / 2, (t.min[2] + t.max[2]) / 2);
    rig.target.add(box);
  }
  const dot = new THREE.Mesh(new THREE.SphereGeometry(0.025, 12, 10), new THREE.MeshBasicMaterial({ color: '#ffa94d' }));
  dot.position.set(...t.center);
  rig.target.add(dot);
  // a stem to the floor so the point's height reads in 3D
  const stem = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(t.center[0], 0, t.center[2]), new THREE.Vector3(...t.center)]);
  rig.target.add(new THREE.Line(stem, new THREE.LineDashedMaterial({ color: '#ffa94d', dashSize: 0.03, gapSize: 0.03 })));
  rig.target.children[rig.target.children.length - 1].computeLineDistances();
}

// ---------------------------------------------------------------- state
let current = null;  // { seq, decoded: [{entry, joints, head}] per page method (null when absent), gaze, spacing }
let frame = 0, playing = false, speedIndex = 2, overlay = false, acc = 0, lastT = 0;

// Decoded sequences, the most recently used last (a few kept: ↑/↓ and re-selecting are instant).
const decoded = new Map();
const DECODED_KEEP = 16;
function decodeSequence(seq) {
  let p = decoded.get(seq.id);
  if (p) decoded.delete(seq.id);
  else {
    const n = seq.n_frames;
    p = Promise.all([
      Promise.all(methods.map((m) => {
        const e = entryOf(seq, m.index);
        return e ? decodeMotion(e, n).then((d) => ({ entry: e, ...d })) : null;
      })),
      seq.gaze ? decodeUnits(seq.gaze, n) : null,
    ]).then(([per, gaze]) => ({ seq, per, gaze }));
    p.catch(() => decoded.delete(seq.id));
  }
  decoded.set(seq.id, p);
  while (decoded.size > DECODED_KEEP) decoded.delete(decoded.keys().next().value);
  return p;
}

function layout() {
  // side by side: each present method one column apart along x, wide enough for its motion
  const present = current.per.map((p, i) => (p ? i : -1)).filter((i) => i >= 0);
  let lo = Infinity, hi = -Infinity;
  for (const i of present) {
    const j = current.per[i].joints;
    for (let k = 0; k < j.length; k += 3) { lo = Math.min(lo, j[k]); hi = Math.max(hi, j[k]); }
  }
  const t = current.seq.target;
  lo = Math.min(lo, t.min ? t.min[0] : t.center[0]);
  hi = Math.max(hi, t.max ? t.max[0] : t.center[0]);
  const spacing = overlay ? 0 : hi - lo + 0.8;
  present.forEach((i, k) => { rigs[i].group.position.x = (k - (present.length - 1) / 2) * spacing; });
  rigs.forEach((r, i) => {
    r.group.visible = !!current.per[i];
    r.target.visible = !overlay || i === present[0];
  });
  return { lo, hi, spacing, count: present.length };
}

function frameCamera(box) {
  const t = current.seq.target;
  let ylo = 0, yhi = 1.8, zlo = Infinity, zhi = -Infinity;
  for (const p of current.per) {
    if (!p) continue;
    for (let k = 0; k < p.joints.length; k += 3) {
      yhi = Math.max(yhi, p.joints[k + 1]);
      zlo = Math.min(zlo, p.joints[k + 2]); zhi = Math.max(zhi, p.joints[k + 2]);
    }
  }
  zlo = Math.min(zlo, t.center[2]); zhi = Math.max(zhi, t.center[2]);
  const width = (box.hi - box.lo) + (overlay ? 0 : box.spacing * (box.count - 1));
  const size = Math.max(width, zhi - zlo, yhi - ylo, 1.5);
  // side-by-side offsets are symmetric about 0, so the middle of one column is the middle of all
  const center = new THREE.Vector3((box.lo + box.hi) / 2, (ylo + yhi) / 2, (zlo + zhi) / 2);
  if (controls) controls.target.copy(center);
  camera.position.set(center.x + size * 0.35, center.y + size * 0.45, center.z + size * 1.25);
  camera.lookAt(center);
  if (controls) controls.update();
}

const _m = new THREE.Matrix4();
function rayEnd(pos, ox, oy, oz, dx, dy, dz, target) {
  // long enough to pass the target: 1.2 × the head-to-target distance, within [0.6, 4] m
  const d = Math.hypot(target[0] - ox, target[1] - oy, target[2] - oz);
  const len = Math.min(4, Math.max(0.6, 1.2 * d));
  pos.set([ox, oy, oz, ox + dx * len, oy + dy * len, oz + dz * len]);
}

function updatePose() {
  if (!current) return;
  const n = current.seq.n_frames, t = current.seq.target.center;
  rigs.forEach((r, i) => {
    const p = current.per[i];
    if (!p) return;
    const b = frame * J * 3, jt = p.joints;
    const pos = r.bones.geometry.attributes.position.array;
    BONES.forEach(([a, c], k) => {
      pos[6 * k] = jt[b + 3 * a]; pos[6 * k + 1] = jt[b + 3 * a + 1]; pos[6 * k + 2] = jt[b + 3 * a + 2];
      pos[6 * k + 3] = jt[b + 3 * c]; pos[6 * k + 4] = jt[b + 3 * c + 1]; pos[6 * k + 5] = jt[b + 3 * c + 2];
    });
    r.bones.geometry.attributes.position.needsUpdate = true;
    for (let j = 0; j < J; ++j) {
      _m.makeTranslation(jt[b + 3 * j], jt[b + 3 * j + 1], jt[b + 3 * j + 2]);
      r.jointMesh.setMatrixAt(j, _m);
    }
    r.jointMesh.instanceMatrix.needsUpdate = true;
    const hx = jt[b + 3 * HEAD], hy = jt[b + 3 * HEAD + 1], hz = jt[b + 3 * HEAD + 2];
    const f = p.head;
    r.headRay.visible = Number.isFinite(f[3 * frame]);
    if (r.headRay.visible) {
      rayEnd(r.headRay.geometry.attributes.position.array, hx, hy, hz, f[3 * frame], f[3 * frame + 1], f[3 * frame + 2], t);
      r.headRay.geometry.attributes.position.needsUpdate = true;
      r.headRay.computeLineDistances();
    }
    // the recorded gaze belongs to the recording's subject: drawn from the ground truth's head
    const g = i === 0 ? current.gaze : null;
    r.gaze.visible = !!g && Number.isFinite(g[3 * frame]);
    if (r.gaze.visible) {
      rayEnd(r.gaze.geometry.attributes.position.array, hx, hy, hz, g[3 * frame], g[3 * frame + 1], g[3 * frame + 2], t);
      r.gaze.geometry.attributes.position.needsUpdate = true;
    }
  });
  $('scrub').value = String(frame);
  $('frame-label').textContent = `frame ${frame} / ${n - 1} · ${(frame / fps).toFixed(2)} s · ${SPEEDS[speedIndex]}×`;
}

function resize() {
  if (!renderer) return;
  const w = Math.max(1, view.clientWidth), h = Math.max(1, view.clientHeight);
  const c = renderer.domElement;
  if (c.width !== Math.floor(w * renderer.getPixelRatio()) || c.height !== Math.floor(h * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
}

function draw() {
  if (!renderer) return;
  resize();
  renderer.render(scene, camera);
}

function renderMarks() {
  const n = current.seq.n_frames;
  const pct = (k) => (n > 1 ? (100 * k) / (n - 1) : 0);
  const marks = [`<div class="mark" data-kind="prime" data-frame="${current.seq.prime_frame}" style="left:${pct(current.seq.prime_frame)}%"` +
    ` title="prime frame ${current.seq.prime_frame}"><span>prime</span></div>`];
  current.per.forEach((p, i) => {
    if (!p) return;
    const r = p.entry.reach;
    marks.push(`<div class="mark${r < 0 ? ' none' : ''}" data-kind="reach" data-method="${esc(methods[i].name)}" data-frame="${r}"` +
      ` style="left:${pct(Math.max(r, 0))}%;background:${methods[i].color};top:${7 + 3 * (i % 3)}px;height:${7 - 2 * (i % 3)}px"` +
      ` title="${esc(methods[i].name)}: ${r < 0 ? 'never reaches' : 'first reaching frame ' + r}"></div>`);
  });
  $('marks').innerHTML = marks.join('');
}

function renderMetrics() {
  $('metrics').tHead.innerHTML = '<tr><th>method</th>' + METRICS.map((m) => `<th>${esc(m.label)}</th>`).join('') +
    '<th>reach frame</th><th>from</th></tr>';
  $('metrics').tBodies[0].innerHTML = current.per.map((p, i) => {
    if (!p) return `<tr><td><i style="background:${methods[i].color}"></i>${esc(methods[i].name)}</td><td colspan="${METRICS.length + 2}">no prediction for this sequence</td></tr>`;
    const e = p.entry;
    return `<tr><td><i style="background:${methods[i].color}"></i>${esc(methods[i].name)}</td>` +
      METRICS.map((m) => `<td class="${metricClass(m, e.metrics[m.key])}">${fmtMetric(m, e.metrics[m.key])}</td>`).join('') +
      `<td class="num">${e.reach < 0 ? 'none' : e.reach}</td><td>${esc(e.metrics_source)}</td></tr>`;
  }).join('');
}

function renderLegend() {
  const items = current.per.map((p, i) => (p ? `<div><i style="background:${methods[i].color}"></i>${esc(methods[i].name)}</div>` : '')).join('');
  $('legend').innerHTML = items +
    (current.gaze ? `<div><i style="background:${GAZE_COLOR}"></i>gaze (recorded)</div>` : '<div style="color:#9aa0ab">no gaze recorded</div>') +
    `<div><i style="background:#ffa94d"></i>target${current.seq.target.min ? ' (box)' : ' (point)'}</div>` +
    `<div style="color:#9aa0ab">dashed: head ray (θ₀ ${(data.theta0[current.seq.dataset] || { deg: 0 }).deg.toFixed(1)}°)</div>`;
}

// Resolves true once the sequence is decoded and drawn (false: no such id, or another select
// came after this one and won).
let selectCount = 0, wanted = null;  // wanted: the latest select's sequence (↑/↓ move from it)
async function select(id) {
  const seq = data.sequences.find((s) => s.id === id);
  if (!seq) return false;
  const mine = ++selectCount;
  wanted = seq;
  const d = await decodeSequence(seq);
  if (!timings.decoded) timings.decoded = performance.now();
  if (mine !== selectCount) return false;
  current = d;
  frame = 0;
  acc = 0;
  const t = seq.target;
  rigs.forEach((r) => setTarget(r, t));
  const box = layout();
  frameCamera(box);
  $('scrub').max = String(seq.n_frames - 1);
  $('title').querySelector('.id').textContent = seq.id;
  $('title').querySelector('.info').textContent =
    ` · ${seq.dataset} · ${seq.recording} · ${seq.action} · ${seq.split} · ${seq.n_frames} frames · prime frame ${seq.prime_frame}`;
  $('title').querySelector('.text').textContent = seq.text || '';
  renderMarks();
  renderMetrics();
  renderLegend();
  for (const tr of $('list').tBodies[0].rows) tr.classList.toggle('chosen', tr.dataset.id === id);
  updatePose();
  draw();
  // the next sequence in the list decoded ahead, for ↓
  const i = ui.visible.indexOf(seq);
  if (i >= 0 && i + 1 < ui.visible.length) decodeSequence(ui.visible[i + 1]).catch(() => {});
  return true;
}

function setFrame(k) {
  if (!current) return -1;
  frame = Math.max(0, Math.min(current.seq.n_frames - 1, Math.round(Number(k) || 0)));
  updatePose();
  draw();
  return frame;
}

function setPlaying(on) {
  playing = on;
  $('b-play').textContent = on ? '❚❚' : '▶︎';
  acc = 0;
}
function setSpeed(i) {
  speedIndex = Math.max(0, Math.min(SPEEDS.length - 1, i));
  $('speed').value = String(speedIndex);
  updatePose();
}
function setOverlay(on) {
  overlay = on;
  $('overlay').checked = on;
  if (current) { frameCamera(layout()); updatePose(); draw(); }
}
function moveInList(d) {
  const v = ui.visible;
  if (!v.length) return;
  const from = wanted || (current && current.seq);
  const i = from ? v.findIndex((s) => s.id === from.id) : -1;
  const next = v[Math.max(0, Math.min(v.length - 1, i + d))];
  select(next.id);
  // scrolled into view (the list is virtual: by its index, below the sticky header)
  const wrap = $('list-wrap'), k = v.indexOf(next), h = ui.rowHeight, head = $('list').tHead.offsetHeight;
  if (k * h < wrap.scrollTop) wrap.scrollTop = k * h;
  else if (head + (k + 1) * h > wrap.scrollTop + wrap.clientHeight) wrap.scrollTop = head + (k + 1) * h - wrap.clientHeight;
  renderRows(false);
}

function setupControls() {
  $('speed').innerHTML = SPEEDS.map((s, i) => `<option value="${i}">${s}×</option>`).join('');
  $('speed').value = String(speedIndex);
  $('speed').addEventListener('change', (e) => setSpeed(Number(e.target.value)));
  $('b-play').addEventListener('click', () => setPlaying(!playing));
  $('b-back').addEventListener('click', () => { setPlaying(false); setFrame(frame - 1); });
  $('b-fwd').addEventListener('click', () => { setPlaying(false); setFrame(frame + 1); });
  $('b-first').addEventListener('click', () => { setPlaying(false); setFrame(0); });
  $('scrub').addEventListener('input', (e) => { setPlaying(false); setFrame(Number(e.target.value)); });
  $('overlay').addEventListener('change', (e) => setOverlay(e.target.checked));
  $('b-help').addEventListener('click', () => $('help').classList.toggle('open'));
  window.addEventListener('keydown', (e) => {
    if (e.target instanceof HTMLSelectElement || (e.target instanceof HTMLInputElement && e.target.type !== 'range' && e.target.type !== 'checkbox')) return;
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    let done = true;
    switch (e.key) {
      case ' ': setPlaying(!playing); break;
      case 'ArrowLeft': setPlaying(false); setFrame(frame - 1); break;
      case 'ArrowRight': setPlaying(false); setFrame(frame + 1); break;
      case 'ArrowUp': moveInList(-1); break;
      case 'ArrowDown': moveInList(1); break;
      case 'Home': setFrame(0); break;
      case 'End': if (current) setFrame(current.seq.n_frames - 1); break;
      case '[': setSpeed(speedIndex - 1); break;
      case ']': setSpeed(speedIndex + 1); break;
      case 'o': case 'O': setOverlay(!overlay); break;
      case '?': $('help').classList.toggle('open'); break;
      case 'Escape': $('help').classList.remove('open'); break;
      default: done = false;
    }
    if (done) e.preventDefault();
  });
  window.addEventListener('resize', () => draw());
  if (window.ResizeObserver) new ResizeObserver(() => draw()).observe(view);
}

function tick(t) {
  if (playing && current) {
    const dt = lastT ? Math.min(0.25, (t - lastT) / 1000) : 0;
    acc += dt * fps * SPEEDS[speedIndex];
    if (acc >= 1) {
      const step = Math.floor(acc);
      acc -= step;
      setFrame((frame + step) % current.seq.n_frames);
    }
  }
  lastT = t;
  requestAnimationFrame(tick);
}

// ---------------------------------------------------------------- automation API
function methodIndex(m) {
  if (typeof m === 'number') return m;
  const found = methods.find((x) => x.name === m);
  return found ? found.index : -1;
}
window.primereach = {
  ready: false,
  readyMs: null,
  sequences: () => data.sequences.map((s) => ({ id: s.id, dataset: s.dataset, action: s.action, split: s.split,
    n_frames: s.n_frames, prime_frame: s.prime_frame, methods: s.methods.map((e) => methods[e.m].name) })),
  select,
  setFrame,
  state: () => ({
    id: current ? current.seq.id : null,
    frame,
    n_frames: current ? current.seq.n_frames : 0,
    methods: current ? current.per.map((p, i) => (p ? methods[i].name : null)).filter((x) => x !== null) : [],
    overlay, playing, speed: SPEEDS[speedIndex],
    marks: [...$('marks').querySelectorAll('.mark')].map((el) => ({ kind: el.dataset.kind, method: el.dataset.method || null,
      frame: Number(el.dataset.frame) })),
  }),
  joints: (m, k) => {
    const i = methodIndex(m);
    const p = current && i >= 0 && i < current.per.length ? current.per[i] : null;
    if (!p || k < 0 || k >= current.seq.n_frames) return null;
    const out = [];
    for (let j = 0; j < J; ++j) { const b = (k * J + j) * 3; out.push([p.joints[b], p.joints[b + 1], p.joints[b + 2]]); }
    return out;
  },
  steps: () => (current ? current.per.map((p, i) => (p ? { method: methods[i].name, offset: p.entry.offset, step: p.entry.step } : null))
    .filter((x) => x !== null) : []),
  setOverlay,
  setPlaying,
};

async function start() {
  timings.parsed = performance.now();
  data = JSON.parse($('pr-data').textContent);
  timings.data_parsed = performance.now();
  methods = data.methods.map((m, i) => ({ ...m, index: i, color: COLORS[i % COLORS.length] }));
  fps = data.fps || 20;
  ui.method = methods.length > 1 ? 1 : 0;
  rigs = methods.map(makeRig);
  setupList();
  setupControls();
  renderList();
  measureRows();
  timings.list = performance.now();
  if (ui.visible.length) await select(ui.visible[0].id);
  else if (data.sequences.length) await select(data.sequences[0].id);
  timings.first_draw = performance.now();
  requestAnimationFrame(tick);
  window.primereach.timings = timings;
  window.primereach.readyMs = performance.now();
  window.primereach.ready = true;
}
timings.webgl = performance.now();
const started = () => start().catch((err) => {
  $('error').style.display = 'block';
  $('error').textContent = `The page could not start: ${err && err.message ? err.message : err}`;
  console.error(err);
});
if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', started);
else started();
