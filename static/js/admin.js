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
      return `<tr><td>${e.index}</td><td>${e.agent_name}</td><td>${e.scenario_id}</td><td>${e.condition}</td><td>${e.seed}</td>
        <td>${e.steps}</td><td>${e.end_reason || "–"}</td><td>${fmt(m.D_m, 1)}</td><td>${m.N_v ?? "–"}/${m.n_targets ?? "–"}</td>
        <td>${m.correct ?? "–"}</td><td>${m.J ?? "–"}</td><td>${fmt(m.B_bits, 2)}</td><td>${fmt(m.eta_v, 3)}</td></tr>`;
    }).join("");
    $("detail").innerHTML = `<h2>Session <code>${id}</code></h2>
      <p><a class="button" href="/api/sessions/${id}/log.jsonl">Event log (JSON Lines)</a>
         <a class="button" href="/api/sessions/${id}/csv.zip">CSV per table (zip)</a>
         <a class="button" id="replay-link" href="#">Replay in the observer view</a></p>
      <table><thead><tr><th>#</th><th>agent</th><th>world</th><th>condition</th><th>seed</th><th>steps</th><th>end</th>
      <th>D [m]</th><th>N<sub>v</sub>/N</th><th>correct</th><th>J</th><th>B [bit]</th><th>η<sub>v</sub></th></tr></thead><tbody>${eps}</tbody></table>`;
    $("replay-link").onclick = async (e) => {
      e.preventDefault();
      const r = await fetch("/api/runs", { method: "POST", headers: { "Content-Type": "application/json" },
        body: JSON.stringify({ replay_session: id }) });
      const data = await r.json();
      if (!r.ok) { $("error").textContent = typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail); return; }
      location.href = "/watch?run=" + data.run_id;
    };
  } catch (e) { $("error").textContent = e.message; }
}

$("filters").addEventListener("submit", (e) => { e.preventDefault(); list(); });
$("import-file").addEventListener("change", async () => {
  const f = $("import-file").files[0];
  if (!f) return;
  const fd = new FormData(); fd.append("file", f);
  const r = await fetch("/api/sessions/import", { method: "POST", body: fd });
  const data = await r.json();
  $("error").textContent = r.ok ? "" : (typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail));
  $("import-file").value = "";
  list();
});
list();
