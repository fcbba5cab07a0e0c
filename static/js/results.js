// A study's results on /admin (app/web/results.py): the counts, the passive table, the plots (each with its
// PNG, SVG and CSV), the trajectories (a click on a participant's panel replays their hunt beside robots).
// It reads the results again every REFRESH_MS while it is open: a study's results grow as people finish.
"use strict";
const REFRESH_MS = 20000;
const resultsView = { study: null, timer: null };

const PEOPLE = [
  ["entered", "entered"], ["consented", "consented"], ["included", "included"], ["finished", "finished"],
  ["excluded", "excluded"], ["pilots_left_out", "pilots (left out)"], ["deleted", "data deleted"],
  ["interrupted", "interrupted"], ["device_warnings", "device warnings"], ["attention_failures", "attention failures"],
  ["slowed_hunts", "hunts slowed (server behind real time)"],
];
const PLOT_TITLES = { accuracy: "Passive task: accuracy and time-outs", rt: "Passive task: response times", hunts: "Hunts by condition" };

function plotUrl(study, name, ext, stamp) {
  return `/api/studies/${encodeURIComponent(study)}/results/${encodeURIComponent(name)}.${ext}` + (stamp ? `?t=${stamp}` : "");
}

function downloads(study, name) {
  return ["png", "svg", "csv"].map((ext) => `<a class="button" download href="${plotUrl(study, name, ext)}">${ext.toUpperCase()}</a>`).join(" ");
}

async function showResults(study) {
  clearTimeout(resultsView.timer);
  resultsView.study = study;
  const box = $("results");
  box.hidden = false;
  let r;
  try {
    r = await get(`/api/studies/${encodeURIComponent(study)}/results`);
  } catch (e) { box.innerHTML = `<p class="error">${escapeHtml(e.message)}</p>`; return; }
  if (resultsView.study !== study) return;  // another study was asked for meanwhile
  const stamp = Date.now();
  const p = r.people;
  const taken = p.time_taken_min;
  const cards = PEOPLE.map(([k, label]) => `<div class="stat"><b>${p[k]}</b><span>${label}</span></div>`).join("")
    + `<div class="stat"><b>${taken.median === null ? "–" : fmt(taken.median, 1)}</b><span>median minutes to finish`
    + (taken.n > 1 ? ` (IQR ${fmt(taken.q25, 1)}–${fmt(taken.q75, 1)})` : "") + `</span></div>`;
  const passive = r.passive.map((c) => `<tr><td>${escapeHtml(c.group)}</td><td>${c.phase}</td><td>${c.deadline_ms}</td>
    <td>${c.trials}</td><td>${c.answered}</td><td>${fmt(c.timed_out_share, 2)}</td>
    <td>${fmt(c.accuracy, 2)} <span class="muted">[${fmt(c.accuracy_low, 2)}, ${fmt(c.accuracy_high, 2)}]</span></td>
    <td>${fmt(c.rt_q25_ms, 0)} / ${fmt(c.rt_median_ms, 0)} / ${fmt(c.rt_q75_ms, 0)}</td></tr>`).join("")
    || `<tr><td colspan="8" class="muted">no passive trials yet</td></tr>`;
  const figures = r.plots.map((name) => {
    let title = PLOT_TITLES[name] || `Trajectories: ${name.replace("trajectories-", "")}`;
    if (name === "hunts") {
      title += r.robots
        ? ` — robots on the same worlds from the robots job of ${(r.robots.finished_at || "").replace("T", " ").slice(0, 16)} (${r.robots.n_hunts} hunts)`
        : " — run the robots job under Fits to draw robots on the same worlds";
    }
    const traj = name.startsWith("trajectories-");
    return `<figure class="plot"><figcaption>${escapeHtml(title)} ${downloads(study, name)}</figcaption>
      <img alt="${escapeHtml(title)}" data-plot="${escapeHtml(name)}" ${traj ? 'class="clickable" title="click a participant to replay their hunt beside robots"' : ""}
        src="${plotUrl(study, name, "png", stamp)}"></figure>`;
  }).join("");
  box.innerHTML = `<h2>Results of <code>${escapeHtml(r.study.id)}</code> · ${escapeHtml(r.study.name)}
      <span class="muted">read ${new Date(stamp).toLocaleTimeString()}, again every ${REFRESH_MS / 1000} s</span>
      <button type="button" id="results-close">Close</button></h2>
    <p class="muted">Participants not excluded, not pilots, data not deleted; ${p.hunts} hunts, ${p.passive_trials} passive trials.</p>
    <div class="stats">${cards}</div>
    <h2>Passive task <a class="button" download href="${plotUrl(study, "accuracy", "csv")}">CSV</a></h2>
    <div class="scroll-x"><table><thead><tr><th>group</th><th>phase</th><th>deadline [ms]</th><th>trials</th><th>answered</th>
      <th>timed out</th><th>accuracy [95 %]</th><th>RT q25 / median / q75 [ms]</th></tr></thead><tbody>${passive}</tbody></table></div>
    <p class="error" id="results-error"></p>
    ${figures}`;
  $("results-close").onclick = () => {
    clearTimeout(resultsView.timer); resultsView.study = null; box.hidden = true;
    clearTimeout(fitsView.timer); fitsView.study = null; $("fits").hidden = true;
  };
  if (fitsView.study !== study || $("fits").hidden) showFits(study);  // not at every refresh: a form is being filled
  for (const img of box.querySelectorAll("img.clickable")) {
    img.onclick = (e) => replayPanel(study, img, e);
    img.onmousemove = async (e) => {  // the panel under the pointer, named (a large study's panels have no labels)
      const hit = await panelAt(study, img, e);
      img.title = hit ? `participant ${hit.participant_id.slice(0, 8)}: click to replay their hunt beside robots` : "";
    };
  }
  resultsView.timer = setTimeout(() => { if (resultsView.study === study && !box.hidden) showResults(study); }, REFRESH_MS);
}

async function panelAt(study, img, e) {
  // the panels' boxes are in the image's own pixels; the page may show it smaller
  if (!img.areas) img.areas = get(plotUrl(study, img.dataset.plot, "areas"));
  const areas = await img.areas;
  const x = e.offsetX * areas.width_px / img.clientWidth, y = e.offsetY * areas.height_px / img.clientHeight;
  return areas.areas.find((a) => x >= a.x0 && x <= a.x1 && y >= a.y0 && y <= a.y1);
}

async function replayPanel(study, img, e) {
  const hit = await panelAt(study, img, e);
  if (!hit) return;
  replayRun({ replay_session: hit.session_id, replay_episode: hit.episode,
    strategies: [{ name: "adaptive-switch" }, { name: "frontier" }] }, $("results-error"));
}
