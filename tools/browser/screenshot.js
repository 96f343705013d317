// Screenshot of the Rerun web viewer in headless Chromium (Debian's /usr/bin/chromium, WebGL through
// SwiftShader), taken once the viewer has loaded the whole recording and shows its end.
//   node screenshot.js URL OUT.png [--end-ns N] [--state OUT.json] [--timeout-ms N] [--width W] [--height H]
// URL is the viewer page (rerun --serve-web) with ?url= of an .rrd served over HTTP. The viewer is
// ready when it loads nothing more, shows a recording whose time cursor is at the end of its
// sim_time timeline, and (with --end-ns) that end is N ns: what the .rrd holds. --state writes what
// the viewer reported then (time cursor, time range, views and their error reports) as JSON.
// Exit 0 when the screenshot is written, 1 otherwise (with the viewer's last state on stderr).
const fs = require('fs');
const { chromium } = require('playwright-core');

// The viewer's state is the protobuf GetStateResponse of rerun/v1alpha1/viewer_control.proto
// (rerun 0.41), as window._handle.viewer_state() of the SDK-bundled page returns it. Field numbers:
const STATE = { location: 1, active_store_id: 2, recordings: 3, views: 5, viewer_version: 6, loading: 7 };
const RECORDING = { store_id: 1, timelines: 2, current_time: 3, play_state: 5 };
const TIMELINE = { timeline: 1, time_range: 3, current_time: 4 }; // timeline: {name: 1}
const TIME_CURSOR = { timeline: 1, time: 3 }; // time: {time: 1}
const TIME_RANGE = { start: 1, end: 2 };
const VIEW = { view_id: 1, class: 2, name: 3, origin: 4, visible: 5, reports: 6 };
const REPORT = { severity: 1, summary: 2, details: 3 };
const LOADING = { name: 1, status: 2 };
const PLAY_STATES = ['unspecified', 'paused', 'playing', 'following'];

// Protobuf wire format: a message is a list of [field, value]; value is a BigInt (varint) or bytes.
function fields(bytes) {
  const out = [];
  let i = 0;
  const varint = () => {
    let result = 0n, shift = 0n;
    for (;;) {
      const b = bytes[i++];
      result |= BigInt(b & 0x7f) << shift;
      shift += 7n;
      if (b < 0x80) return result;
    }
  };
  while (i < bytes.length) {
    const key = Number(varint()), field = key >> 3, wire = key & 7;
    if (wire === 0) out.push([field, varint()]);
    else if (wire === 2) { const n = Number(varint()); out.push([field, bytes.subarray(i, i + n)]); i += n; }
    else if (wire === 1) i += 8;
    else if (wire === 5) i += 4;
    else throw new Error(`unexpected protobuf wire type ${wire}`);
  }
  return out;
}
const all = (message, field) => fields(message).filter(([f]) => f === field).map(([, v]) => v);
const one = (message, field) => all(message, field)[0];
const text = (bytes) => (bytes === undefined ? null : Buffer.from(bytes).toString('utf8'));
const int = (value) => (value === undefined ? 0n : value); // proto3 leaves out zeros

function decodeState(bytes) {
  const timeline = (t) => ({
    name: text(one(one(t, TIMELINE.timeline) || new Uint8Array(), 1)),
    start_ns: one(t, TIMELINE.time_range) ? int(one(one(t, TIMELINE.time_range), TIME_RANGE.start)).toString() : null,
    end_ns: one(t, TIMELINE.time_range) ? int(one(one(t, TIMELINE.time_range), TIME_RANGE.end)).toString() : null,
  });
  const recording = (r) => {
    const cursor = one(r, RECORDING.current_time);
    return {
      store_id: text(one(r, RECORDING.store_id)),
      timelines: all(r, RECORDING.timelines).map(timeline),
      current_timeline: cursor ? text(one(one(cursor, TIME_CURSOR.timeline) || new Uint8Array(), 1)) : null,
      current_time_ns: cursor && one(cursor, TIME_CURSOR.time) ? int(one(one(cursor, TIME_CURSOR.time), 1)).toString() : null,
      play_state: PLAY_STATES[Number(int(one(r, RECORDING.play_state)))] || 'unknown',
    };
  };
  const view = (v) => ({
    name: text(one(v, VIEW.name)),
    class: text(one(v, VIEW.class)),
    origin: text(one(v, VIEW.origin)),
    visible: int(one(v, VIEW.visible)) === 1n,
    reports: all(v, VIEW.reports).map((r) => ({
      severity: Number(int(one(r, REPORT.severity))),
      summary: text(one(r, REPORT.summary)),
      details: text(one(r, REPORT.details)),
    })),
  });
  return {
    location: text(one(bytes, STATE.location)),
    active_store_id: text(one(bytes, STATE.active_store_id)),
    recordings: all(bytes, STATE.recordings).map(recording),
    views: all(bytes, STATE.views).map(view),
    loading: all(bytes, STATE.loading).map((l) => ({ name: text(one(l, LOADING.name)), status: text(one(l, LOADING.status)) })),
    viewer_version: text(one(bytes, STATE.viewer_version)),
  };
}

// Loaded and at the end: nothing loading, the active recording on sim_time with the cursor at the
// end of the timeline (and that end the expected one).
function atTheEnd(state, endNs) {
  if (state.loading.length || !state.active_store_id) return false;
  const recording = state.recordings.find((r) => r.store_id === state.active_store_id);
  if (!recording || recording.current_timeline !== 'sim_time') return false;
  const timeline = recording.timelines.find((t) => t.name === 'sim_time');
  if (!timeline || timeline.end_ns === null || recording.current_time_ns !== timeline.end_ns) return false;
  return endNs === null || timeline.end_ns === endNs;
}

async function main() {
  const args = process.argv.slice(2);
  const option = (name, fallback) => {
    const i = args.indexOf(name);
    return i >= 0 ? args[i + 1] : fallback;
  };
  const [url, out] = args;
  if (!url || !out) {
    console.error('usage: node screenshot.js URL OUT.png [--end-ns N] [--state OUT.json] [--timeout-ms N] [--width W] [--height H]');
    process.exit(2);
  }
  const endNs = option('--end-ns', null);
  const timeoutMs = Number(option('--timeout-ms', 240000));
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: [
      '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
      // The machine has no network beyond loopback: keep Chromium from trying.
      '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run',
      '--disable-quic',
    ],
  });
  try {
    const page = await browser.newPage({
      viewport: { width: Number(option('--width', 1600)), height: Number(option('--height', 900)) },
    });
    page.on('pageerror', (error) => console.error('page error:', error.message));
    await page.goto(url, { waitUntil: 'load', timeout: 60000 });
    const started = Date.now(), deadline = started + timeoutMs;
    const note = (what) => console.error(`${((Date.now() - started) / 1000).toFixed(1)} s: ${what}`);
    note('page loaded');
    await page.waitForFunction(() => window._handle !== undefined, null, { timeout: timeoutMs, polling: 200 });
    note('viewer started');
    let state = null, seen = '';
    for (;;) {
      const bytes = await page.evaluate(() => Array.from(window._handle.viewer_state()));
      state = decodeState(Uint8Array.from(bytes));
      const recording = state.recordings.find((r) => r.store_id === state.active_store_id);
      const now = `${state.loading.length} loading, cursor ${recording ? recording.current_time_ns : '-'} ns`;
      if (now !== seen) note((seen = now));
      if (atTheEnd(state, endNs)) break;
      if (Date.now() > deadline) {
        console.error(`the viewer did not show the end of the recording within ${timeoutMs} ms; its state:`);
        console.error(JSON.stringify(state, null, 1));
        process.exit(1);
      }
      // The viewer answers on its next frame; ask again after one has passed.
      await page.evaluate(() => new Promise((resolve) => requestAnimationFrame(() => setTimeout(resolve, 200))));
    }
    // A few more frames and half a second: the frame after the state was read has painted it, and
    // on a loaded machine the software rasterizer may finish the plots a frame or two later.
    for (let frame = 0; frame < 5; frame++) {
      await page.evaluate(() => new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve))));
    }
    await page.waitForTimeout(500);
    note('frames painted');
    // Software rendering on a loaded machine can take long to produce a frame.
    await page.screenshot({ path: out, timeout: 120000 });
    note('screenshot taken');
    const panic = await page.evaluate(() => (window._handle.has_panicked() ? window._handle.panic_message() : null));
    state.panic = panic;
    if (option('--state', null)) fs.writeFileSync(option('--state', null), JSON.stringify(state, null, 1));
    if (panic) {
      console.error(`the viewer crashed: ${panic}`);
      process.exit(1);
    }
  } finally {
    await browser.close();
  }
}

main().catch((error) => { console.error(error); process.exit(1); });
