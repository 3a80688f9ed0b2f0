// The sphspline viewer: curves on S^2 and orientation paths (curves on S^3,
// quaternions [x, y, z, w], drawn as the tips of the rotated body axes) on a
// sphere in orthographic view that the pointer turns and zooms. Plain
// canvas 2D, no libraries, no network; the data is the JSON in #data,
// written by sphspline::picture::viewer_html (src/picture.rs), whose View this
// projection follows: x = right . p, y = up . p, depth = direction . p.
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("data").textContent);
  const canvas = document.getElementById("sphere");
  const ctx = canvas.getContext("2d");
  document.title = data.title;
  document.getElementById("title").textContent = data.title;
  const PALETTE = ["#1f5fa8", "#c0392b", "#2a8f4a", "#7d3c98", "#d35400", "#6b4f2a", "#c2185b", "#138d90"];
  // Body axes x, y, z: red, green, blue (the usual convention).
  const AXIS = ["#d62728", "#2ca02c", "#1f6fd0"];
  const AXIS_NAMES = ["x", "y", "z"];

  // The view as three rows (right, up, toward the viewer) and a zoom.
  let rows = data.view.map((r) => r.slice());
  let zoom = 1;
  let time = null;

  // Rotates q ([x, y, z, w], normalised) applied to the unit vector e_a.
  function axisOf(q, a) {
    const [x, y, z, w] = q;
    if (a === 0) return [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)];
    if (a === 1) return [2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)];
    return [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)];
  }
  function normalise(p) {
    const n = Math.hypot(...p);
    return n > 0 ? p.map((v) => v / n) : p;
  }

  // Lines to draw (flat xyz arrays with their parameters) and markers.
  const lines = [];
  const markers = [];
  const rotations = [];
  data.curves.forEach((c, i) => {
    const name = c.label || "curve " + i;
    if (c.dim === 3) {
      const colour = PALETTE[i % PALETTE.length];
      lines.push({ curve: i, name, colour, t: c.t, p: c.p.map(normalise) });
      c.cp.forEach((p) => markers.push({ p: normalise(p), kind: "cp", colour }));
      c.keys.forEach((p, k) => markers.push({ p: normalise(p), kind: "key", colour, t: c.kt[k] }));
    } else {
      const q = c.p.map(normalise);
      for (let a = 0; a < 3; a++) {
        lines.push({ curve: i, name: name + ", body " + AXIS_NAMES[a], colour: AXIS[a], t: c.t, p: q.map((v) => axisOf(v, a)) });
      }
      for (let a = 0; a < 3; a++) {
        c.cp.forEach((p) => markers.push({ p: axisOf(normalise(p), a), kind: "cp", colour: AXIS[a] }));
        c.keys.forEach((p, k) => markers.push({ p: axisOf(normalise(p), a), kind: "key", colour: AXIS[a], t: c.kt[k] }));
      }
      rotations.push({ curve: i, t: c.t, q });
    }
  });

  // Graticule: parallels and meridians every 30 degrees.
  const grid = [];
  for (const lat of [-60, -30, 0, 30, 60]) {
    const la = (lat * Math.PI) / 180;
    grid.push(Array.from({ length: 121 }, (_, k) => {
      const lo = (k * 3 * Math.PI) / 180;
      return [Math.cos(la) * Math.cos(lo), Math.cos(la) * Math.sin(lo), Math.sin(la)];
    }));
  }
  for (let m = 0; m < 6; m++) {
    const lo = (m * 30 * Math.PI) / 180;
    grid.push(Array.from({ length: 121 }, (_, k) => {
      const a = (k * 3 * Math.PI) / 180;
      return [Math.cos(a) * Math.cos(lo), Math.cos(a) * Math.sin(lo), Math.sin(a)];
    }));
  }

  function geometry() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    return { cx: w / 2, cy: h / 2, r: 0.42 * Math.min(w, h) * zoom };
  }
  function project(p) {
    const g = geometry();
    const x = rows[0][0] * p[0] + rows[0][1] * p[1] + rows[0][2] * p[2];
    const y = rows[1][0] * p[0] + rows[1][1] * p[1] + rows[1][2] * p[2];
    const d = rows[2][0] * p[0] + rows[2][1] * p[1] + rows[2][2] * p[2];
    return { x, y, depth: d, near: d >= 0, px: g.cx + g.r * x, py: g.cy - g.r * y };
  }

  // The part of a polyline on one side, cut at the limb (as limb_runs).
  function strokeSide(pts, near) {
    ctx.beginPath();
    let prev = null, open = false;
    for (const p of pts) {
      const q = project(p);
      if (prev && prev.near !== q.near) {
        const s = prev.depth / (prev.depth - q.depth);
        const a = prev.p;
        const m = project(normalise([a[0] + s * (p[0] - a[0]), a[1] + s * (p[1] - a[1]), a[2] + s * (p[2] - a[2])]));
        if (open) ctx.lineTo(m.px, m.py); else ctx.moveTo(m.px, m.py);
        open = !open;
      }
      if (q.near === near) {
        if (open) ctx.lineTo(q.px, q.py); else { ctx.moveTo(q.px, q.py); open = true; }
      } else {
        open = false;
      }
      prev = { near: q.near, depth: q.depth, p };
    }
    ctx.stroke();
  }

  function drawMarker(m, near) {
    const q = project(m.p);
    if (q.near !== near) return;
    ctx.beginPath();
    ctx.arc(q.px, q.py, m.kind === "cp" ? 4 : 3.6, 0, 2 * Math.PI);
    ctx.globalAlpha = near ? 1 : 0.45;
    ctx.fillStyle = m.kind === "cp" ? "#fff" : m.colour;
    ctx.fill();
    ctx.lineWidth = m.kind === "cp" ? 1.3 : 0.6;
    ctx.strokeStyle = m.kind === "cp" ? m.colour : "#000";
    ctx.stroke();
    ctx.globalAlpha = 1;
  }

  // The orientation of a rotation path at time t: between its two nearest
  // drawn samples, normalised linear interpolation (signs aligned).
  function attitude(r, t) {
    const ts = r.t, n = ts.length;
    if (!(t >= ts[0] && t <= ts[n - 1])) return null;
    let lo = 0, hi = n - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (ts[mid] <= t) lo = mid; else hi = mid;
    }
    const s = ts[hi] > ts[lo] ? (t - ts[lo]) / (ts[hi] - ts[lo]) : 0;
    const a = r.q[lo], b = r.q[hi];
    const sign = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0 ? -1 : 1;
    return normalise(a.map((v, k) => (1 - s) * v + s * sign * b[k]));
  }

  function drawFrame(near) {
    if (time === null) return;
    const g = geometry();
    for (const r of rotations) {
      const q = attitude(r, time);
      if (!q) continue;
      for (let a = 0; a < 3; a++) {
        const tip = project(axisOf(q, a));
        if (tip.near !== near) continue;
        ctx.strokeStyle = AXIS[a];
        ctx.fillStyle = AXIS[a];
        ctx.lineWidth = 3;
        ctx.setLineDash(near ? [] : [3, 4]);
        ctx.beginPath();
        ctx.moveTo(g.cx, g.cy);
        ctx.lineTo(tip.px, tip.py);
        ctx.stroke();
        ctx.setLineDash([]);
        ctx.beginPath();
        ctx.arc(tip.px, tip.py, 6, 0, 2 * Math.PI);
        ctx.fill();
      }
    }
  }

  let pending = false;
  function requestDraw() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => { pending = false; draw(); });
  }

  let draws = 0;
  function draw() {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr);
      canvas.height = Math.round(h * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, w, h);
    const g = geometry();
    ctx.lineJoin = "round";
    ctx.lineCap = "round";
    // Far side first, then the sphere slightly opaque over it, then the
    // near side: the far side reads as seen through the sphere.
    for (const near of [false, true]) {
      ctx.setLineDash(near ? [] : [1.5, 3]);
      ctx.strokeStyle = "#b8bcc6";
      ctx.lineWidth = 0.6;
      grid.forEach((l) => strokeSide(l, near));
      if (near) {
        ctx.setLineDash([]);
        ctx.beginPath();
        ctx.arc(g.cx, g.cy, g.r, 0, 2 * Math.PI);
        ctx.fillStyle = "rgba(244, 246, 250, 0.55)";
        ctx.fill();
        ctx.strokeStyle = "#30343c";
        ctx.lineWidth = 1.2;
        ctx.stroke();
      }
      for (const l of lines) {
        ctx.setLineDash(near ? [] : [1.5, 3]);
        ctx.globalAlpha = near ? 1 : 0.8;
        ctx.strokeStyle = l.colour;
        ctx.lineWidth = near ? 2 : 1.5;
        strokeSide(l.p, near);
      }
      ctx.globalAlpha = 1;
      ctx.setLineDash([]);
      markers.forEach((m) => drawMarker(m, near));
      drawFrame(near);
    }
    draws++;
  }

  // Turning: a drag of dx, dy pixels turns the sphere about the page's
  // vertical and horizontal axes by dx / r and dy / r radians.
  function turn(dx, dy) {
    const r = geometry().r;
    const a = dx / r, b = dy / r;
    const [R, U, D] = rows;
    const ca = Math.cos(a), sa = Math.sin(a), cb = Math.cos(b), sb = Math.sin(b);
    const R1 = R.map((v, k) => ca * v - sa * D[k]);
    const D1 = R.map((v, k) => sa * v + ca * D[k]);
    const U2 = U.map((v, k) => cb * v + sb * D1[k]);
    const D2 = U.map((v, k) => -sb * v + cb * D1[k]);
    rows = [R1, U2, D2].map(normalise);
  }

  const pointers = new Map();
  let pinch = null;
  canvas.addEventListener("pointerdown", (e) => {
    canvas.setPointerCapture(e.pointerId);
    pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
    canvas.style.cursor = "grabbing";
  });
  canvas.addEventListener("pointermove", (e) => {
    const last = pointers.get(e.pointerId);
    if (!last) {
      hover(e);
      return;
    }
    if (pointers.size === 1) {
      turn(e.clientX - last.x, e.clientY - last.y);
    } else if (pointers.size === 2) {
      const [a, b] = [...pointers.values()];
      const other = a === last ? b : a;
      const d = Math.hypot(e.clientX - other.x, e.clientY - other.y);
      if (pinch) zoom = Math.min(20, Math.max(0.3, zoom * (d / pinch)));
      pinch = d;
    }
    pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
    requestDraw();
  });
  function release(e) {
    pointers.delete(e.pointerId);
    pinch = null;
    canvas.style.cursor = "grab";
  }
  canvas.addEventListener("pointerup", release);
  canvas.addEventListener("pointercancel", release);
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    zoom = Math.min(20, Math.max(0.3, zoom * Math.exp(-e.deltaY * 0.0015)));
    requestDraw();
  }, { passive: false });

  // The sample under the pointer: the nearest drawn point within 10 pixels,
  // near side first.
  const info = document.getElementById("info");
  function hover(e) {
    const rect = canvas.getBoundingClientRect();
    const mx = e.clientX - rect.left, my = e.clientY - rect.top;
    let best = null;
    for (const l of lines) {
      for (let k = 0; k < l.p.length; k++) {
        const q = project(l.p[k]);
        const d = Math.hypot(q.px - mx, q.py - my) + (q.near ? 0 : 5);
        if (d < 10 && (!best || d < best.d)) best = { d, l, k, near: q.near };
      }
    }
    info.textContent = best
      ? best.l.name + ": t = " + best.l.t[best.k].toPrecision(6) + (best.near ? "" : " (far side)")
      : "drag to turn, wheel or pinch to zoom";
  }

  // The time slider, for orientation paths: the body frame at that time.
  const slider = document.getElementById("time");
  const timeval = document.getElementById("timeval");
  let t0 = Infinity, t1 = -Infinity;
  rotations.forEach((r) => { t0 = Math.min(t0, r.t[0]); t1 = Math.max(t1, r.t[r.t.length - 1]); });
  function setTime(t) {
    time = Math.min(t1, Math.max(t0, t));
    slider.value = String(Math.round((1000 * (time - t0)) / (t1 - t0 || 1)));
    timeval.textContent = "t = " + time.toPrecision(5);
    requestDraw();
  }
  let playing = null;
  if (rotations.length > 0) {
    document.getElementById("controls").style.display = "inline-flex";
    slider.addEventListener("input", () => setTime(t0 + ((t1 - t0) * Number(slider.value)) / 1000));
    const play = document.getElementById("play");
    play.addEventListener("click", () => {
      if (playing !== null) {
        cancelAnimationFrame(playing);
        playing = null;
        play.textContent = "play";
        return;
      }
      play.textContent = "pause";
      let last = null;
      const step = (now) => {
        // The whole path in 8 seconds, then again from the start.
        if (last !== null) {
          let t = time + ((t1 - t0) * (now - last)) / 8000;
          if (t > t1) t = t0;
          setTime(t);
        }
        last = now;
        playing = requestAnimationFrame(step);
      };
      playing = requestAnimationFrame(step);
    });
    setTime(t0);
  }

  const legend = document.getElementById("legend");
  const item = (colour, text) => '<span class="key" style="background:' + colour + '"></span>' + text;
  const parts = [];
  if (rotations.length > 0) AXIS.forEach((c, a) => parts.push(item(c, "body " + AXIS_NAMES[a])));
  parts.push("○ control point", "● key");
  legend.innerHTML = parts.join(" ");
  document.getElementById("note").textContent =
    data.drawn < data.written
      ? "drawn at " + data.drawn + " of the " + data.written + " samples written (evenly spaced, decimated for drawing)"
      : "drawn at " + data.drawn + " points";

  window.addEventListener("resize", requestDraw);
  draw();
  // For tests and the console: the projection of a point of S^2 in CSS
  // pixels of the canvas, the time, and how often the sphere was drawn.
  window.sphsplineViewer = { project, setTime, time: () => time, draws: () => draws, draw };
})();
