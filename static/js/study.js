// The participant's page: consent, instructions, the passive task, active training, the 3D hunt.
// The server decides what comes next (GET view); this page shows it and sends what the participant did.
// Passive answers wait in an IndexedDB queue until the server acknowledges them, and are re-sent after a
// network failure or a reload (the server stores a trial id once). When the server goes away (a crash, a
// restart) the page waits for it and carries on by itself (recover), no reload needed.
"use strict";

const STUDY = decodeURIComponent(location.pathname.split("/")[2] || "");
const API = `/api/study/${encodeURIComponent(STUDY)}`;
const WS_BASE = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}`;
const screen = document.getElementById("screen");
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// -- the answer queue (IndexedDB; localStorage when IndexedDB is unavailable) ----------------------------
const queue = (() => {
  let dbp = null;
  function db() {
    if (!dbp) {
      dbp = new Promise((resolve, reject) => {
        const req = indexedDB.open("treasurehunt", 1);
        req.onupgradeneeded = () => req.result.createObjectStore("answers", { keyPath: "id" });
        req.onsuccess = () => resolve(req.result);
        req.onerror = () => reject(req.error);
      });
    }
    return dbp;
  }
  async function tx(mode, fn) {
    const d = await db();
    return new Promise((resolve, reject) => {
      const t = d.transaction("answers", mode);
      const out = fn(t.objectStore("answers"));
      t.oncomplete = () => resolve(out && out.result);
      t.onerror = () => reject(t.error);
    });
  }
  const key = `treasurehunt:${STUDY}:answers`;
  const ls = {
    all: async () => Object.values(JSON.parse(localStorage.getItem(key) || "{}")),
    put: async (a) => { const m = JSON.parse(localStorage.getItem(key) || "{}"); m[a.id] = a; localStorage.setItem(key, JSON.stringify(m)); },
    del: async (id) => { const m = JSON.parse(localStorage.getItem(key) || "{}"); delete m[id]; localStorage.setItem(key, JSON.stringify(m)); },
  };
  const idb = {
    all: () => tx("readonly", (s) => s.getAll()),
    put: (a) => tx("readwrite", (s) => s.put(a)),
    del: (id) => tx("readwrite", (s) => s.delete(id)),
  };
  const impl = typeof indexedDB === "undefined" ? ls : idb;
  return {
    all: async () => (await impl.all()).filter((a) => a.study === STUDY),
    put: impl.put,
    del: impl.del,
  };
})();

async function api(path, body, method) {
  const r = await fetch(API + path, {
    method: method || (body === undefined ? "GET" : "POST"),
    headers: body === undefined ? {} : { "Content-Type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
    credentials: "same-origin",
  });
  const data = await r.json().catch(() => ({}));
  if (!r.ok) {
    const e = new Error(data.detail || r.statusText);
    e.status = r.status;
    e.retryMs = r.headers.get("Retry-After-Ms");
    throw e;
  }
  return data;
}

// Send one queued answer until the server has it: a network failure is retried, a refusal is final.
async function deliver(answer, onWait) {
  const body = { id: answer.id, response: answer.response, rt_ms: answer.rt_ms, timed_out: answer.timed_out };
  for (let attempt = 0; ; attempt++) {
    try {
      const ack = await api("/passive/answer", body);
      await queue.del(answer.id);
      return ack;
    } catch (e) {
      if (e.status && e.status < 500) { await queue.del(answer.id); return { refused: e.message }; }
      if (onWait) onWait(attempt);
      await sleep(Math.min(500 * 2 ** attempt, 5000));
    }
  }
}

async function flushQueue() {
  const pending = (await queue.all()).sort((a, b) => a.sent_at - b.sent_at);
  for (const a of pending) await deliver(a);
}

// -- screens ---------------------------------------------------------------------------------------------
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  Object.assign(e, attrs || {});
  for (const c of children) e.append(c);
  return e;
}
function show(...children) {
  document.getElementById("hunt").hidden = true;
  screen.hidden = false;
  screen.replaceChildren(...children);
}
function progress(view) {
  // the progress bar: the parts done of the protocol's steps; the end page says "complete", not "part 7 of 7"
  const done = view.kind === "done";
  if (view.n_steps) {
    document.getElementById("study-progress").textContent = done ? "complete" : `part ${Math.min(view.step + 1, view.n_steps)} of ${view.n_steps}`;
    const bar = document.getElementById("study-progress-bar");
    bar.max = view.n_steps;
    bar.value = done ? view.n_steps : Math.min(view.step, view.n_steps);
    bar.hidden = false;
  }
  if (view.study) document.getElementById("study-name").textContent = view.study;
  document.getElementById("pilot-banner").hidden = !view.pilot;
}
function waitKey(keys) {
  return new Promise((resolve) => {
    function on(ev) {
      if (keys.includes(ev.key)) { ev.preventDefault(); document.removeEventListener("keydown", on); resolve(ev.key); }
    }
    document.addEventListener("keydown", on);
  });
}

async function render(view) {
  progress(view);
  // the step kinds that have a module of their own (static/js/steps/<kind>.js)
  if (window.STEPS && window.STEPS[view.kind]) return window.STEPS[view.kind](view);
  if (view.kind === "instructions") return instructions(view);
  if (view.kind === "passive") return passive(view);
  if (view.kind === "active_training") return activeTraining(view);
  if (view.kind === "active") return active(view);
  if (view.kind === "done") return show(el("h1", { textContent: "Thank you" }), el("p", { className: "text", textContent: view.text }));
  show(el("p", { className: "error", textContent: `unknown step ${view.kind}` }));
}

async function instructions(view) {
  const go = el("button", { className: "primary", type: "button", textContent: "Continue", id: "continue" });
  show(el("h1", { textContent: view.title }), el("p", { className: "text", textContent: view.text }),
    el("p", { className: "muted", textContent: "Press Space or click Continue." }), go);
  await Promise.race([new Promise((r) => go.addEventListener("click", r, { once: true })), waitKey([" ", "Enter"])]);
  go.disabled = true;
  render(await api("/advance", { step: view.step }));
}

// -- the passive task --------------------------------------------------------------------------------
const COLOURS = { blue: "#1f5fd1", orange: "#f08a00" };
function drawStimulus(ctx, cx, cy, size, cues, names) {
  // the four cues: colour (fill), shape (circle / square), contour (solid / dashed), line orientation
  const v = {};
  names.forEach((c, i) => { v[c.name] = c.values[cues[i]]; });
  const outline = () => {
    ctx.beginPath();
    if (v.shape === "circle") ctx.arc(cx, cy, size / 2, 0, 2 * Math.PI);
    else ctx.rect(cx - size / 2, cy - size / 2, size, size);
  };
  ctx.save();
  outline();
  ctx.fillStyle = COLOURS[v.colour] || "#777";
  ctx.fill();
  ctx.save();
  outline();
  ctx.clip();
  ctx.lineWidth = 5;
  ctx.strokeStyle = "rgba(255,255,255,.85)";
  for (let d = -size; d <= size; d += size / 6) {
    ctx.beginPath();
    if (v.line_orientation === "vertical") { ctx.moveTo(cx + d, cy - size); ctx.lineTo(cx + d, cy + size); }
    else { ctx.moveTo(cx - size, cy + d); ctx.lineTo(cx + size, cy + d); }
    ctx.stroke();
  }
  ctx.restore();
  outline();
  ctx.lineWidth = 7;
  ctx.strokeStyle = "#222";
  ctx.setLineDash(v.contour === "dashed" ? [18, 12] : []);
  ctx.stroke();
  ctx.restore();
}

function runTrial(canvas, trial, cues) {
  // Onset: the stimuli are drawn inside a requestAnimationFrame callback and timed from there
  // (performance.now(), ms); the deadline ends the trial as a miss. With feedback (training) the stimuli
  // stay on screen until the feedback has been shown beside them (passive() erases them).
  const ctx = canvas.getContext("2d");
  return new Promise((resolve) => {
    requestAnimationFrame(() => {
      ctx.clearRect(0, 0, canvas.width, canvas.height);
      const s = canvas.height * 0.55;
      drawStimulus(ctx, canvas.width * 0.27, canvas.height / 2, s, trial.left, cues);
      drawStimulus(ctx, canvas.width * 0.73, canvas.height / 2, s, trial.right, cues);
      const t0 = performance.now();
      canvas.dataset.trial = trial.id;  // on screen now (tests and screen readers can tell)
      canvas.dataset.stimuli = "shown";
      let done = false;
      const finish = (response, timedOut) => {
        if (done) return;
        done = true;
        document.removeEventListener("keydown", onKey);
        canvas.removeEventListener("click", onClick);
        clearTimeout(timer);
        delete canvas.dataset.trial;
        if (!trial.feedback) eraseStimuli(canvas);
        resolve({ response, rt_ms: timedOut ? null : Math.round((performance.now() - t0) * 10) / 10, timed_out: timedOut });
      };
      const onKey = (ev) => {
        const k = ev.key.toLowerCase();
        if (k === "f" || k === "j") { ev.preventDefault(); finish(k === "f" ? "left" : "right", false); }
      };
      const onClick = (ev) => {
        const r = canvas.getBoundingClientRect();
        finish(ev.clientX - r.left < r.width / 2 ? "left" : "right", false);
      };
      document.addEventListener("keydown", onKey);
      canvas.addEventListener("click", onClick);
      const timer = setTimeout(() => finish(null, true), trial.deadline_ms);
    });
  });
}

function eraseStimuli(canvas) {
  canvas.getContext("2d").clearRect(0, 0, canvas.width, canvas.height);
  delete canvas.dataset.stimuli;
}

function fixation(canvas) {
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.strokeStyle = "#555"; ctx.lineWidth = 4;
  const x = canvas.width / 2, y = canvas.height / 2;
  ctx.beginPath(); ctx.moveTo(x - 18, y); ctx.lineTo(x + 18, y); ctx.moveTo(x, y - 18); ctx.lineTo(x, y + 18); ctx.stroke();
}

async function passive(view) {
  const canvas = el("canvas", { className: "stimuli", width: 1200, height: 600, id: "stimuli" });
  const feedback = el("div", { className: "feedback", id: "feedback" });
  const pending = el("div", { className: "pending", id: "pending" });
  const counter = el("span", { id: "trial-counter" });
  show(el("h1", { textContent: view.phase === "training" ? "Practice: pick the treasure" : "Pick the treasure" }),
    el("p", { className: "keys" }, el("kbd", { textContent: "F" }), " left   —   right ", el("kbd", { textContent: "J" }),
      el("span", { className: "muted", textContent: `   (or click) · ${view.deadline_ms / 1000} s per trial · ` }), counter),
    canvas, feedback, pending);
  for (;;) {
    // the fixation cross comes first: the server's clock runs from issuing the trial, so it is drawn at once
    fixation(canvas);
    await sleep(500);
    let trial;
    try { trial = await api("/passive/next", {}); }
    catch (e) { if (e.status === 409) break; pending.textContent = "Connection lost, retrying…"; await sleep(1000); continue; }
    pending.textContent = "";
    counter.textContent = `trial ${trial.trial + 1} of ${trial.n_trials}`;
    const result = await runTrial(canvas, trial, view.cues);
    const answer = { study: STUDY, id: trial.id, ...result, sent_at: Date.now() };
    await queue.put(answer);  // kept until the server acknowledges it
    const ack = await deliver(answer, () => { pending.textContent = "Saving your answer… (connection lost, retrying)"; });
    pending.textContent = "";
    if (trial.feedback) {
      feedback.className = "feedback " + (ack.correct ? "win" : "lose");
      feedback.textContent = result.timed_out ? "Too slow!" : ack.correct ? "You found the treasure!" : "No treasure there.";
    } else if (result.timed_out) {
      feedback.className = "feedback lose"; feedback.textContent = "Too slow!";
    }
    await sleep(trial.feedback || result.timed_out ? 800 : 250);
    eraseStimuli(canvas);  // after the feedback was seen with the stimuli it is about
    feedback.textContent = "";
    if (trial.trial + 1 >= trial.n_trials) break;
  }
  render(await api("/view"));
}

// -- active training: features shown in order, then the class ------------------------------------------
const LOOK = { red: "#d42828", blue: "#2859e6" };
function drawObject(ctx, w, h, feats) {
  ctx.clearRect(0, 0, w, h);
  const v = Object.fromEntries(feats.map((f) => [f.name, f.value]));
  const cx = w / 2, cy = h / 2, s = h * 0.5;
  ctx.save();
  ctx.fillStyle = v.colour ? (LOOK[v.colour] || "#777") : "#aaa";
  ctx.beginPath();
  if (v.shape === "sphere") ctx.arc(cx, cy, s / 2, 0, 2 * Math.PI);
  else if (v.shape === "cube") ctx.rect(cx - s / 2, cy - s / 2, s, s);
  else { ctx.ellipse(cx, cy - s / 2, s / 2.4, s / 8, 0, 0, 2 * Math.PI); ctx.rect(cx - s / 2.4, cy - s / 2, s / 1.2, s); }
  ctx.fill();
  if (v.texture === "striped") {
    ctx.clip(); ctx.fillStyle = "rgba(20,20,20,.75)";
    for (let y = cy - s / 2; y < cy + s / 2; y += s / 5) ctx.fillRect(cx - s, y, 2 * s, s / 14);
  }
  ctx.restore();
}

async function activeTraining(view) {
  const canvas = el("canvas", { className: "stimuli", width: 1200, height: 600, id: "training" });
  const list = el("div", { className: "keys", id: "training-features" });
  const verdict = el("div", { className: "feedback", id: "training-class" });
  const counter = el("p", { className: "muted" });
  show(el("h1", { textContent: "What treasure looks like" }), counter, canvas, list, verdict);
  const ctx = canvas.getContext("2d");
  let trial = view.trial;
  for (const item of view.items) {
    counter.textContent = `example ${trial + 1} of ${view.n_trials}`;
    verdict.textContent = "";
    const shown = [];
    drawObject(ctx, canvas.width, canvas.height, shown);
    for (const f of item.features) {
      await sleep(view.feature_ms);
      shown.push(f);
      drawObject(ctx, canvas.width, canvas.height, shown);
      list.textContent = shown.map((s) => `${s.name}: ${s.value}`).join("   ·   ");
    }
    verdict.className = "feedback " + (item.class === "treasure" ? "win" : "lose");
    verdict.textContent = item.class === "treasure" ? "Treasure!" : "Not a treasure.";
    await sleep(view.class_ms);
    list.textContent = "";
    let next;
    for (;;) {  // the server paces the examples; a 425 names the wait
      try { next = await api("/advance", { step: view.step, trial }); break; }
      catch (e) { if (e.status !== 425) throw e; await sleep(Number(e.retryMs) || 250); }
    }
    trial += 1;
    if (next.kind !== "active_training") return render(next);
  }
  render(await api("/view"));
}

// -- the 3D hunt -----------------------------------------------------------------------------------------
async function active(view) {
  if (!view.running) {
    const go = el("button", { className: "primary", type: "button", textContent: "Start", id: "start-hunt" });
    show(el("h1", { textContent: `Hunt ${view.trial + 1} of ${view.n_trials}` }),
      ...(view.notice ? [el("p", { className: "notice", id: "hunt-notice", textContent: view.notice })] : []),
      el("p", { className: "text", textContent: `${view.condition_text}\nYou have ${view.duration_text}.` +
        (view.budget !== null ? ` You have ${view.budget} coins.` : "") }),
      el("p", { className: "muted", textContent: "Press Space or click Start." + (view.fullscreen ? " The hunt fills the screen." : "") }), go);
    await Promise.race([new Promise((r) => go.addEventListener("click", r, { once: true })), waitKey([" ", "Enter"])]);
  }
  if (view.fullscreen && window.Fullscreen) Fullscreen.request();  // inside the key's or click's activation
  const started = await api("/active/start", {});
  hunt(view, started);
}

function hunt(view, started) {
  screen.hidden = true;
  const box = document.getElementById("hunt");
  box.hidden = false;
  const iframe = document.getElementById("view");
  const hint = document.getElementById("view-hint");
  hint.hidden = false;
  iframe.classList.remove("ready");
  iframe.addEventListener("load", () => {
    // viser's own W/A/S/D/arrow keys would move its camera if its frame had focus: stop them there
    try {
      iframe.contentWindow.addEventListener("keydown", (e) => e.stopImmediatePropagation(), true);
      iframe.contentDocument.hasFocus = () => true;  // viser reconnects only while focused
      // Nothing of viser's own interface over the participant's view (its control panel, share button,
      // notifications such as "Software WebGL rendering detected"): only its canvases are drawn.
      const style = iframe.contentDocument.createElement("style");
      style.textContent = "body * { visibility: hidden !important; } canvas { visibility: visible !important; }";
      iframe.contentDocument.head.append(style);
      iframe.classList.add("ready");
    } catch (e) { /* same origin: never happens */ }
  });
  iframe.src = `/viser/?websocket=${encodeURIComponent(WS_BASE + started.viser_path)}`;
  const held = new Set();
  let hud = started.hud;
  let ws = null;
  let sentKeys = "";
  let ended = false;
  const send = (msg) => { if (ws && ws.readyState === 1) ws.send(JSON.stringify(msg)); };
  const KEYMAP = { arrowup: "f", w: "f", arrowdown: "b", s: "b", arrowleft: "l", a: "l", arrowright: "r", d: "r" };
  function sendKeys(repeat) {
    const forward = (held.has("f") ? 1 : 0) - (held.has("b") ? 1 : 0);
    const turn = (held.has("l") ? 1 : 0) - (held.has("r") ? 1 : 0);
    const k = `${forward},${turn}`;
    if (k !== sentKeys || (repeat && k !== "0,0")) { sentKeys = k; send({ type: "keys", forward, turn }); }
  }
  // Held keys expire on the server unless repeated (app/live/participants.py, KEY_HOLD_S = 0.5 s): a lost
  // or late key-up stops the avatar within half a second.
  const keyRepeat = setInterval(() => sendKeys(true), 100);
  const reveal = () => { if (hud && hud.target) send({ type: "reveal", target: hud.target.label }); };
  const classify = (i) => { if (hud && hud.target) send({ type: "classify", target: hud.target.label, label: view.class_values[i] }); };
  function onDown(ev) {
    const k = ev.key.toLowerCase();
    if (KEYMAP[k]) { ev.preventDefault(); held.add(KEYMAP[k]); sendKeys(); return; }
    if (ev.repeat) return;
    if (k === "r") reveal();
    else if (k === "t") classify(0);
    else if (k === "n") classify(1);
  }
  function onUp(ev) {
    const k = ev.key.toLowerCase();
    if (KEYMAP[k]) { ev.preventDefault(); held.delete(KEYMAP[k]); sendKeys(); }
  }
  document.addEventListener("keydown", onDown);
  document.addEventListener("keyup", onUp);
  window.addEventListener("blur", () => { held.clear(); sendKeys(); });
  document.getElementById("reveal").onclick = reveal;
  document.getElementById("classify-0").onclick = () => classify(0);
  document.getElementById("classify-1").onclick = () => classify(1);
  document.getElementById("classify-0").textContent = `${(view.class_labels || view.class_values)[0]} (T)`;
  document.getElementById("classify-1").textContent = `${(view.class_labels || view.class_values)[1]} (N)`;
  document.getElementById("hud-budget-row").hidden = view.budget === null;
  const tape = document.getElementById("compass-tape");
  const COMPASS_PX_PER_DEG = 2.4;
  if (!tape.childElementCount) {  // ticks every 15°, names every 45°, over three turns (it wraps)
    const names = ["N", "NE", "E", "SE", "S", "SW", "W", "NW"];
    for (let b = -360; b <= 720; b += 15) {
      const name = b % 45 === 0 ? names[(((b / 45) % 8) + 8) % 8] : "";
      tape.append(el("span", { textContent: name || "·", className: name ? (name.length === 1 ? "cardinal" : "") : "minor",
        style: `left: ${b * COMPASS_PX_PER_DEG}px` }));
    }
  }
  showHud(hud);

  function showHud(h) {
    if (!h) return;
    hud = h;
    const t = Math.max(0, Math.ceil(h.time_left_s));
    document.getElementById("hud-time").textContent = `${Math.floor(t / 60)}:${String(t % 60).padStart(2, "0")}`;
    if (h.budget_left !== null) document.getElementById("hud-budget").textContent = h.budget_left;
    document.getElementById("hud-classified").textContent = h.classified;
    const target = document.getElementById("hud-target");
    if (h.target) {
      target.className = "";
      target.replaceChildren(el("div", { className: "big", textContent: h.target.label }),
        ...h.target.features.map((f) => el("div", { className: "feature" }, el("span", { textContent: f.name }), el("b", { textContent: f.value ?? "?" }))),
        el("div", { className: "muted", textContent: h.target.classified ? `you said: ${h.target.classified}` : "" }));
    } else {
      target.className = "muted";
      target.textContent = "none: walk up to an object";
    }
    const can = !!h.target && !h.target.classified && !h.ended;
    document.getElementById("reveal").disabled = !can;
    document.getElementById("classify-0").disabled = !can;
    document.getElementById("classify-1").disabled = !can;
    document.getElementById("hud-message").textContent = h.message || "";
    if (h.heading_deg !== undefined) {  // a compass: bearing clockwise from the trial's own north
      const bearing = ((90 - h.heading_deg) % 360 + 360) % 360;
      tape.style.transform = `translateX(${-bearing * COMPASS_PX_PER_DEG}px)`;
    }
    document.getElementById("contact").hidden = !h.contact || !!h.ended;
    hint.hidden = h.started;
    if (h.ended && !ended) finish(h.ended);
  }
  let dropped = false;  // the socket broke (network or server gone): a hunt found gone then was not ended by time
  function connect() {
    ws = new WebSocket(`${WS_BASE}/ws/study/${encodeURIComponent(STUDY)}`);
    ws.onmessage = (ev) => { const m = JSON.parse(ev.data); if (m.type === "hud") { dropped = false; showHud(m); } };
    ws.onopen = () => { sentKeys = ""; sendKeys(); };
    ws.onclose = (ev) => {
      if (ended) return;
      if (ev.code === 4409) return dropped ? abandon() : finish();  // no hunt runs (any more)
      dropped = true;
      document.getElementById("hud-message").textContent = "Connection lost, reconnecting…";
      setTimeout(connect, 1000);  // a network blip: the hunt goes on, reconnect
    };
  }
  function leave() {
    if (ended) return false;
    ended = true;
    clearInterval(keyRepeat);
    document.removeEventListener("keydown", onDown);
    document.removeEventListener("keyup", onUp);
    if (ws) ws.close();
    iframe.src = "about:blank";
    return true;
  }
  const ENDED_TITLES = { time_up: "Time is up", all_classified: "Every object is classified",
    stopped: "The hunt was interrupted", crashed: "The hunt was interrupted" };
  async function finish(reason) {
    if (!leave()) return;
    const title = ENDED_TITLES[reason] || "The hunt is over";
    show(el("h1", { textContent: title }), el("p", { className: "muted", textContent: "Saving…" }));
    await sleep(600);
    render(await api("/view"));
  }
  function abandon() {  // the server lost the hunt (it restarted): it says what comes now
    if (leave()) recover();
  }
  connect();
}

// -- when the server goes away ------------------------------------------------------------------------
// Any request of the page that fails for good (the server is down, restarting, or answers 5xx) ends up
// here: wait for the server, deliver the queued answers, ask it where the participant is, carry on.
let recovering = false;
async function recover() {
  if (recovering) return;
  recovering = true;
  show(el("h1", { textContent: "Connection lost" }),
    el("p", { className: "muted", id: "reconnecting", textContent: "Reconnecting to the server… please keep this page open." }));
  for (let attempt = 0; ; attempt++) {
    try {
      await flushQueue();
      const view = await api("/resume", {});
      recovering = false;
      return render(view);
    } catch (e) {
      if (e.status && e.status < 500) {
        recovering = false;
        return show(el("h1", { textContent: "Cannot continue" }), el("p", { className: "error", textContent: e.message }));
      }
      await sleep(Math.min(500 * 2 ** attempt, 5000));
    }
  }
}
window.addEventListener("unhandledrejection", (ev) => { ev.preventDefault(); recover(); });

// -- entering ------------------------------------------------------------------------------------------
async function main() {
  let info;
  try { info = await api(""); }
  catch (e) { return show(el("h1", { textContent: "No such study" }), el("p", { className: "muted", textContent: e.message })); }
  document.getElementById("study-name").textContent = info.name;
  if (info.entered) {
    await flushQueue();
    return render(await api("/resume", {}));
  }
  const query = new URLSearchParams(location.search);
  const pilot = query.get("pilot") === "1" && info.experimenter;  // the experimenter's preview, marked pilot
  if (!info.open && !pilot) return show(el("h1", { textContent: "This study is closed" }), el("p", { className: "muted", textContent: "Thank you for your interest." }));
  // what a recruitment service appends to the study's URL (Prolific), kept with the participant
  const recruitment = {};
  for (const k of ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID"]) if (query.get(k)) recruitment[k] = query.get(k);
  const pid = query.get("pid") || query.get("PROLIFIC_PID");
  const pidInput = el("input", { type: "text", id: "pid", placeholder: "your participant ID (if you were given one)" });
  const agree = el("button", { className: "primary", type: "button", textContent: "I agree", id: "agree" });
  const error = el("p", { className: "error", role: "alert" });
  show(el("h1", { textContent: info.consent.title }), el("p", { className: "text", textContent: info.consent.text }),
    ...(pid ? [] : [el("label", { htmlFor: "pid", textContent: "Participant ID (optional)" }), pidInput]), el("p", {}, agree), error);
  agree.addEventListener("click", async () => {
    agree.disabled = true;
    const body = { pid: pid || pidInput.value.trim() || null, consent: true, pilot };
    if (Object.keys(recruitment).length) body.recruitment = recruitment;
    try { render(await api("/enter", body)); }
    catch (e) {
      // a recruitment id that has taken part: a page of its own saying why (the server's sentence)
      if (e.status === 409) return show(el("h1", { textContent: "This participant ID cannot start again" }), el("p", { className: "text", id: "refused", textContent: e.message }));
      error.textContent = e.message; agree.disabled = false;
    }
  });
}
main();
