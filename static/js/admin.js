// The experimenter's page: sessions with filters, one session's episodes and metrics, downloads.
// The HttpOnly cookie set at sign-in authenticates every request.
"use strict";
const $ = (id) => document.getElementById(id);
const fmt = (x, d) => (x === null || x === undefined ? "–" : Number(x).toFixed(d));

async function get(path) {
  const r = await fetch(path);
  if (r.status === 401 || r.status === 403) { location.href = "/admin"; throw new Error("signed out"); }
  const data = await r.json();
  if (!r.ok) throw new Error(typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail));
  return data;
}

async function list() {
  $("error").textContent = "";
  const q = new URLSearchParams();
  if ($("kind").value) q.set("kind", $("kind").value);
  q.set("source", $("source").value);
  if ($("label").value.trim()) q.set("label", $("label").value.trim());
  if ($("since").value) q.set("since", $("since").value + "T00:00:00");
  if ($("until").value) q.set("until", $("until").value + "T23:59:59");
  try {
    const rows = await get("/api/sessions?" + q);
    const tbody = $("sessions").querySelector("tbody");
    tbody.innerHTML = "";
    for (const s of rows) {
      const tr = document.createElement("tr");
      tr.innerHTML = `<td>${(s.created_at || "").replace("T", " ").slice(0, 19)}</td><td>${s.kind}</td>
        <td style="text-align:left;white-space:normal">${escapeHtml(s.label)}</td><td>${s.n_episodes}</td><td>${s.n_steps}</td>
        <td>${s.finished_at ? "yes" : "no"}</td><td><a href="#" data-id="${s.id}"><code>${s.id}</code></a></td>`;
      tbody.append(tr);
    }
    for (const a of tbody.querySelectorAll("a[data-id]")) a.onclick = (e) => { e.preventDefault(); detail(a.dataset.id); };
    if (!rows.length) tbody.innerHTML = `<tr><td colspan="7" class="muted">no sessions match</td></tr>`;
  } catch (e) { $("error").textContent = e.message; }
}

function escapeHtml(s) {
  return String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
}

async function detail(id) {
  try {
    const d = await get("/api/sessions/" + id);
    const eps = (d.episodes || []).map((e) => {
      const m = e.metrics || {};
      return `<tr><td>${e.index}</td><td>${e.agent_name}</td><td>${e.scenario_id}</td><td>${e.condition}</td><td><code class="seed" title="the seed, whole (click to select)">${e.seed_text}</code></td>
        <td>${e.steps}</td><td>${e.end_reason || "–"}</td><td>${fmt(m.D_m, 1)}</td><td>${m.N_v ?? "–"}/${m.n_targets ?? "–"}</td>
        <td>${m.correct ?? "–"}</td><td>${m.J ?? "–"}</td><td>${fmt(m.B_bits, 2)}</td><td>${fmt(m.eta_v, 3)}</td><td>${fmt(m.collisions, 0)}</td><td>${fmt(m.contact_s, 1)}</td>
        <td><a href="#" data-episode="${e.index}">replay beside robots</a></td></tr>`;
    }).join("");
    $("detail").innerHTML = `<h2>Session <code>${id}</code></h2>
      <p><a class="button" href="/api/sessions/${id}/log.jsonl">Event log (JSON Lines)</a>
         <a class="button" href="/api/sessions/${id}/csv.zip">CSV per table (zip)</a>
         <a class="button" id="replay-link" href="#">Replay in the observer view</a></p>
      <div class="scroll-x"><table><thead><tr><th>#</th><th>agent</th><th>world</th><th>condition</th><th>seed</th><th>steps</th><th>end</th>
      <th>D [m]</th><th>N<sub>v</sub>/N</th><th>correct</th><th>J</th><th>B [bit]</th><th>η<sub>v</sub></th><th title="onsets of contact with a wall">collisions</th><th title="time in contact with a wall">contact [s]</th><th></th></tr></thead><tbody>${eps}</tbody></table></div>`;
    const replay = (body) => replayRun(body, $("error"));
    $("replay-link").onclick = (e) => { e.preventDefault(); replay({ replay_session: id }); };
    // one episode (a participant's session holds several), beside the robots a researcher compares first
    for (const a of $("detail").querySelectorAll("a[data-episode]")) a.onclick = (e) => {
      e.preventDefault();
      replay({ replay_session: id, replay_episode: Number(a.dataset.episode),
        strategies: [{ name: "adaptive-switch" }, { name: "frontier" }] });
    };
  } catch (e) { $("error").textContent = e.message; }
}

// A /watch run of a stored session (an episode of it, beside robots), opened when it has started.
async function replayRun(body, errorBox) {
  const r = await fetch("/api/runs", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  const data = await r.json();
  if (!r.ok) { errorBox.textContent = typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail); return; }
  location.href = "/watch?run=" + data.run_id;
}

// -- studies ---------------------------------------------------------------------------------------
async function studies() {
  try {
    const rows = await get("/api/studies");
    const tbody = $("studies").querySelector("tbody");
    tbody.innerHTML = rows.map((s) => `<tr><td style="text-align:left"><a href="#" data-study="${escapeHtml(s.id)}">${escapeHtml(s.name)}</a>
      <div class="muted"><code>${escapeHtml(s.id)}</code></div></td><td>${escapeHtml(s.protocol)}</td><td>${s.open ? "open" : "closed"}</td>
      <td>${s.participants}</td><td>${s.finished}</td><td class="wrap"><a href="${s.url}">${s.url}</a></td>
      <td class="actions"><button type="button" class="primary" data-results="${escapeHtml(s.id)}">Results</button>
      <button type="button" data-toggle="${escapeHtml(s.id)}" data-open="${s.open}">${s.open ? "Close" : "Open"}</button>
      <a class="button" href="/api/studies/${encodeURIComponent(s.id)}/export.zip">Export</a>
      <a class="button" href="/api/studies/${encodeURIComponent(s.id)}/export.zip?include_pilot=true" title="the export with the pilot (preview) participants">Export with pilot</a>
      <a class="button" href="${s.url}?pilot=1" target="_blank" title="take the study yourself; your data is marked pilot and left out of exports">Preview (pilot)</a></td></tr>`).join("")
      || `<tr><td colspan="7" class="muted">no studies</td></tr>`;
    for (const b of tbody.querySelectorAll("button[data-results]")) b.onclick = () => showResults(b.dataset.results);
    for (const a of tbody.querySelectorAll("a[data-study]")) a.onclick = (e) => { e.preventDefault(); participants(a.dataset.study); };
    for (const b of tbody.querySelectorAll("button[data-toggle]")) b.onclick = async () => {
      const action = b.dataset.open === "true" ? "close" : "open";
      await fetch(`/api/studies/${encodeURIComponent(b.dataset.toggle)}/${action}`, { method: "POST" });
      studies();
    };
  } catch (e) { $("study-error").textContent = e.message; }
}

async function participants(id) {
  try {
    const rows = await get(`/api/studies/${encodeURIComponent(id)}/participants`);
    const body = rows.map((p) => `<tr><td><code>${p.id.slice(0, 8)}</code>${p.pilot ? " <b>pilot</b>" : ""}</td><td>${escapeHtml(p.pid || "–")}</td><td>${escapeHtml(p.group || "–")}</td>
      <td>${p.entered_at.replace("T", "<br>").slice(0, 22)}</td><td>${p.step + (p.finished_at ? 0 : 1)} / ${p.n_steps}</td>
      <td style="text-align:left">${escapeHtml(p.step_name)}${p.trial !== null && !p.finished_at ? ` · trial ${p.trial + 1}` : ""}</td>
      <td>${p.finished_at ? p.finished_at.replace("T", "<br>").slice(0, 22) : "–"}</td>
      <td>${p.session_id ? `<a href="#" data-session="${p.session_id}">session</a>` : ""}</td>
      <td style="text-align:left;white-space:normal">${status(p)}</td></tr>`).join("");
    $("study-detail").innerHTML = `<h2>Participants of <code>${escapeHtml(id)}</code></h2>
      <div class="scroll-x"><table><thead><tr><th>participant</th><th>recruitment id</th><th>group</th><th>entered</th><th>step</th><th>at</th><th>finished</th><th></th><th>analysis</th></tr></thead>
      <tbody>${body || `<tr><td colspan="9" class="muted">nobody has entered yet</td></tr>`}</tbody></table></div>`;
    for (const a of $("study-detail").querySelectorAll("a[data-session]")) a.onclick = (e) => { e.preventDefault(); detail(a.dataset.session); };
    for (const b of $("study-detail").querySelectorAll("button[data-act]")) b.onclick = () => excludeOrDelete(id, b.dataset.participant, b.dataset.act);
  } catch (e) { $("study-error").textContent = e.message; }
}

function status(p) {
  // excluded (data kept, out of the exports) or deleted (a withdrawal): when, by whom, why
  const said = (w, what) => `${what} ${w.at.replace("T", " ").slice(0, 16)} by ${escapeHtml(w.by)}: ${escapeHtml(w.reason)}`;
  if (p.deleted) return said(p.deleted, "data deleted");
  const buttons = `<button type="button" data-act="delete" data-participant="${p.id}">delete data</button>`;
  if (p.excluded) return said(p.excluded, "excluded") + " " + buttons;
  return `<button type="button" data-act="exclude" data-participant="${p.id}">exclude</button> ` + buttons;
}

async function excludeOrDelete(study, participant, act) {
  const what = act === "delete" ? "Delete every recorded trial of this participant (a withdrawal)? This cannot be undone." : "Exclude this participant from the analysis (their data are kept)?";
  if (!confirm(what)) return;
  const by = prompt("Your name (recorded with the change):");
  if (!by) return;
  const reason = prompt("Why (recorded with the change):");
  if (!reason) return;
  const r = await fetch(`/api/studies/${encodeURIComponent(study)}/participants/${encodeURIComponent(participant)}/${act}`,
    { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ by, reason }) });
  const data = await r.json().catch(() => ({}));
  if (!r.ok) { $("study-error").textContent = typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail); return; }
  participants(study);
}

$("new-study").addEventListener("submit", async (e) => {
  e.preventDefault();
  $("study-error").textContent = "";
  const fd = new FormData();
  const file = $("protocol-file").files[0];
  if (file) fd.append("file", file); else fd.append("protocol", $("protocol").value);
  if ($("study-id").value.trim()) fd.append("study_id", $("study-id").value.trim());
  if ($("study-name").value.trim()) fd.append("name", $("study-name").value.trim());
  const r = await fetch("/api/studies", { method: "POST", body: fd });
  const data = await r.json();
  if (!r.ok) $("study-error").textContent = typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail);
  $("protocol-file").value = "";
  studies();
});

$("filters").addEventListener("submit", (e) => { e.preventDefault(); list(); });
$("import-file").addEventListener("change", async () => {
  const f = $("import-file").files[0];
  if (!f) return;
  const fd = new FormData(); fd.append("file", f);
  let r = await fetch("/api/sessions/import", { method: "POST", body: fd });
  let data = await r.json();
  if (r.status === 409 && confirm(`${data.detail}\n\nImport it again, as another session?`)) {  // the same bytes
    fd.append("allow_duplicate", "true");
    r = await fetch("/api/sessions/import", { method: "POST", body: fd });
    data = await r.json();
  }
  $("error").textContent = r.ok ? "" : (typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail));
  $("import-file").value = "";
  list();
});
studies();
list();
