// gridsentry console: draws /api/info as a single-line diagram, then follows the live stream
// (/api/stream, server-sent events) or, over a recorded log, the frame the slider selects
// (/api/state?frame=K). No dependencies.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const CHART_POINTS = 600;
const REPLAY_FPS = 5;

let info = null;
let pos = [];           // substation index -> [x, y] in diagram units
let lineEls = [];       // per line: {line, rho, why}
let subEls = [];        // per substation: {c, ring}
let events = [];        // oldest first (live: appended)
let history = [];       // oldest first
let frame = 0, frames = 0, playing = null;

function el(tag, attrs, parent) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function fmt(x, digits) {
  return (x === null || x === undefined || Number.isNaN(x)) ? "–" : Number(x).toFixed(digits);
}

function layout() {
  const xs = info.substations.map((s) => s.x), ys = info.substations.map((s) => s.y);
  const minx = Math.min(...xs), maxx = Math.max(...xs), miny = Math.min(...ys), maxy = Math.max(...ys);
  const w = 1000, h = 700, pad = 60;
  const sx = (w - 2 * pad) / Math.max(maxx - minx, 1e-9), sy = (h - 2 * pad) / Math.max(maxy - miny, 1e-9);
  const s = Math.min(sx, sy);
  const ox = (w - s * (maxx - minx)) / 2, oy = (h - s * (maxy - miny)) / 2;
  // grid2op's layouts have y upwards; SVG's y goes down.
  pos = info.substations.map((p) => [ox + s * (p.x - minx), h - (oy + s * (p.y - miny))]);
}

function drawDiagram() {
  const svg = $("diagram");
  svg.replaceChildren();
  layout();
  const gLines = el("g", {id: "lines"}, svg), gSubs = el("g", {id: "subs"}, svg);
  const pairCount = {};
  lineEls = info.lines.map((ln, k) => {
    const a = ln.or_sub, b = ln.ex_sub;
    const key = Math.min(a, b) + "-" + Math.max(a, b);
    const n = pairCount[key] = (pairCount[key] || 0) + 1;
    const [x1, y1] = pos[a] || [0, 0], [x2, y2] = pos[b] || [0, 0];
    // Parallel lines between the same substations are drawn side by side.
    const dx = x2 - x1, dy = y2 - y1, len = Math.hypot(dx, dy) || 1;
    const off = (n - 1) * 9 * (n % 2 ? 1 : -1);
    const nx = -dy / len * off, ny = dx / len * off;
    const g = el("g", {"class": "line", "data-name": ln.name, "data-index": k}, gLines);
    const line = el("line", {"class": "l ok", x1: x1 + nx, y1: y1 + ny, x2: x2 + nx, y2: y2 + ny}, g);
    const title = el("title", {}, line);
    title.textContent = ln.name;
    const mx = (x1 + x2) / 2 + nx, my = (y1 + y2) / 2 + ny;
    const rho = el("text", {"class": "rho", x: mx + 4, y: my - 4}, g);
    const why = el("text", {"class": "why", x: mx + 4, y: my + 12}, g);
    return {g, line, title, rho, why, name: ln.name};
  });
  subEls = info.substations.map((s, k) => {
    const [x, y] = pos[k];
    const g = el("g", {"class": "sub", "data-name": s.name}, gSubs);
    const c = el("circle", {"class": "sub", cx: x, cy: y, r: 13}, g);
    const ring = el("circle", {"class": "split2", cx: x, cy: y, r: 18, visibility: "hidden"}, g);
    const t = el("text", {x: x + 16, y: y - 14}, g);
    t.textContent = s.name;
    const title = el("title", {}, c);
    title.textContent = s.name;
    return {g, c, ring, title};
  });
}

const WHY = {attack: "attacked", protection_trip: "tripped", maintenance: "maintenance", switched: "off"};

function renderState(s) {
  $("step").textContent = s.step ?? "–";
  $("scenario").textContent = s.scenario ? "(" + s.scenario + ")" : "";
  const mr = $("max-rho");
  mr.textContent = s.max_rho == null ? "–" : fmt(100 * s.max_rho, 1) + " %";
  mr.className = s.max_rho >= 1 ? "over" : s.max_rho >= 0.8 ? "warn" : "";
  (s.lines || []).forEach((ln, k) => {
    const e = lineEls[k];
    if (!e) return;
    const cls = ln.connected ? (ln.rho >= 1 ? "over" : ln.rho >= 0.8 ? "warn" : "ok") : "out " + ln.reason_out;
    e.line.setAttribute("class", "l " + cls);
    e.g.dataset.rho = ln.rho;
    e.g.dataset.connected = ln.connected;
    e.g.dataset.reason = ln.reason_out || "";
    e.rho.textContent = ln.connected ? fmt(100 * ln.rho, 0) + "%" : "";
    e.why.textContent = ln.connected ? "" : WHY[ln.reason_out] || ln.reason_out;
    e.why.setAttribute("class", "why");
    e.why.style.fill = ln.connected ? "" : getComputedStyle(e.line).stroke;
    e.title.textContent = ln.name + (ln.connected ? ": rho " + fmt(ln.rho, 3) : ": out (" + (WHY[ln.reason_out] || ln.reason_out) + ")");
  });
  (s.substations || []).forEach((sub, k) => {
    const e = subEls[k];
    if (!e) return;
    e.c.setAttribute("class", sub.split ? "sub split" : "sub");
    e.ring.setAttribute("visibility", sub.split ? "visible" : "hidden");
    e.g.dataset.split = sub.split;
    e.title.textContent = sub.name + (sub.split ? ": busbar split " + JSON.stringify(sub.buses) : "");
  });
  const r = s.recommendation;
  if (r) {
    $("rec-text").textContent = r.description;
    $("rec-panel").className = r.kind === "do_nothing" ? "" : "act";
    $("rec-panel").dataset.step = r.step;
    $("rec-reason").textContent = r.reason;
    $("rec-rho").textContent = "max rho " + fmt(r.current_max_rho, 3) + " now → " + fmt(r.simulated_max_rho, 3) + " with it (step " + r.step + ", " + r.latency_us + " µs)";
    const body = $("candidates").querySelector("tbody");
    body.replaceChildren();
    for (const c of r.candidates) {
      const tr = document.createElement("tr");
      tr.innerHTML = "<td></td><td class=num></td><td class=num></td>";
      tr.children[0].textContent = c.description + (c.simulated_game_over ? " (game over)" : "");
      tr.children[1].textContent = fmt(c.simulated_max_rho, 3);
      tr.children[2].textContent = fmt(c.probability, 2);
      body.appendChild(tr);
    }
  }
  const st = s.status;
  if (st) {
    $("status-state").textContent = st.node + ": " + st.state;
    $("status-received").textContent = st.received;
    $("status-rejected").textContent = st.rejected + (st.reject_reasons.length ? " (" + st.reject_reasons.join(", ") + ")" : "");
    $("status-published").textContent = st.published;
    $("status-dropped").textContent = st.dropped;
    $("status-latency").textContent = fmt(st.latency_p50_us, 0) + " / " + fmt(st.latency_p99_us, 0) + " µs";
  }
  if (r) $("status-model").textContent = r.model_id;
}

function renderEvents() {
  const ol = $("events");
  ol.replaceChildren();
  for (const e of events.slice(-300).reverse()) {
    const li = document.createElement("li");
    li.className = e.kind;
    li.dataset.kind = e.kind;
    li.dataset.step = e.step;
    li.dataset.line = e.line_name || "";
    const what = e.line_name ? " " + e.line_name : "";
    const dur = e.duration ? " for " + e.duration + " steps" : "";
    li.textContent = "step " + e.step + ": " + e.kind.replace(/_/g, " ") + what + dur + (e.detail ? " — " + e.detail : "");
    ol.appendChild(li);
  }
}

function renderChart() {
  const svg = $("chart");
  svg.replaceChildren();
  const pts = history.slice(-CHART_POINTS);
  if (!pts.length) return;
  const top = Math.max(1.2, ...pts.map((p) => p.max_rho));
  const w = 1000, h = 180, n = Math.max(pts.length - 1, 1);
  const X = (k) => (k / n) * w, Y = (v) => h - (v / top) * (h - 8) - 4;
  el("line", {"class": "limit", x1: 0, x2: w, y1: Y(1), y2: Y(1)}, svg);
  el("polyline", {points: pts.map((p, k) => X(k) + "," + Y(p.max_rho)).join(" ")}, svg);
  pts.forEach((p, k) => {
    if (p.attack) el("path", {"class": "attack", "data-step": p.step, d: `M${X(k)},${Y(p.max_rho) - 9} l-5,9 l10,0 z`}, svg);
    if (p.action) el("circle", {"class": "action", "data-step": p.step, cx: X(k), cy: Y(p.max_rho), r: 3.5}, svg);
  });
}

async function getJSON(path) {
  const r = await fetch(path);
  if (!r.ok) throw new Error(path + ": " + r.status);
  return r.json();
}

async function loadInfo() {
  for (;;) {
    try {
      info = await getJSON("/api/info");
      break;
    } catch (e) {
      $("conn").textContent = "waiting for the grid…";
      await new Promise((res) => setTimeout(res, 500));
    }
  }
  $("grid-id").textContent = info.grid_id;
  $("mode").textContent = info.mode;
  document.body.dataset.mode = info.mode;
  drawDiagram();
}

function startLive() {
  const src = new EventSource("/api/stream");
  src.addEventListener("update", (m) => {
    const u = JSON.parse(m.data);
    if (u.events.length) { events = events.concat(u.events).slice(-2000); renderEvents(); }
    if (u.history.length) { history = history.concat(u.history).slice(-CHART_POINTS * 4); renderChart(); }
    renderState(u.state);
    document.body.dataset.updates = (Number(document.body.dataset.updates || 0) + 1).toString();
  });
  src.onopen = () => { $("conn").textContent = "live"; $("conn").className = "badge live"; };
  src.onerror = () => { $("conn").textContent = "disconnected (retrying)"; $("conn").className = "badge down"; };
}

async function showFrame(k) {
  frame = Math.max(0, Math.min(frames - 1, k));
  $("slider").value = frame;
  const lab = info.frames[frame] || {step: frame, scenario: ""};
  $("frame-label").textContent = "frame " + frame + " / " + (frames - 1) + " · step " + lab.step;
  const [s, ev, hi] = await Promise.all([
    getJSON("/api/state?frame=" + frame), getJSON("/api/events?frame=" + frame), getJSON("/api/history?frame=" + frame)]);
  events = ev; history = hi;
  renderState(s); renderEvents(); renderChart();
  document.body.dataset.frame = frame;
}

function startReplay() {
  frames = info.frames.length;
  $("replay-bar").hidden = false;
  $("conn").hidden = true;
  const slider = $("slider");
  slider.max = frames - 1;
  slider.addEventListener("input", () => showFrame(Number(slider.value)));
  $("first").onclick = () => showFrame(0);
  $("last").onclick = () => showFrame(frames - 1);
  $("back").onclick = () => showFrame(frame - 1);
  $("fwd").onclick = () => showFrame(frame + 1);
  $("play").onclick = () => {
    if (playing) { clearInterval(playing); playing = null; $("play").textContent = "play"; return; }
    $("play").textContent = "pause";
    playing = setInterval(() => {
      if (frame >= frames - 1) { clearInterval(playing); playing = null; $("play").textContent = "play"; return; }
      showFrame(frame + 1);
    }, 1000 / REPLAY_FPS);
  };
  showFrame(0);
}

(async () => {
  await loadInfo();
  if (info.mode === "replay") startReplay(); else startLive();
})();
