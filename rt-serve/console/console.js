// The console of rt-runner's target service: status, runs, start form, live scopes,
// tuning. Everything it needs is served by the binary; it draws on <canvas> itself.
"use strict";

const WINDOW_S = 10;           // the scopes' time window
const API = "/api/v1";

// The page's state, read by tests (and handy in the browser's console).
const consoleState = {
  framesReceived: 0,
  framesDrawn: 0,
  lostFrames: 0,
  runId: null,
  liveState: "idle",         // idle | connecting | live | ended
  lastChangeStep: null,
  lastChange: null,           // {name, value, step}
  lastReportUrl: null,
  runs: [],
  errors: [],
};
window.consoleState = consoleState;

let token = sessionStorage.getItem("rt-runner-token");
let live = null;               // {id, ws, scopes: Map(column -> scope), periodS}

const $ = (id) => document.getElementById(id);

function showError(text) {
  const e = $("error-line");
  if (text) { consoleState.errors.push(text); e.textContent = text; e.hidden = false; }
  else { e.hidden = true; }
}

async function api(method, path, body) {
  const headers = {};
  if (token) headers["Authorization"] = "Bearer " + token;
  const init = { method, headers };
  if (method === "POST") {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body === undefined ? {} : body);
  }
  const r = await fetch(API + path, init);
  let data = null;
  try { data = await r.json(); } catch (_) { data = null; }
  if (r.status === 401) {
    $("token-box").hidden = false;
    throw new Error("the service wants a token: " + ((data && data.error) || "401"));
  }
  if (!r.ok) throw new Error(path + ": HTTP " + r.status + ": " + ((data && data.error) || ""));
  return data;
}

// --- target and runs -------------------------------------------------------------

async function refresh() {
  try {
    const t = await api("GET", "/target");
    $("token-box").hidden = true;
    $("target-line").textContent = t.host + " · rt-runner " + t.version + " · " + t.cpus + " CPUs · " + t.kernel;
    const v = (t.doctor && t.doctor.verdict) || {};
    const d = $("doctor-line");
    d.textContent = "doctor: " + (v.text || "unknown");
    d.className = v.status || "";
    const runs = await api("GET", "/runs");
    consoleState.runs = runs.runs;
    renderRuns(runs.runs);
    const current = t.run && t.run.id;
    if (current && (!live || live.id !== current)) connectLive(current);
    if (!current && live && live.ended) { /* keep the last view */ }
    showError(null);
  } catch (e) {
    showError(e.message);
  }
}

let shownRuns = "";

function renderRuns(runs) {
  // Rebuilt only when something changed, so a link does not vanish under the pointer.
  const key = JSON.stringify(runs);
  if (key === shownRuns) return;
  shownRuns = key;
  const body = $("runs-body");
  body.textContent = "";
  for (const r of runs) {
    const tr = document.createElement("tr");
    tr.dataset.id = r.id;
    for (const v of [r.id, r.status, r.cycles, r.deadline_misses, r.stop_reason]) {
      const td = document.createElement("td");
      td.textContent = v === null || v === undefined ? "-" : String(v);
      tr.appendChild(td);
    }
    const td = document.createElement("td");
    if (r.status === "finished") {
      const a = document.createElement("a");
      a.href = "#";
      a.textContent = "report.html";
      a.className = "report-link";
      a.addEventListener("click", (ev) => { ev.preventDefault(); openReport(r.id); });
      td.appendChild(a);
    }
    tr.appendChild(td);
    body.appendChild(tr);
  }
}

async function openReport(id) {
  try {
    const t = await api("POST", "/tickets", { kind: "view", run: id });
    const url = API + "/view/" + t.ticket + "/report.html";
    consoleState.lastReportUrl = url;
    window.open(url, "_blank");
  } catch (e) { showError(e.message); }
}

async function loadRunFiles() {
  try {
    const f = await api("GET", "/runfiles");
    const sel = $("start-file");
    sel.textContent = "";
    const none = document.createElement("option");
    none.value = ""; none.textContent = "(choose)";
    sel.appendChild(none);
    for (const name of f.run_files) {
      const o = document.createElement("option");
      o.value = name; o.textContent = name;
      sel.appendChild(o);
    }
  } catch (e) { showError(e.message); }
}

async function startRun(ev) {
  ev.preventDefault();
  const req = {};
  const bundle = $("start-bundle").value.trim();
  if (bundle) req.bundle = bundle; else req.run_file = $("start-file").value;
  const steps = $("start-steps").value, period = $("start-period").value;
  if (steps) req.steps = Number(steps);
  if (period) req.period_us = Number(period);
  try {
    const r = await api("POST", "/runs", req);
    connectLive(r.id);
    refresh();
  } catch (e) { showError(e.message); }
}

// --- live view -------------------------------------------------------------------

async function connectLive(id) {
  if (live && live.ws) live.ws.close();
  live = { id, ws: null, scopes: new Map(), periodS: 0.001, ended: false };
  consoleState.runId = id;
  consoleState.liveState = "connecting";
  $("live").hidden = false;
  $("live-id").textContent = id;
  $("scopes").textContent = "";
  $("tuning").textContent = "";
  try {
    const run = await api("GET", "/runs/" + id);
    const s = run.live || {};
    // The scopes scroll in run time (steps x period), which is wall-clock time; a free run
    // (period 0) falls back to the plugins' sample time.
    live.periodS = s.period_ns ? s.period_ns / 1e9 : (s.sample_time_s || 0.001);
    renderTuning(id, s.tunable || {});
    const t = await api("POST", "/tickets", { kind: "live", run: id });
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const ws = new WebSocket(proto + "//" + location.host + API + "/runs/" + id + "/live?ticket=" + t.ticket, ["rt-runner.v1"]);
    live.ws = ws;
    const mine = live;
    ws.onmessage = (m) => { if (live === mine) onMessage(JSON.parse(m.data)); };
    ws.onclose = () => {
      if (live === mine) { consoleState.liveState = "ended"; live.ended = true; setTimeout(refresh, 300); }
    };
  } catch (e) {
    showError(e.message);
    consoleState.liveState = "idle";
  }
}

function renderTuning(id, tunable) {
  const box = $("tuning");
  for (const [name, p] of Object.entries(tunable)) {
    const row = document.createElement("div");
    row.className = "param";
    row.dataset.name = name;
    const label = document.createElement("code");
    label.textContent = name;
    const range = document.createElement("input");
    range.type = "range";
    const num = document.createElement("input");
    num.type = "number";
    for (const el of [range, num]) {
      if (p.min !== null && p.min !== undefined) el.min = p.min;
      if (p.max !== null && p.max !== undefined) el.max = p.max;
      el.step = "any";
      el.value = p.value;
    }
    range.addEventListener("input", () => { num.value = range.value; });
    num.addEventListener("input", () => { range.value = num.value; });
    const limits = document.createElement("span");
    limits.className = "hint";
    limits.textContent = "[" + p.min + ", " + p.max + "]";
    const apply = document.createElement("button");
    apply.type = "button";
    apply.textContent = "Apply";
    apply.className = "apply";
    const took = document.createElement("span");
    took.className = "took";
    apply.addEventListener("click", async () => {
      const value = Number(num.value);
      const dot = name.lastIndexOf(".");
      const body = {};
      body[name.slice(0, dot)] = {};
      body[name.slice(0, dot)][name.slice(dot + 1)] = value;
      try {
        const r = await api("POST", "/runs/" + id + "/parameters", body);
        took.textContent = "= " + value + " at step " + r.step;
        consoleState.lastChangeStep = r.step;
        consoleState.lastChange = { name, value, step: r.step };
        showError(null);
      } catch (e) { took.textContent = ""; showError(e.message); }
    });
    row.append(label, range, num, limits, apply, took);
    box.appendChild(row);
  }
}

function fmtNs(ns) {
  if (ns === null || ns === undefined) return "-";
  return (ns / 1000).toFixed(1) + " us";
}

function onMessage(m) {
  if (m.type === "subscribed") { consoleState.liveState = "live"; return; }
  if (m.type === "end") {
    consoleState.liveState = "ended";
    live.ended = true;
    $("f-step").textContent += " (ended: " + (m.stop_reason || "") + ")";
    return;
  }
  if (m.type !== "frame") return;
  consoleState.framesReceived += 1;
  consoleState.lostFrames += m.lost_frames || 0;
  const t = m.last_step * live.periodS;
  for (const [col, v] of Object.entries(m.signals || {})) {
    let s = live.scopes.get(col);
    if (!s) s = addScope(col);
    s.points.push({ t, min: v.min, max: v.max, last: v.last });
    while (s.points.length > 0 && s.points[0].t < t - WINDOW_S) s.points.shift();
  }
  live.latest = m;
  live.tNow = t;
}

// Drawing is paced by a timer, not by the frames: at most DRAW_HZ redraws a second, each
// of everything received since the last one, so a slow machine draws less often rather
// than falling behind.
const DRAW_HZ = 10;
setInterval(() => {
  if (!live || !live.latest) return;
  const m = live.latest;
  live.latest = null;
  drawFrame(m, live.tNow);
}, 1000 / DRAW_HZ);

function drawFrame(m, t) {
  $("f-step").textContent = m.last_step;
  $("f-cycles").textContent = m.cycles;
  $("f-misses").textContent = m.deadline_misses;
  $("f-skipped").textContent = m.skipped_periods;
  $("f-drops").textContent = m.ring_drops;
  $("f-lost").textContent = consoleState.lostFrames;
  const l = m.latency_ns || {};
  $("f-latency").textContent = fmtNs(l.p50) + " / " + fmtNs(l.p99) + " / " + fmtNs(l.max);
  const c = m.calls_ns || {};
  const mx = (k) => (c[k] ? fmtNs(c[k].max) : "-");
  $("f-calls").textContent = mx("obs") + " / " + mx("opt") + " / " + mx("sim");
  draw(t);
}

function addScope(col) {
  const div = document.createElement("div");
  div.className = "scope";
  const name = document.createElement("div");
  name.className = "name";
  const n = document.createElement("span");
  n.textContent = col;
  const val = document.createElement("span");
  name.append(n, val);
  const canvas = document.createElement("canvas");
  div.append(name, canvas);
  $("scopes").appendChild(div);
  const s = { col, canvas, val, points: [] };
  live.scopes.set(col, s);
  return s;
}

function draw(tNow) {
  for (const s of live.scopes.values()) drawScope(s, tNow);
  consoleState.framesDrawn += 1;
}

function drawScope(s, tNow) {
  const c = s.canvas;
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(100, Math.round(c.clientWidth * dpr)), h = Math.max(40, Math.round(c.clientHeight * dpr));
  if (c.width !== w) c.width = w;
  if (c.height !== h) c.height = h;
  const g = c.getContext("2d");
  g.clearRect(0, 0, w, h);
  const pts = s.points;
  if (pts.length === 0) return;
  let lo = Infinity, hi = -Infinity;
  for (const p of pts) { if (p.min < lo) lo = p.min; if (p.max > hi) hi = p.max; }
  if (!isFinite(lo) || !isFinite(hi)) return;
  if (hi - lo < 1e-12) { hi += 0.5; lo -= 0.5; }
  const pad = (hi - lo) * 0.08; lo -= pad; hi += pad;
  const t0 = tNow - WINDOW_S;
  const x = (t) => ((t - t0) / WINDOW_S) * (w - 1);
  const y = (v) => h - 1 - ((v - lo) / (hi - lo)) * (h - 1);
  // grid: a line a second, the zero line
  g.strokeStyle = "#eef1f4"; g.lineWidth = 1;
  for (let k = Math.ceil(t0); k <= tNow; k++) { g.beginPath(); g.moveTo(x(k), 0); g.lineTo(x(k), h); g.stroke(); }
  if (lo < 0 && hi > 0) { g.strokeStyle = "#d0d7de"; g.beginPath(); g.moveTo(0, y(0)); g.lineTo(w, y(0)); g.stroke(); }
  // min/max band
  g.fillStyle = "rgba(9, 105, 218, 0.22)";
  g.beginPath();
  g.moveTo(x(pts[0].t), y(pts[0].max));
  for (const p of pts) g.lineTo(x(p.t), y(p.max));
  for (let i = pts.length - 1; i >= 0; i--) g.lineTo(x(pts[i].t), y(pts[i].min));
  g.closePath();
  g.fill();
  // last values
  g.strokeStyle = "#0969da"; g.lineWidth = 1.5 * dpr;
  g.beginPath();
  pts.forEach((p, i) => (i === 0 ? g.moveTo(x(p.t), y(p.last)) : g.lineTo(x(p.t), y(p.last))));
  g.stroke();
  g.fillStyle = "#667"; g.font = (10 * dpr) + "px monospace";
  g.fillText(hi.toPrecision(4), 3, 11 * dpr);
  g.fillText(lo.toPrecision(4), 3, h - 3);
  s.val.textContent = pts[pts.length - 1].last.toPrecision(6);
}

// --- wiring ------------------------------------------------------------------------

$("token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  token = $("token-input").value.trim();
  sessionStorage.setItem("rt-runner-token", token);
  $("token-input").value = "";
  loadRunFiles();
  refresh();
});
$("start-form").addEventListener("submit", startRun);
$("stop-button").addEventListener("click", async () => {
  if (!live) return;
  try { await api("POST", "/runs/" + live.id + "/stop", {}); } catch (e) { showError(e.message); }
});

loadRunFiles();
refresh();
setInterval(refresh, 2000);
