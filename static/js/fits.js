// A study's fits on /admin (app/web/fits.py): start a fit of all included participants or of chosen ones,
// follow each job's progress (a bar per stage, and per participant where the fit goes by participant),
// cancel or resume it, read what it found (pooled, per participant, flags) and download its JSON.
"use strict";
const FIT_POLL_MS = 1500;  // while a job is queued or running
const FOLD_ROWS = 12;
const ROBOT_FAMILY = { fog: "fog", money: "money" };  // the hunts whose robot a fit's parameters drive
const ANALYSES = [
  ["passive", "passive task: decision models, λ of the heuristics (and response times)"],
  ["money", "money: MaxEnt IRL of ω_B, ω_D, ω_J"],
  ["lag", "lag: observation-lag model tests"],
  ["fog", "fog: AdaptiveSwitch against ForwardExplore"],
  ["robots", "robots on each hunt's world, for the hunts plot"],
];
const fitsView = { study: null, timer: null, people: {}, open: null };

function personName(id) {
  const p = fitsView.people[id];
  return p && p.pid ? `${p.pid} (${id.slice(0, 6)})` : id.slice(0, 8);
}

async function showFits(study) {
  clearTimeout(fitsView.timer);
  fitsView.study = study;
  fitsView.open = null;
  fitsView.robotsDone = undefined;
  const box = $("fits");
  box.hidden = false;
  let people = [];
  try { people = await get(`/api/studies/${encodeURIComponent(study)}/participants`); }
  catch (e) { box.innerHTML = `<p class="error">${escapeHtml(e.message)}</p>`; return; }
  fitsView.people = Object.fromEntries(people.map((p) => [p.id, p]));
  const choices = people.filter((p) => !p.excluded && !p.deleted).map((p) =>
    `<option value="${escapeHtml(p.id)}">${escapeHtml(p.pid || p.id.slice(0, 8))}${p.pilot ? " (pilot)" : ""} · ${escapeHtml(p.group || "no group")}</option>`).join("");
  box.innerHTML = `<h2>Fits <span class="muted">the same code as <code>treasurehunt fit</code>, in a worker process</span></h2>
    <form id="fit-form" class="controls" style="max-width: 980px">
      <label style="display:inline;margin:0">Analysis <select id="fit-analysis" style="width:auto;max-width:100%">
        ${ANALYSES.map(([v, t]) => `<option value="${v}">${escapeHtml(t)}</option>`).join("")}</select></label>
      <label style="display:inline;margin:0"><input type="radio" name="fit-who" value="all" checked> every included participant</label>
      <label style="display:inline;margin:0"><input type="radio" name="fit-who" value="some"> only those chosen:</label>
      <select id="fit-people" multiple size="4" style="width:auto;min-width:14rem" title="ctrl-click to choose several">${choices}</select>
      <label style="display:inline;margin:0"><input type="checkbox" id="fit-pilot"> with pilots</label>
      <button type="submit" class="primary">Start the fit</button>
    </form>
    <p class="error" id="fit-error"></p>
    <div class="scroll-x"><table id="fit-jobs"><thead><tr><th>started</th><th>analysis</th><th>participants</th><th>state</th>
      <th style="min-width:16rem">progress</th><th></th></tr></thead><tbody></tbody></table></div>
    <div id="fit-result"></div>`;
  $("fit-people").onchange = () => { box.querySelector("input[value=some]").checked = true; };
  $("fit-form").onsubmit = (e) => { e.preventDefault(); startFit(study); };
  refreshFits(study);
}

async function fitRequest(method, path, body) {
  const r = await fetch(path, { method, headers: { "Content-Type": "application/json" }, body: body && JSON.stringify(body) });
  const data = await r.json().catch(() => ({}));
  if (!r.ok) {
    const d = data.detail;
    throw new Error(Array.isArray(d) ? d.map((x) => (x.loc || []).join(".") + ": " + x.msg).join("; ") : (typeof d === "string" ? d : JSON.stringify(d)));
  }
  return data;
}

async function startFit(study) {
  $("fit-error").textContent = "";
  const some = $("fits").querySelector("input[value=some]").checked;
  const chosen = [...$("fit-people").selectedOptions].map((o) => o.value);
  if (some && !chosen.length) { $("fit-error").textContent = "choose at least one participant, or fit every included one"; return; }
  try {
    await fitRequest("POST", `/api/studies/${encodeURIComponent(study)}/fits`,
      { analysis: $("fit-analysis").value, participants: some ? chosen : null, include_pilot: $("fit-pilot").checked });
  } catch (e) { $("fit-error").textContent = e.message; }
  refreshFits(study);
}

// A bar per stage; under the stage that names whose each unit is, a bar per participant (the first `done`
// units are finished: the fits go through their units in order).
function progressHtml(job) {
  const stages = (job.progress && job.progress.stages) || [];
  if (!stages.length) return job.state === "queued" ? `<span class="muted">waiting for a worker</span>` : "";
  const bars = stages.map((s) => {
    const bar = s.total ? `<progress max="${s.total}" value="${s.done}"></progress>` : `<progress></progress>`;
    return `<div class="fit-stage">${bar} ${escapeHtml(s.stage)} <span class="muted">${s.done}${s.total ? "/" + s.total : ""} ${escapeHtml(s.unit)}</span></div>`;
  }).join("");
  const byPerson = [...stages].reverse().find((s) => Array.isArray(s.items) && s.items.some((i) => i));
  if (!byPerson) return bars;
  const counts = new Map();
  byPerson.items.forEach((who, i) => {
    if (!who) return;
    const c = counts.get(who) || { total: 0, done: 0 };
    c.total += 1;
    if (i < byPerson.done) c.done += 1;
    counts.set(who, c);
  });
  const rows = [...counts].map(([who, c]) => `<div class="fit-stage"><progress max="${c.total}" value="${c.done}"></progress>
    ${escapeHtml(personName(who))} <span class="muted">${c.done}/${c.total}</span></div>`).join("");
  const finished = [...counts.values()].filter((c) => c.done === c.total).length;
  return bars + `<details><summary>per participant (${escapeHtml(byPerson.stage)}): ${finished} of ${counts.size} done</summary>${rows}</details>`;
}

async function refreshFits(study) {
  clearTimeout(fitsView.timer);
  if (fitsView.study !== study || $("fits").hidden) return;
  let jobs;
  try { jobs = await get(`/api/studies/${encodeURIComponent(study)}/fits`); }
  catch (e) { $("fit-error").textContent = e.message; return; }
  if (fitsView.study !== study) return;
  const tbody = $("fit-jobs").querySelector("tbody");
  const open = [...tbody.querySelectorAll("details[open]")].map((d) => d.closest("tr").dataset.job);
  tbody.innerHTML = jobs.map((j) => {
    const who = j.participants === null ? "every included" : j.participants.map(personName).join(", ");
    const actions = [];
    if (j.state === "queued" || j.state === "running") actions.push(`<button type="button" data-act="cancel" ${j.cancel_requested ? "disabled" : ""}>Cancel</button>`);
    if (["failed", "cancelled", "interrupted"].includes(j.state)) actions.push(`<button type="button" data-act="resume">Resume</button>`);
    if (j.state === "done") {
      actions.push(`<button type="button" data-act="show">Results</button>`);
      actions.push(...j.files.map((f) => `<a class="button" download href="/api/fits/${j.id}/files/${encodeURIComponent(f)}">${escapeHtml(f)}</a>`));
    }
    const error = j.error ? `<pre class="fit-error">${escapeHtml(j.error)}</pre>` : "";
    return `<tr data-job="${j.id}"><td>${(j.started_at || j.created_at).replace("T", " ").slice(0, 19)}</td><td>${j.analysis}</td>
      <td class="wrap" style="max-width:14rem">${escapeHtml(who)}</td>
      <td class="state">${j.state}${j.attempts > 1 ? ` <span class="muted">(attempt ${j.attempts})</span>` : ""}${j.cancel_requested && j.state === "running" ? " · cancelling" : ""}</td>
      <td style="text-align:left">${progressHtml(j)}${error}</td><td>${actions.join(" ")}</td></tr>`;
  }).join("") || `<tr><td colspan="6" class="muted">no fit yet</td></tr>`;
  for (const id of open) { const d = tbody.querySelector(`tr[data-job="${id}"] details`); if (d) d.open = true; }
  for (const b of tbody.querySelectorAll("button[data-act]")) {
    const id = b.closest("tr").dataset.job;
    b.onclick = async () => {
      if (b.dataset.act === "show") { showFitResult(id); return; }
      try { await fitRequest("POST", `/api/fits/${id}/${b.dataset.act}`); } catch (e) { $("fit-error").textContent = e.message; }
      refreshFits(study);
    };
  }
  // a robots job that has just finished redraws the results (its robots go into the hunts plot)
  const robotsDone = jobs.filter((j) => j.analysis === "robots" && j.state === "done").map((j) => j.id).join();
  if (fitsView.robotsDone !== undefined && robotsDone !== fitsView.robotsDone && typeof showResults === "function") showResults(study);
  fitsView.robotsDone = robotsDone;
  if (jobs.some((j) => j.state === "queued" || j.state === "running")) fitsView.timer = setTimeout(() => refreshFits(study), FIT_POLL_MS);
}

// `beside(participant)`: the cell of a per-participant row that starts their fitted robot beside their hunt
function fitTable(t, beside) {
  const named = t.columns[0] === "participant";
  const extra = named && beside ? (r) => `<td>${beside(r[0])}</td>` : () => "";
  const rows = t.rows.map((r) => `<tr>${r.map((c, i) => `<td>${escapeHtml(i === 0 && named ? personName(c) : c)}</td>`).join("")}${extra(r)}</tr>`).join("")
    || `<tr><td colspan="${t.columns.length}" class="muted">none</td></tr>`;
  const head = t.columns.map((c) => `<th>${escapeHtml(c)}</th>`).join("") + (named && beside ? "<th></th>" : "");
  const html = `<div class="scroll-x"><table><thead><tr>${head}</tr></thead>
    <tbody>${rows}</tbody></table></div>`;
  return `<h3>${escapeHtml(t.title)}</h3>` + folded(html, t.rows.length);
}

// a long table (a lag test per m and condition, a study's participants) folded behind its row count
function folded(html, n) {
  return n > FOLD_ROWS ? `<details><summary>${n} rows</summary>${html}</details>` : html;
}

async function showFitResult(id) {
  const box = $("fit-result");
  let job;
  try { job = await get(`/api/fits/${id}`); } catch (e) { box.innerHTML = `<p class="error">${escapeHtml(e.message)}</p>`; return; }
  const s = job.summary || {};
  if (s.error) { box.innerHTML = `<p class="error">${escapeHtml(s.error)}</p>`; return; }
  const family = ROBOT_FAMILY[job.analysis];
  const robots = s.robots || [];
  const beside = family && robots.length
    ? (who) => `<button type="button" data-beside="${escapeHtml(who)}" title="their ${family} hunt replayed beside the robot this fit drives and the default ones">their hunt beside the fitted robot</button>`
    : null;
  const flags = (s.flags || []).map((f) => `<tr><td>${escapeHtml(f.where)}</td><td>${escapeHtml(f.parameter)}</td><td>${escapeHtml(f.flag)}</td>
    <td class="wrap" style="text-align:left">${escapeHtml(f.reason)}</td></tr>`).join("");
  box.innerHTML = `<h2>What the ${escapeHtml(job.analysis)} fit found <span class="muted">job ${id.slice(0, 8)}, ${(job.finished_at || "").replace("T", " ").slice(0, 19)}</span>
      <button type="button" id="fit-result-close">Close</button></h2>
    ${(s.tables || []).map((t) => fitTable(t, beside)).join("")}
    <h3>What the data cannot tell (${(s.flags || []).length} flags)</h3>
    ${folded(`<div class="scroll-x"><table><thead><tr><th>where</th><th>parameter</th><th>flag</th><th>why</th></tr></thead>
      <tbody>${flags || `<tr><td colspan="4" class="muted">no flag</td></tr>`}</tbody></table></div>`, (s.flags || []).length)}
    ${(s.notes || []).map((n) => `<p class="muted">${escapeHtml(n)}</p>`).join("")}`;
  $("fit-result-close").onclick = () => { box.innerHTML = ""; };
  for (const b of box.querySelectorAll("button[data-beside]")) b.onclick = () => besideFitted(job, robots, family, b.dataset.beside);
  box.scrollIntoView({ behavior: "smooth", block: "start" });
}

// A participant's own hunt (their world, seed and start) replayed in /watch beside the robots this fit's
// parameters drive and the same strategies with their defaults (and frontier, the usual yardstick).
async function besideFitted(job, robots, family, who) {
  const errorBox = $("fit-error");
  let results;
  try { results = await get(`/api/studies/${encodeURIComponent(job.study_id)}/results`); }
  catch (e) { errorBox.textContent = e.message; return; }
  const theirs = results.hunts.filter((h) => h.participant_id === who && h.condition === family);
  const hunt = theirs.find((h) => !["stopped", "crashed"].includes(h.end_reason)) || theirs[0];
  if (!hunt) { errorBox.textContent = `${personName(who)} has no ${family} hunt to replay`; return; }
  const defaults = [...new Set(robots.map((r) => r.strategy)), "frontier"].map((name) => ({ name }));
  replayRun({ replay_session: hunt.session_id, replay_episode: hunt.episode,
    strategies: [...robots.map((r) => ({ name: r.strategy, params_fit: `${job.id}/${r.file}` })), ...defaults] }, errorBox);
}
