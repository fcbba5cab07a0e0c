// The participant's page: consent and entry, then each step as the server's view says (GET view), shown by
// the module of its kind (static/js/steps/<kind>.js, loaded by the page the server sends), which sends what
// the participant did. Here: the requests (api), the answer queue, the screen, the dispatch (render).
// Passive answers wait in an IndexedDB queue until the server acknowledges them, and are re-sent after a
// network failure or a reload (the server stores a trial id once). When the server goes away (a crash, a
// restart) the page waits for it and carries on by itself (recover), no reload needed.
// One live page (app/study/runner.py, Pages): each load draws its id (PAGE) and sends it with every request;
// the server serves only the live page, and any other is told the study is open elsewhere (elsewhere) and
// takes over only when the person clicks. A reload is the same tab: it names the page it replaces
// (sessionStorage), unless that page still answers on the tabs' channel (a duplicated tab copies it).
"use strict";

const STUDY = decodeURIComponent(location.pathname.split("/")[2] || "");
const API = `/api/study/${encodeURIComponent(STUDY)}`;
const WS_BASE = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}`;
const screen = document.getElementById("screen");
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const never = () => new Promise(() => {});  // what a flow awaits when this page no longer runs the study

// -- the live page --------------------------------------------------------------------------------------
const PAGE = Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, "0")).join("");
const PAGE_KEY = `treasurehunt:${STUDY}:page`, TAKEOVER_KEY = `treasurehunt:${STUDY}:takeover`;
const PREVIOUS_PAGE = sessionStorage.getItem(PAGE_KEY);
sessionStorage.setItem(PAGE_KEY, PAGE);
const tabs = typeof BroadcastChannel === "undefined" ? null : new BroadcastChannel(`treasurehunt:${STUDY}`);
let gone = false;  // another page runs the study now
if (tabs) {
  tabs.onmessage = (ev) => {
    const m = ev.data || {};
    if (m.ask === PAGE) tabs.postMessage({ alive: PAGE });
    if (m.took && m.took !== PAGE) checkLive();  // another tab of this browser took over
  };
}
function previousIfGone() {
  // the page this tab showed before (a reload), unless it still runs in another tab (a duplicated tab)
  if (!PREVIOUS_PAGE || !tabs) return Promise.resolve(PREVIOUS_PAGE);
  return new Promise((resolve) => {
    const timer = setTimeout(() => { tabs.removeEventListener("message", on); resolve(PREVIOUS_PAGE); }, 250);
    function on(ev) { if (ev.data && ev.data.alive === PREVIOUS_PAGE) { clearTimeout(timer); tabs.removeEventListener("message", on); resolve(null); } }
    tabs.addEventListener("message", on);
    tabs.postMessage({ ask: PREVIOUS_PAGE });
  });
}
function elsewhere() {
  // another page runs the study: stop here (the flows that got this far wait forever) and offer to continue
  if (gone) return;
  gone = true;
  const iframe = document.getElementById("view");
  if (iframe) iframe.src = "about:blank";  // this page's view of a hunt: closed
  const here = el("button", { className: "primary", type: "button", textContent: "Continue here", id: "continue-here" });
  here.addEventListener("click", () => { sessionStorage.setItem(TAKEOVER_KEY, "1"); location.reload(); });
  show(el("h1", { textContent: "This study is open in another tab or window" }),
    el("p", { className: "text", id: "elsewhere", textContent: "Please continue there." }),
    el("p", { className: "muted", textContent: "If you closed it, or would rather continue here, click below: the other one stops." }),
    el("p", {}, here));
}
async function checkLive() {
  if (gone) return;
  try {
    const state = await fetch(`${API}/page`, { headers: { "X-Study-Page": PAGE }, credentials: "same-origin" });
    if (state.ok && !(await state.json()).live) elsewhere();
  } catch (e) { /* the server is away: the next request finds out */ }
}
// a page the person comes back to asks whether it still runs the study (another browser may have taken it)
document.addEventListener("visibilitychange", () => { if (document.visibilityState === "visible") checkLive(); });
// a page that closes (or reloads) gives the study up, so that the next page of this browser runs it at once
window.addEventListener("pagehide", () => {
  if (gone) return;
  fetch(`${API}/page/release`, { method: "POST", keepalive: true, credentials: "same-origin",
    headers: { "Content-Type": "application/json" }, body: JSON.stringify({ page: PAGE }) }).catch(() => {});
});
// a trial is drawn only while someone can see this page
function whenVisible() {
  if (document.visibilityState === "visible") return Promise.resolve();
  return new Promise((resolve) => {
    const on = () => { if (document.visibilityState === "visible") { document.removeEventListener("visibilitychange", on); resolve(); } };
    document.addEventListener("visibilitychange", on);
  });
}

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
  if (gone) return never();
  const headers = { "X-Study-Page": PAGE };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const r = await fetch(API + path, {
    method: method || (body === undefined ? "GET" : "POST"),
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
    credentials: "same-origin",
  });
  const data = await r.json().catch(() => ({}));
  if (r.status === 409 && r.headers.get("X-Study-Page") === "elsewhere") {
    elsewhere();  // the server's sentence says what the page's title does
    return never();
  }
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
function setStudyName(name) {
  // the study's display name (never the protocol's own, which may state the hypothesis); a long one ends
  // in an ellipsis (CSS), in full on hover
  const brand = document.getElementById("study-name");
  brand.textContent = name;
  brand.title = name;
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
  if (view.study) setStudyName(view.study);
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
  // each view kind has its module, static/js/steps/<kind>.js (the server's step kinds, and `done`)
  if (window.STEPS && window.STEPS[view.kind]) return window.STEPS[view.kind](view);
  show(el("p", { className: "error", textContent: `unknown step ${view.kind}` }));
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
      const view = await api("/resume", { previous: PAGE });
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
// (a page's own error lands here too: said on the console, where a developer looks first)
window.addEventListener("unhandledrejection", (ev) => { ev.preventDefault(); console.error(ev.reason); recover(); });

// -- entering ------------------------------------------------------------------------------------------
async function main() {
  let info;
  try { info = await api(""); }
  catch (e) { return show(el("h1", { textContent: "No such study" }), el("p", { className: "muted", textContent: e.message })); }
  setStudyName(info.name);
  if (info.entered) {
    await flushQueue();
    const takeover = sessionStorage.getItem(TAKEOVER_KEY) === "1";  // "Continue here" was clicked
    sessionStorage.removeItem(TAKEOVER_KEY);
    const view = await api("/resume", { previous: await previousIfGone(), takeover });
    if (takeover && tabs) tabs.postMessage({ took: PAGE });
    return render(view);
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
// Back/Forward may restore this page from the browser's memory as it was: consent on screen for someone who
// has agreed since, or a trial frozen half-way. Ask the server where the person is, as a reload does.
window.addEventListener("pageshow", (ev) => { if (ev.persisted) location.reload(); });
main();
