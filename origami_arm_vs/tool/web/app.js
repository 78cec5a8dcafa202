// The reference tool's page. The server does the geometry: the page sends where the pointer went
// in the image element's CSS pixels together with the element's size, and the node maps that to
// image pixels (origami_arm_vs/gesture.py), whatever the zoom or the window size.
"use strict";

const img = document.getElementById("frame");
const canvas = document.getElementById("draw");
const ctx = canvas.getContext("2d");
const $ = (id) => document.getElementById(id);
const MIN_DRAG_CSS = 4;

// Numbers the tests and the README read: frames shown, frame rate, latency, bytes.
const stats = { frames: 0, fps: 0, latencyMs: 0, latencyMsMax: 0, bytes: 0, seq: 0 };
window.toolStats = stats;
const arrivals = [];
const latencies = [];

let pending = null;     // the previewed goal {u, v, psi} waiting for Commit
let drag = null;        // {x0, y0, x1, y1} in CSS px of the element while the pointer is down

function mode() { return document.querySelector("input[name=mode]:checked").value; }
function sleep(ms) { return new Promise((r) => setTimeout(r, ms)); }

async function post(action, body) {
  const r = await fetch("/api/" + action, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  let data = {};
  try { data = await r.json(); } catch (e) { data = { error: "no JSON answer (" + r.status + ")" }; }
  return { ok: r.ok, status: r.status, data };
}

function say(text, bad) {
  const m = $("message");
  m.textContent = text;
  m.className = "box " + (bad ? "bad" : "ok");
}

// ---------------------------------------------------------------- the live image (long poll)
async function frameLoop() {
  for (;;) {
    try {
      const r = await fetch("/frame.jpg?after=" + stats.seq, { cache: "no-store" });
      if (r.status !== 200) { if (r.status !== 204) await sleep(500); continue; }
      const seq = Number(r.headers.get("X-Frame-Seq"));
      const stamp = Number(r.headers.get("X-Frame-Stamp"));
      const blob = await r.blob();
      const url = URL.createObjectURL(blob);
      const old = img.src;
      img.src = url;
      try { await img.decode(); } catch (e) { /* a broken frame: the next one replaces it */ }
      if (old.startsWith("blob:")) URL.revokeObjectURL(old);
      const now = performance.now();
      stats.seq = seq; stats.frames += 1; stats.bytes += blob.size;
      arrivals.push(now);
      while (arrivals.length && now - arrivals[0] > 2000) arrivals.shift();
      stats.fps = arrivals.length > 1 ? 1000 * (arrivals.length - 1) / (now - arrivals[0]) : 0;
      latencies.push(Date.now() / 1000 - stamp);
      if (latencies.length > 60) latencies.shift();
      stats.latencyMs = 1000 * latencies.reduce((a, b) => a + b, 0) / latencies.length;
      stats.latencyMsMax = 1000 * Math.max(...latencies);
      $("stats").textContent = `${stats.fps.toFixed(1)} frames/s, latency ${stats.latencyMs.toFixed(0)} ms ` +
        `(capture → shown), frame ${seq}`;
      resizeCanvas();
    } catch (e) {
      await sleep(500);
    }
  }
}

// ---------------------------------------------------------------- gestures
function resizeCanvas() {
  const r = canvas.getBoundingClientRect();
  const k = window.devicePixelRatio || 1;
  const w = Math.round(r.width * k), h = Math.round(r.height * k);
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; redraw(); }
}

function redraw() {
  const k = window.devicePixelRatio || 1;
  ctx.setTransform(k, 0, 0, k, 0, 0);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!drag) return;
  ctx.lineWidth = 3;
  if (mode() === "obstacle") {
    ctx.strokeStyle = "#c05050";
    ctx.strokeRect(drag.x0, drag.y0, drag.x1 - drag.x0, drag.y1 - drag.y0);
    return;
  }
  ctx.strokeStyle = "#ffd000"; ctx.fillStyle = "#ffd000";
  ctx.beginPath(); ctx.arc(drag.x0, drag.y0, 6, 0, 2 * Math.PI); ctx.stroke();
  const dx = drag.x1 - drag.x0, dy = drag.y1 - drag.y0;
  if (Math.hypot(dx, dy) < MIN_DRAG_CSS) return;
  const a = Math.atan2(dy, dx);
  ctx.beginPath(); ctx.moveTo(drag.x0, drag.y0); ctx.lineTo(drag.x1, drag.y1); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(drag.x1, drag.y1);
  ctx.lineTo(drag.x1 - 14 * Math.cos(a - 0.4), drag.y1 - 14 * Math.sin(a - 0.4));
  ctx.lineTo(drag.x1 - 14 * Math.cos(a + 0.4), drag.y1 - 14 * Math.sin(a + 0.4));
  ctx.closePath(); ctx.fill();
}

function where(e) {
  const r = canvas.getBoundingClientRect();
  return { x: e.clientX - r.left, y: e.clientY - r.top, w: r.width, h: r.height };
}

canvas.addEventListener("pointerdown", (e) => {
  const p = where(e);
  drag = { x0: p.x, y0: p.y, x1: p.x, y1: p.y };
  canvas.setPointerCapture(e.pointerId);
  redraw();
});
canvas.addEventListener("pointermove", (e) => {
  if (!drag) return;
  const p = where(e);
  drag.x1 = p.x; drag.y1 = p.y;
  redraw();
});
canvas.addEventListener("pointerup", async (e) => {
  if (!drag) return;
  const p = where(e);
  const g = { x0: drag.x0, y0: drag.y0, x1: p.x, y1: p.y, w: p.w, h: p.h };
  drag = null; redraw();
  const m = mode();
  if (m === "tip") {
    // The node answers once arc_fitter has (it re-sends the click meanwhile, a few s at most).
    say("tip click sent: waiting for arc_fitter's answer…", false);
    const r = await post("tip", { x: g.x0, y: g.y0, w: g.w, h: g.h });
    if (r.ok) {
      say(`${r.data.message} (click at (${r.data.u.toFixed(1)}, ${r.data.v.toFixed(1)}) px)`, !r.data.accepted);
      // The last module tip accepted: back to goals. Otherwise stay in tip mode, for the next
      // module's tip (the message names it) or to click again after a refusal.
      if (r.data.accepted && r.data.all_set) document.querySelector("input[value=goal]").checked = true;
    } else say("tip click refused: " + r.data.error, true);
  } else if (m === "obstacle") {
    const r = await post("obstacles", { op: "add", ...g });
    say(r.ok ? `${r.data.obstacles.length} obstacle(s)` : "obstacle refused: " + r.data.error, !r.ok);
  } else {
    await preview(g);
  }
});

async function preview(g) {
  const r = await post("preview", g);
  const reason = $("reason");
  if (!r.ok) {
    pending = null;
    $("preview").textContent = "No goal: " + r.data.error;
    reason.hidden = true;
  } else if (r.data.feasible) {
    pending = r.data.goal;
    reason.hidden = true;
    $("preview").textContent = `goal (${pending.u.toFixed(1)}, ${pending.v.toFixed(1)}) px, heading ` +
      `${pending.psi_deg.toFixed(1)}°\n` + r.data.modules.map((m, i) =>
        `module ${i + 1}: s* = ${m.s.toFixed(1)} px, κ* = ${m.kappa.toExponential(2)} /px`).join("\n");
  } else {
    pending = null;
    $("preview").textContent = `goal (${r.data.goal.u.toFixed(1)}, ${r.data.goal.v.toFixed(1)}) px is not reachable`;
    reason.textContent = `Infeasible (${r.data.reason.replace(/_/g, " ")}): ${r.data.message}`;
    reason.dataset.reason = r.data.reason;
    reason.hidden = false;
  }
  $("commit").disabled = !pending;
  $("cancel").disabled = false;
}

$("commit").addEventListener("click", async () => {
  if (!pending) return;
  const r = await post("goal", { u: pending.u, v: pending.v, psi: pending.psi });
  if (r.ok) {
    say(`goal published: (${r.data.u.toFixed(1)}, ${r.data.v.toFixed(1)}) px, ${r.data.psi_deg.toFixed(1)}°`, false);
    $("preview").textContent = "Goal committed; its shape is drawn in green. Click and drag for a new one.";
  } else say("goal refused: " + r.data.error, true);
  pending = null;
  $("commit").disabled = true;
});
$("cancel").addEventListener("click", async () => {
  pending = null;
  await post("preview", { op: "clear" });
  $("commit").disabled = true; $("cancel").disabled = true;
  $("preview").textContent = "No goal previewed.";
  $("reason").hidden = true;
});
$("clear-obstacles").addEventListener("click", async () => {
  const r = await post("obstacles", { op: "clear" });
  say(r.ok ? "obstacles cleared" : r.data.error, !r.ok);
});
for (const b of document.querySelectorAll("button[data-service]")) {
  b.addEventListener("click", async () => {
    const r = await post("service", { name: b.dataset.service });
    say(r.ok ? `${b.dataset.service}: ${r.data.message}` : `${b.dataset.service} failed: ${r.data.error}`,
        !(r.ok && r.data.success));
  });
}
window.addEventListener("resize", resizeCanvas);

// ---------------------------------------------------------------- state and plots
const series = { features: [], reference: [] };
let since = 0;

async function stateLoop() {
  for (;;) {
    try {
      const r = await fetch("/api/state?since=" + since, { cache: "no-store" });
      if (r.ok) {
        const st = await r.json();
        for (const key of ["features", "reference"]) {
          series[key].push(...st.plots[key]);
          if (series[key].length > 4000) series[key].splice(0, series[key].length - 4000);
        }
        since = st.plots.until;
        $("status").textContent = st.summary;
        ensurePlots(st.n_modules);
        drawPlots();
      }
    } catch (e) { /* the node restarts: keep trying */ }
    await sleep(500);
  }
}

// Module 1..5 as the annotated image draws them (tool/annotate.py MODULE_COLOURS, BGR there).
const MODULE_COLOURS = ["#ff8c00", "#00c8ff", "#a03cc8", "#8c501e", "#e6dc00"];
let plotModules = 0;

function ensurePlots(n) {
  // One s and one κ plot per module of the node's arm (n_modules), made once it is known.
  if (!(n > 0) || n === plotModules) return;
  const box = $("plots");
  box.replaceChildren();
  for (let m = 0; m < n; m++) {
    for (const [feature, label] of [["s", "s (px)"], ["k", "κ (1/px)"]]) {
      const fig = document.createElement("figure"), cap = document.createElement("figcaption");
      const c = document.createElement("canvas");
      cap.textContent = `module ${m + 1}: ${label}`;
      c.className = "plot"; c.dataset.module = String(m); c.dataset.feature = feature;
      fig.append(cap, c); box.append(fig);
    }
  }
  plotModules = n;
}

function drawPlots() {
  for (const c of document.querySelectorAll(".plot")) {
    const k = window.devicePixelRatio || 1;
    const r = c.getBoundingClientRect();
    c.width = Math.round(r.width * k); c.height = Math.round(r.height * k);
    const g = c.getContext("2d");
    g.setTransform(k, 0, 0, k, 0, 0);
    const mod = Number(c.dataset.module), col = c.dataset.feature === "s" ? 2 : 3;
    const meas = series.features.filter((p) => p[1] === mod).map((p) => [p[0], p[col]]);
    const ref = series.reference.filter((p) => p[1] === mod && p[4] > 0).map((p) => [p[0], p[col]]);
    const all = meas.concat(ref);
    if (all.length < 2) continue;
    const t0 = Math.min(...all.map((p) => p[0])), t1 = Math.max(...all.map((p) => p[0]));
    let y0 = Math.min(...all.map((p) => p[1])), y1 = Math.max(...all.map((p) => p[1]));
    if (y1 - y0 < 1e-9) { y0 -= 1e-3; y1 += 1e-3; }
    const X = (t) => 30 + (r.width - 36) * (t - t0) / Math.max(t1 - t0, 1e-6);
    const Y = (y) => r.height - 14 - (r.height - 22) * (y - y0) / (y1 - y0);
    g.fillStyle = "#888"; g.font = "10px sans-serif";
    g.fillText(y1.toPrecision(3), 2, 10); g.fillText(y0.toPrecision(3), 2, r.height - 14);
    g.fillText(`${(t1 - t0).toFixed(0)} s`, r.width - 30, r.height - 2);
    for (const [pts, colour] of [[ref, "#ff40ff"], [meas, MODULE_COLOURS[mod % MODULE_COLOURS.length]]]) {
      g.strokeStyle = colour; g.lineWidth = 1.5; g.beginPath();
      pts.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1]))));
      g.stroke();
    }
  }
}

frameLoop();
stateLoop();
