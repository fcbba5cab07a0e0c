// The observer view: start or join a watch run, show its 3D scene (viser, through the app's relay),
// its live metrics and N_v(t) plot, and send its controls over the app's websocket.
"use strict";

// Each lane's colour comes with its status (app.live.scene.LANE_COLOURS): the table, the plot and the 3D
// view use the same one.
const $ = (id) => document.getElementById(id);
const view = { run: null, socket: null, series: [], lanes: [], catalog: null, closedByUs: false, stopped: false, mayStop: false, formFor: null };

function wsUrl(path) {
  return (location.protocol === "https:" ? "wss://" : "ws://") + location.host + path;
}

function fmt(x, digits) {
  return x === null || x === undefined ? "–" : Number(x).toFixed(digits);
}

async function api(method, path, body, headers) {
  const init = { method, headers: Object.assign({}, headers) };
  if (body instanceof FormData) init.body = body;
  else if (body !== undefined) { init.body = JSON.stringify(body); init.headers["Content-Type"] = "application/json"; }
  const r = await fetch(path, init);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) {
    let d = data.detail;
    if (Array.isArray(d)) d = d.map((e) => (e.loc || []).join(".") + ": " + e.msg).join("\n");
    else if (d && typeof d === "object") d = d.message + (d.known ? "\nknown: " + d.known.join(", ") : "");
    throw new Error(d || r.status + " " + r.statusText);
  }
  return data;
}

// ------------------------------------------------------------------------------------------ the form
async function loadCatalog() {
  const c = await api("GET", "/api/catalog");
  view.catalog = c;
  const sc = $("scenario");
  for (const s of c.scenarios) sc.add(new Option(`${s.id} (${s.n_targets} targets)`, s.id));
  sc.value = "webots-a-15";
  for (const p of c.presets) $("preset").add(new Option(p.name, p.name));
  for (const cond of c.conditions) $("conditions").append(new Option(cond));
  const box = $("strategies");
  for (const s of c.strategies) {
    const row = document.createElement("div");
    const id = "s-" + s.name;
    row.innerHTML = `<label title="${s.description}"><input type="checkbox" id="${id}" value="${s.name}"> ${s.name}</label>`;
    if (s.takes_params) {
      const f = document.createElement("input");
      f.type = "file"; f.accept = ".json"; f.id = "p-" + s.name; f.title = "parameter file for " + s.name;
      f.hidden = true;
      row.append(f);
    }
    box.append(row);
    row.querySelector("input[type=checkbox]").addEventListener("change", (e) => {
      const f = $("p-" + s.name);
      if (f) f.hidden = !e.target.checked;
    });
  }
  for (const name of ["adaptive-switch", "frontier", "wall-follow"]) {
    const el = $("s-" + name);
    if (el) { el.checked = true; el.dispatchEvent(new Event("change")); }
  }
}

async function upload(path, file, extra) {
  const fd = new FormData();
  fd.append("file", file);
  for (const [k, v] of Object.entries(extra || {})) fd.append(k, v);
  return api("POST", path, fd);
}

async function gatherRun() {
  // the seed as typed (decimal text): a JS number would round a seed beyond 2^53
  const body = { seed: $("seed").value.trim() || "0", condition: $("condition").value.trim() || null, strategies: [] };
  const preset = $("preset").value;
  if (preset) body.preset = preset;
  const file = $("scenario-file").files[0];
  if (file) body.scenario = (await upload("/api/uploads/scenario", file)).scenario;
  else if (!preset || $("scenario").dataset.touched) body.scenario = $("scenario").value;
  for (const s of view.catalog.strategies) {
    if (!$("s-" + s.name).checked) continue;
    const lane = { name: s.name };
    const pf = $("p-" + s.name);
    if (pf && pf.files[0]) lane.params_upload = (await upload("/api/uploads/params", pf.files[0], { strategy: s.name })).upload_id;
    body.strategies.push(lane);
  }
  return body;
}

async function start(extra) {
  $("form-error").textContent = "";
  try {
    const body = Object.assign(await gatherRun(), extra || {});
    const run = await api("POST", "/api/runs", body);
    // the capability to control this run: kept by this tab only, never in the URL
    sessionStorage.setItem("run-control:" + run.run_id, run.control_token);
    attach(run.run_id);
  } catch (e) {
    $("form-error").textContent = e.message;
  }
}

// ------------------------------------------------------------------------------------------ a run
function attach(runId) {
  view.run = runId;
  view.series = [];
  view.mayStop = false;
  history.replaceState(null, "", "/watch?run=" + runId);
  $("viewer").src = "/viser/?websocket=" + encodeURIComponent(wsUrl("/ws/viser/" + runId));
  $("viewer-hint").hidden = true;
  connectStatus(runId, 0);
}

// The run's status socket. A socket that drops while the run goes on (1006: a network blip, a proxy's
// idle timeout, a busy machine) is opened again, with backoff; the run's state decides what the page says.
function connectStatus(runId, retries) {
  if (view.socket) { view.closedByUs = true; view.socket.close(); }
  view.closedByUs = false;
  view.stopped = false;
  const ws = new WebSocket(wsUrl("/ws/runs/" + runId));
  view.socket = ws;
  ws.onopen = () => {
    retries = 0;
    ws.send(JSON.stringify({ type: "control", token: sessionStorage.getItem("run-control:" + runId) }));
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "status") onStatus(msg);
    else if (msg.type === "control") {
      if (msg.granted) view.mayStop = true;
      enable(msg.granted);
      $("controls").title = msg.granted ? "" : "watching only: whoever started this run (or the experimenter) controls it";
    }
    else if (msg.type === "error") $("run-error").textContent = "refused: " + msg.detail;
    else if (msg.type === "closed") markStopped();
  };
  ws.onclose = (ev) => {
    if (view.closedByUs || view.socket !== ws || view.stopped) return;  // a stopped run stays "stopped"
    if (ev.code === 4404) { $("state").textContent = "no such run"; view.mayStop = false; enable(false); return; }
    if (retries < 5) {
      $("state").textContent = "reconnecting…";
      setTimeout(() => { if (view.socket === ws && view.run === runId) connectStatus(runId, retries + 1); },
        500 * 2 ** retries);
      return;
    }
    $("state").textContent = "disconnected";
    enable(false);
  };
  enable(false);  // until the server grants control
}

function markStopped() {
  view.stopped = true;
  $("state").textContent = "stopped";
  enable(false);
}

function send(cmd) {
  if (view.socket && view.socket.readyState === WebSocket.OPEN) view.socket.send(JSON.stringify(cmd));
}

// Stop goes over HTTP with the run's token, not over the status socket: once control was granted it stays
// available while the socket reconnects (a busy machine drops sockets; the run goes on and can be stopped).
function enable(on) {
  for (const b of $("controls").querySelectorAll("button, select, input")) b.disabled = !on;
  $("stop").disabled = view.stopped || !(on || view.mayStop);
}

// The form says what the run shown is (a run joined from the list, a link, a replay): its world, condition,
// seed and strategies, once per run, so Start from there repeats it (the fields are the user's after that).
function followForm(s) {
  if ([...$("scenario").options].some((o) => o.value === s.scenario)) $("scenario").value = s.scenario;
  $("condition").value = s.condition;
  $("seed").value = s.seed_text;
  const names = new Set(s.lanes.map((l) => l.strategy).filter((n) => n !== "replay"));
  for (const box of $("strategies").querySelectorAll("input[type=checkbox]")) {
    box.checked = names.has(box.value);
    const f = $("p-" + box.value);
    if (f) f.hidden = !box.checked;
  }
}

function onStatus(s) {
  if (view.formFor !== view.run) { view.formFor = view.run; followForm(s); }
  $("state").textContent = s.state + (s.state === "running" ? " · " + s.speed : "");
  $("run-label").textContent = `${s.scenario} · ${s.condition} · t = ${fmt(s.t_s, 1)} / ${fmt(s.horizon_s, 0)} s`;
  // whole and selectable in one click; rewritten only when it changes, so a selection survives the updates
  if ($("run-seed").textContent !== s.seed_text) $("run-seed").textContent = s.seed_text;
  $("pause").textContent = s.state === "paused" ? "Resume" : "Pause";
  $("pause").dataset.paused = s.state === "paused" ? "1" : "";
  for (const b of document.querySelectorAll("[data-speed]")) b.classList.toggle("on", b.dataset.speed === s.speed);
  $("rays").checked = s.depth_rays;
  $("run-error").textContent = s.error ? "run error: " + s.error : "";
  if (s.series_reset || view.series.length !== s.lanes.length) view.series = s.lanes.map(() => []);
  s.series_tail.forEach((tail, i) => { view.series[i].push(...tail); });
  const follow = $("follow");
  if (follow.options.length !== s.lanes.length + 1) {
    follow.length = 1;
    s.lanes.forEach((l, i) => follow.add(new Option(l.label, String(i))));
  }
  follow.value = s.follow === null ? "" : String(s.follow);
  const tbody = $("metrics").querySelector("tbody");
  tbody.innerHTML = "";
  s.lanes.forEach((l, i) => {
    const tr = document.createElement("tr");
    const note = l.error ? "⚠ " + l.error : (l.done ? l.end_reason : "");
    const eta = l.short_path && l.eta_v !== null
      ? `<span class="flag" title="D under 2 m: η_v says little this early">${fmt(l.eta_v, 3)}*</span>`
      : fmt(l.eta_v, 3);
    tr.innerHTML = `<td><i class="swatch" style="background:${l.colour}"></i>${l.label}</td>
      <td>${fmt(l.t_s, 1)}</td><td>${fmt(l.D_m, 1)}</td><td>${l.N_v}/${l.N}</td><td>${l.correct}</td>
      <td>${l.J}</td><td>${fmt(l.B_bits, 2)}</td><td>${eta}</td><td>${fmt(l.contact_s, 1)}</td>
      <td>${l.mode || "–"}</td><td class="muted note" title="${note}">${note}</td>`;
    tbody.append(tr);
  });
  view.lanes = s.lanes;
  view.horizon = s.horizon_s;
  drawPlot();
}

function drawPlot() {
  const cv = $("plot");
  const ctx = cv.getContext("2d");
  const w = cv.width, h = cv.height, pad = 28;
  ctx.clearRect(0, 0, w, h);
  const n = Math.max(1, ...view.lanes.map((l) => l.N));
  const tmax = Math.max(1, view.horizon || 1);
  ctx.strokeStyle = "#d0d7de"; ctx.fillStyle = "#656d76"; ctx.font = "11px system-ui";
  ctx.beginPath(); ctx.moveTo(pad, 6); ctx.lineTo(pad, h - pad); ctx.lineTo(w - 6, h - pad); ctx.stroke();
  ctx.fillText(String(n), 6, 12); ctx.fillText("0", 14, h - pad); ctx.fillText(tmax.toFixed(0) + " s", w - 40, h - 10);
  view.series.forEach((pts, i) => {
    if (!pts.length) return;
    ctx.strokeStyle = (view.lanes[i] || {}).colour || "#888"; ctx.lineWidth = 2; ctx.beginPath();
    pts.forEach(([t, nv], j) => {
      const x = pad + (w - pad - 6) * (t / tmax), y = (h - pad) - (h - pad - 6) * (nv / n);
      if (j === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    });
    ctx.stroke();
  });
}

async function refreshLive() {
  try {
    const runs = await api("GET", "/api/runs");
    const el = $("live-runs");
    el.innerHTML = runs.length ? "" : "none";
    for (const r of runs) {
      const a = document.createElement("a");
      a.href = "#"; a.textContent = `${r.scenario} · ${r.condition} · ${r.lanes.length} strategies (${r.state})`;
      a.onclick = (e) => { e.preventDefault(); attach(r.run_id); };
      el.append(a, document.createElement("br"));
    }
  } catch (e) { /* the list is a convenience */ }
}

// ------------------------------------------------------------------------------------------ wiring
// Nothing of viser's own interface over the worlds (its control panel, which shows the relay's address, Save
// Canvas, Dev Settings, notifications such as "Software WebGL rendering detected"): only its canvases, which
// take the mouse (orbit, zoom) and draw the lanes' names. The controls are this page's, beside the view.
$("viewer").addEventListener("load", () => {
  try {
    const doc = $("viewer").contentDocument;
    const style = doc.createElement("style");
    style.textContent = "body * { visibility: hidden !important; } canvas { visibility: visible !important; }";
    doc.head.append(style);
  } catch (e) { /* same origin: never happens */ }
});
$("start-form").addEventListener("submit", (e) => { e.preventDefault(); start(); });
$("scenario").addEventListener("change", () => { $("scenario").dataset.touched = "1"; });
$("replay").addEventListener("click", () => {
  const sid = $("replay-session").value.trim();
  if (!sid) { $("form-error").textContent = "give a session id to replay"; return; }
  start({ replay_session: sid, scenario: undefined });
});
$("pause").addEventListener("click", () => send({ type: $("pause").dataset.paused ? "resume" : "pause" }));
$("step").addEventListener("click", () => send({ type: "step" }));
for (const b of document.querySelectorAll("[data-speed]")) b.addEventListener("click", () => send({ type: "speed", value: b.dataset.speed }));
$("restart").addEventListener("click", () => send({ type: "restart" }));
$("new-seed").addEventListener("click", () => send({ type: "new_seed" }));
$("follow").addEventListener("change", () => send({ type: "follow", lane: $("follow").value === "" ? null : Number($("follow").value) }));
$("rays").addEventListener("change", () => send({ type: "depth_rays", on: $("rays").checked }));
$("stop").addEventListener("click", async () => {
  if (!view.run) return;
  try {
    await api("DELETE", "/api/runs/" + view.run, undefined, { "X-Run-Token": sessionStorage.getItem("run-control:" + view.run) || "" });
    markStopped();
  } catch (e) { $("run-error").textContent = e.message; }
});

loadCatalog().then(() => {
  const runId = new URLSearchParams(location.search).get("run");
  if (runId) attach(runId);
}).catch((e) => { $("form-error").textContent = "could not load the catalog: " + e.message; });
refreshLive();
setInterval(refreshLive, 5000);
