// Drives a `primereach view` page in headless Chromium (playwright-core) and prints one JSON
// report on stdout; tests/viewer/view_page_test.cpp asserts on it, scripts/bench-view.sh uses
// --bench.
//
//   node check_page.mjs --page PAGE.html --node-modules viewer/web/node_modules --artefacts DIR
//                       [--chromium /usr/bin/chromium] [--bench LOADS]
//
// Check mode: collects console errors and page errors, waits for window.primereach.ready,
// records a canvas signature (pixel statistics and a hash, computed in the page by drawing the
// WebGL canvas into a 2D canvas) at frame 0 and at the last frame of the first sequence and at
// frame 0 of the second (select(id) returns a promise, awaited: it resolves once drawn), reads
// every method's joints at frames 0, middle and last of the first sequence, the timeline marks
// (DOM) and the quantisation steps, presses keys (→ ] o ? space ↓), and saves two screenshots.
// Bench mode: loads the page LOADS times (fresh page each time) and reports the time from
// navigation start to window.primereach.ready (performance.now() in the page), to the first frame
// painted after it (painted_ms: seen in requestAnimationFrame, then a task after that frame), the
// page's own timings (window.primereach.timings) and the medians.
// Exit 0 when a report was printed (the test judges it), 2 when the browser could not be driven.
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

function args() {
  const a = { chromium: '/usr/bin/chromium', bench: 0 };
  const v = process.argv.slice(2);
  for (let i = 0; i < v.length; i += 2) {
    const k = v[i].replace(/^--/, '').replace(/-([a-z])/g, (_, c) => c.toUpperCase());
    a[k] = v[i + 1];
  }
  for (const k of ['page', 'nodeModules']) if (!a[k]) throw new Error(`--${k} is required`);
  a.bench = Number(a.bench) || 0;
  return a;
}

const CHROMIUM_ARGS = ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync'];

// In the page: the WebGL canvas drawn into a 2D canvas, then statistics over its pixels.
function canvasSignature() {
  const c = document.querySelector('#view canvas');
  if (!c) return { error: 'no canvas' };
  const t = document.createElement('canvas');
  t.width = c.width;
  t.height = c.height;
  const g = t.getContext('2d');
  g.drawImage(c, 0, 0);
  const d = g.getImageData(0, 0, t.width, t.height).data;
  let h = 0x811c9dc5, sum = 0, differing = 0;
  const bg = [d[0], d[1], d[2]];
  const colours = new Set();
  for (let i = 0; i < d.length; i += 4) {
    for (let k = 0; k < 4; ++k) { h ^= d[i + k]; h = Math.imul(h, 0x01000193) >>> 0; }
    sum += d[i] + d[i + 1] + d[i + 2];
    if (d[i] !== bg[0] || d[i + 1] !== bg[1] || d[i + 2] !== bg[2]) ++differing;
    if (colours.size < 4096) colours.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
  }
  return { width: t.width, height: t.height, hash: h.toString(16).padStart(8, '0'), mean: sum / (3 * t.width * t.height),
    differing, colours: colours.size };
}

async function main() {
  const a = args();
  const require = createRequire(path.join(path.resolve(a.nodeModules), 'noop.js'));
  const { chromium } = require('playwright-core');
  if (!fs.existsSync(a.chromium)) throw new Error(`${a.chromium}: no Chromium there (scripts/install-deps.sh installs Debian's chromium)`);
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'pr-view-chromium-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: a.chromium, headless: true, args: CHROMIUM_ARGS, viewport: { width: 1280, height: 800 },
  });
  const url = pathToFileURL(path.resolve(a.page)).href;
  const report = { page: path.resolve(a.page), bytes: fs.statSync(a.page).size, console_errors: [], page_errors: [], requests: [] };
  try {
    const open = async () => {
      const page = await context.newPage();
      page.on('console', (m) => { if (m.type() === 'error') report.console_errors.push(m.text()); });
      page.on('pageerror', (e) => report.page_errors.push(String(e && e.stack ? e.stack : e)));
      page.on('request', (r) => { if (!r.url().startsWith('file:')) report.requests.push(r.url()); });
      await page.goto(url, { waitUntil: 'load', timeout: 60000 });
      await page.waitForFunction(() => window.primereach && window.primereach.ready === true, null, { timeout: 60000 });
      return page;
    };
    if (a.bench) {
      // After ready, the first frame the browser paints: ready seen in a requestAnimationFrame
      // callback (the frame's start), then a task after that frame's paint; the same for any page.
      await context.addInitScript(() => {
        const watch = () => {
          if (window.primereach && window.primereach.ready) setTimeout(() => { window.__prPaintedMs = performance.now(); }, 0);
          else requestAnimationFrame(watch);
        };
        requestAnimationFrame(watch);
      });
      report.loads_ms = [];
      report.painted_ms = [];
      for (let i = 0; i < a.bench; ++i) {
        const page = await open();
        report.loads_ms.push(await page.evaluate(() => window.primereach.readyMs));
        await page.waitForFunction(() => window.__prPaintedMs !== undefined, null, { timeout: 60000 });
        report.painted_ms.push(await page.evaluate(() => window.__prPaintedMs));
        (report.timings = report.timings || []).push(await page.evaluate(() => window.primereach.timings));
        report.sequences = await page.evaluate(() => window.primereach.sequences().length);
        await page.close();
      }
      const s = [...report.loads_ms].sort((x, y) => x - y);
      report.median_ready_ms = s[Math.floor(s.length / 2)];
      const pm = [...report.painted_ms].sort((x, y) => x - y);
      report.median_painted_ms = pm[Math.floor(pm.length / 2)];
    } else {
      const page = await open();
      const pr = (f, ...x) => page.evaluate(f, ...x);
      report.ready_ms = await pr(() => window.primereach.readyMs);
      const seqs = await pr(() => window.primereach.sequences());
      report.sequences = seqs;
      if (seqs.length < 2) throw new Error(`the page lists ${seqs.length} sequence(s); the check needs two`);
      const first = seqs[0], second = seqs[1];
      report.first_selected = await pr((id) => window.primereach.select(id), first.id);  // resolves once drawn
      await pr(() => window.primereach.setFrame(0));
      report.first = { id: first.id, state: await pr(() => window.primereach.state()), steps: await pr(() => window.primereach.steps()) };
      report.first.sig_frame0 = await pr(canvasSignature);
      // the timeline marks as displayed (the DOM), read independently of state()
      report.first.dom_marks = await page.$$eval('#marks .mark', (els) => els.map((e) => ({ kind: e.dataset.kind,
        method: e.dataset.method || null, frame: Number(e.dataset.frame) })));
      const art = a.artefacts || '.';
      fs.mkdirSync(art, { recursive: true });
      report.screenshots = [path.resolve(art, 'view-first-frame0.png'), path.resolve(art, 'view-second-middle-overlay.png')];
      await page.screenshot({ path: report.screenshots[0] });
      const last = first.n_frames - 1, mid = Math.floor(last / 2);
      report.joints = [];
      for (const m of report.first.state.methods)
        for (const f of [0, mid, last])
          report.joints.push({ id: first.id, method: m, frame: f, joints: await pr(([mm, ff]) => window.primereach.joints(mm, ff), [m, f]) });
      await pr((k) => window.primereach.setFrame(k), last);
      report.first.sig_last = await pr(canvasSignature);
      report.first.frame_after_last = (await pr(() => window.primereach.state())).frame;
      await pr((id) => window.primereach.select(id), second.id);
      report.second = { id: second.id, sig_frame0: await pr(canvasSignature), state: await pr(() => window.primereach.state()) };
      // the second screenshot: another state (middle frame, overlaid) of the second sequence
      await pr(() => window.primereach.setOverlay(true));
      await pr((k) => window.primereach.setFrame(k), Math.floor((second.n_frames - 1) / 2));
      await page.screenshot({ path: report.screenshots[1] });
      // keyboard shortcuts, as a user presses them
      await pr(() => { window.primereach.setOverlay(false); window.primereach.setFrame(0); });
      const keys = {};
      for (const [name, key] of [['right', 'ArrowRight'], ['faster', ']'], ['overlay', 'o'], ['help', '?']]) {
        await page.keyboard.press(key);
        keys[name] = await pr(() => ({ ...window.primereach.state(), marks: undefined,
          help: document.getElementById('help').classList.contains('open') }));
      }
      await page.keyboard.press(' ');
      await page.waitForTimeout(400);
      keys.played = await pr(() => window.primereach.state());
      // ↓: the next sequence in the (virtual) list, chosen once it is decoded (select is async)
      await page.keyboard.press(' ');  // paused again
      const before = keys.played.id;
      await page.keyboard.press('ArrowDown');
      await page.waitForFunction((id) => window.primereach.state().id !== id, before, { timeout: 10000 }).catch(() => {});
      keys.down = { ...(await pr(() => window.primereach.state())), marks: undefined, before,
        chosen_rows: await page.$$eval('#list tbody tr.chosen', (els) => els.map((e) => e.dataset.id)) };
      report.keys = keys;
      await page.close();
    }
  } finally {
    await context.close();
    fs.rmSync(profile, { recursive: true, force: true });
  }
  process.stdout.write(JSON.stringify(report) + '\n');
}

main().catch((e) => {
  process.stderr.write(`check_page: ${e && e.stack ? e.stack : e}\n`);
  process.exit(2);
});
