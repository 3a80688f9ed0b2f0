// Drives a real headless Chromium over the DevTools protocol (on a pipe:
// --remote-debugging-pipe, fds 3 and 4; no npm packages) to check a page
// written by `sphspline ... --plot P.html`:
//   - it loads from file:// with no console errors or exceptions;
//   - a screenshot is not blank and has the expected colour at the
//     projected sample points (given by the test, in picture coordinates:
//     the page's own projection is only used to place them on the canvas,
//     and checked against the test's);
//   - dragging with the mouse, and (for orientation paths) setting the
//     time slider, change what is drawn.
// Usage: node viewer_check.mjs CHROMIUM PAGE.html EXPECT.json
// EXPECT: {"points": [[x, y, z], ...] (on S^2), "xy": [[x, y], ...] (their
// picture coordinates from the library's View), "colour": [r, g, b],
// "slider": bool}. Prints one JSON line of findings; exits 1 on a failure.
import { spawn } from "node:child_process";
import { mkdtempSync, readFileSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { inflateSync } from "node:zlib";
import { pathToFileURL } from "node:url";

const [chromium, page, expectPath] = process.argv.slice(2);
const expect = JSON.parse(readFileSync(expectPath, "utf8"));
const profile = mkdtempSync(join(tmpdir(), "sphspline-viewer-"));
const W = 900, H = 700;
const browser = spawn(chromium, [
  "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
  "--remote-debugging-pipe", `--user-data-dir=${profile}`, `--window-size=${W},${H}`,
  "--force-device-scale-factor=1", "about:blank",
], { stdio: ["ignore", "ignore", "pipe", "pipe", "pipe"] });
let stderr = "";
browser.stderr.on("data", (d) => { stderr += d; });
const toBrowser = browser.stdio[3], fromBrowser = browser.stdio[4];

let nextId = 1, buffer = Buffer.alloc(0);
const waiting = new Map(), events = [];
fromBrowser.on("data", (chunk) => {
  buffer = Buffer.concat([buffer, chunk]);
  let end;
  while ((end = buffer.indexOf(0)) >= 0) {
    const msg = JSON.parse(buffer.subarray(0, end).toString("utf8"));
    buffer = buffer.subarray(end + 1);
    if (msg.id && waiting.has(msg.id)) {
      const { resolve, reject } = waiting.get(msg.id);
      waiting.delete(msg.id);
      if (msg.error) reject(new Error(JSON.stringify(msg.error))); else resolve(msg.result);
    } else if (msg.method) {
      events.push(msg);
    }
  }
});
function send(method, params = {}, sessionId) {
  const id = nextId++;
  toBrowser.write(JSON.stringify({ id, method, params, sessionId }) + "\0");
  return new Promise((resolve, reject) => waiting.set(id, { resolve, reject }));
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// A PNG (8-bit RGB or RGBA, not interlaced) as rows of RGBA.
function decodePng(buf) {
  let pos = 8, width = 0, height = 0, colourType = 0;
  const idat = [];
  while (pos < buf.length) {
    const len = buf.readUInt32BE(pos), type = buf.toString("ascii", pos + 4, pos + 8);
    const body = buf.subarray(pos + 8, pos + 8 + len);
    if (type === "IHDR") {
      width = body.readUInt32BE(0); height = body.readUInt32BE(4);
      if (body[8] !== 8 || body[12] !== 0) throw new Error("unsupported PNG");
      colourType = body[9];
    } else if (type === "IDAT") idat.push(body);
    pos += 12 + len;
  }
  const bpp = colourType === 6 ? 4 : colourType === 2 ? 3 : 0;
  if (!bpp) throw new Error("unsupported PNG colour type " + colourType);
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * bpp, out = Buffer.alloc(width * height * 4);
  let prev = Buffer.alloc(stride);
  for (let y = 0; y < height; y++) {
    const f = raw[y * (stride + 1)];
    const line = Buffer.from(raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1)));
    for (let i = 0; i < stride; i++) {
      const a = i >= bpp ? line[i - bpp] : 0, b = prev[i], c = i >= bpp ? prev[i - bpp] : 0;
      let p = 0;
      if (f === 1) p = a; else if (f === 2) p = b; else if (f === 3) p = (a + b) >> 1;
      else if (f === 4) {
        const q = a + b - c, pa = Math.abs(q - a), pb = Math.abs(q - b), pc = Math.abs(q - c);
        p = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      line[i] = (line[i] + p) & 255;
    }
    for (let x = 0; x < width; x++) {
      for (let k = 0; k < 3; k++) out[(y * width + x) * 4 + k] = line[x * bpp + k];
      out[(y * width + x) * 4 + 3] = bpp === 4 ? line[x * bpp + 3] : 255;
    }
    prev = line;
  }
  return { width, height, px: (x, y) => [...out.subarray((y * width + x) * 4, (y * width + x) * 4 + 3)] };
}

const findings = { errors: [] };
let failed = false;
function check(ok, what) {
  if (!ok) { failed = true; findings.errors.push(what); }
}
const timer = setTimeout(() => {
  console.log(JSON.stringify({ ...findings, timeout: true, stderr: stderr.slice(-2000) }));
  browser.kill("SIGKILL");
  process.exit(1);
}, 45000);

try {
  const { targetId } = await send("Target.createTarget", { url: "about:blank" });
  const { sessionId } = await send("Target.attachToTarget", { targetId, flatten: true });
  const s = (m, p) => send(m, p, sessionId);
  await s("Runtime.enable");
  await s("Log.enable");
  await s("Page.enable");
  await s("Emulation.setDeviceMetricsOverride", { width: W, height: H, deviceScaleFactor: 1, mobile: false });
  await s("Page.navigate", { url: pathToFileURL(page).href });
  for (let i = 0; i < 100 && !events.some((e) => e.method === "Page.loadEventFired"); i++) await sleep(50);
  check(events.some((e) => e.method === "Page.loadEventFired"), "the page did not load");
  const evaluate = async (expr) => (await s("Runtime.evaluate", { expression: expr, returnByValue: true, awaitPromise: true })).result.value;
  // Two animation frames, so that anything queued is drawn.
  const settle = () => evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))");
  await settle();
  const shot = async () => decodePng(Buffer.from((await s("Page.captureScreenshot", { format: "png" })).data, "base64"));
  const first = await shot();

  // Not blank: many distinct colours.
  const seen = new Set();
  for (let y = 0; y < first.height; y += 3) for (let x = 0; x < first.width; x += 3) seen.add(first.px(x, y).join(","));
  findings.colours = seen.size;
  check(seen.size > 20, `screenshot nearly blank (${seen.size} colours)`);

  // The curve colour at the projected samples (within 2 pixels, as lines
  // are 2 pixels wide and anti-aliased).
  const placed = await evaluate(`(${JSON.stringify(expect.points)}).map(p => { const q = window.sphsplineViewer.project(p); return [q.x, q.y, q.px, q.py, q.near]; })`);
  const rect = await evaluate("(() => { const r = document.getElementById('sphere').getBoundingClientRect(); return [r.left, r.top]; })()");
  let hits = 0, near = 0, agree = 0;
  placed.forEach((q, i) => {
    const [x, y] = expect.xy[i];
    if (Math.abs(q[0] - x) < 1e-9 && Math.abs(q[1] - y) < 1e-9) agree++;
    if (!q[4]) return;
    near++;
    const cx = Math.round(rect[0] + q[2]), cy = Math.round(rect[1] + q[3]);
    let best = Infinity;
    for (let dy = -2; dy <= 2; dy++) for (let dx = -2; dx <= 2; dx++) {
      const c = first.px(cx + dx, cy + dy);
      best = Math.min(best, Math.hypot(c[0] - expect.colour[0], c[1] - expect.colour[1], c[2] - expect.colour[2]));
    }
    if (best < 60) hits++;
  });
  findings.projected = { points: placed.length, agree, near, hits };
  check(agree === placed.length, `the page's projection differs from the library's at ${placed.length - agree} points`);
  check(near >= 3, `only ${near} test points on the near side`);
  check(hits >= Math.ceil(0.8 * near), `curve colour at only ${hits} of ${near} projected near-side samples`);

  const differs = (a, b) => {
    let n = 0;
    for (let y = 0; y < a.height; y += 2) for (let x = 0; x < a.width; x += 2) {
      const p = a.px(x, y), q = b.px(x, y);
      if (p[0] !== q[0] || p[1] !== q[1] || p[2] !== q[2]) n++;
    }
    return n;
  };
  // A drag across the sphere with the mouse.
  const mx = Math.round(rect[0] + 200), my = Math.round(rect[1] + 250);
  await s("Input.dispatchMouseEvent", { type: "mouseMoved", x: mx, y: my });
  await s("Input.dispatchMouseEvent", { type: "mousePressed", x: mx, y: my, button: "left", buttons: 1, clickCount: 1 });
  for (let k = 1; k <= 8; k++) {
    await s("Input.dispatchMouseEvent", { type: "mouseMoved", x: mx + 15 * k, y: my + 6 * k, button: "left", buttons: 1 });
  }
  await s("Input.dispatchMouseEvent", { type: "mouseReleased", x: mx + 120, y: my + 48, button: "left", buttons: 0, clickCount: 1 });
  await settle();
  const dragged = await shot();
  findings.drag_changed = differs(first, dragged);
  check(findings.drag_changed > 100, `dragging changed only ${findings.drag_changed} pixels`);

  if (expect.slider) {
    const shown = await evaluate("getComputedStyle(document.getElementById('controls')).display");
    check(shown !== "none", "no time slider for an orientation path");
    await evaluate("(() => { const s = document.getElementById('time'); s.value = '600'; s.dispatchEvent(new Event('input')); return true; })()");
    await settle();
    const moved = await shot();
    findings.slider_changed = differs(dragged, moved);
    findings.slider_time = await evaluate("window.sphsplineViewer.time()");
    check(findings.slider_changed > 50, `the slider changed only ${findings.slider_changed} pixels`);
  }
  await sleep(100);
  const bad = events.filter((e) =>
    e.method === "Runtime.exceptionThrown" ||
    (e.method === "Runtime.consoleAPICalled" && ["error", "warning", "assert"].includes(e.params.type)) ||
    (e.method === "Log.entryAdded" && ["error", "warning"].includes(e.params.entry.level)));
  findings.console = bad.map((e) => JSON.stringify(e.params).slice(0, 400));
  check(bad.length === 0, "console errors or exceptions");
  await send("Browser.close").catch(() => {});
} catch (e) {
  check(false, "protocol: " + e.message);
}
clearTimeout(timer);
console.log(JSON.stringify(findings));
// The profile is removed once the browser is gone (it writes there to the end).
const exited = browser.exitCode !== null || browser.signalCode !== null
  ? Promise.resolve()
  : new Promise((r) => browser.once("exit", r));
browser.kill("SIGKILL");
await exited;
try {
  rmSync(profile, { recursive: true, force: true, maxRetries: 5, retryDelay: 100 });
} catch (e) {
  console.error(`left ${profile}: ${e.message}`);
}
process.exit(failed ? 1 : 0);
