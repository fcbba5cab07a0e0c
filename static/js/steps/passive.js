// Step `passive` (app/study/steps/passive.py): pick the treasure of two stimuli, against the clock.
// Needs from the view: phase, deadline_ms, cues (each cue's name and values, to draw the stimuli).
// The next trial is asked for only while the page is visible (whenVisible, study.js).
// Per trial: POST /passive/next gives {id, trial, n_trials, left, right, deadline_ms, feedback} (never the
// correct side); the answer {id, response, rt_ms, timed_out} waits in the answer queue (study.js) until
// POST /passive/answer acknowledges it ({correct} only with feedback). After the step's last trial: GET /view.
"use strict";
window.STEPS = window.STEPS || {};

(() => {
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

  window.STEPS.passive = async function passive(view) {
    const canvas = el("canvas", { className: "stimuli", width: 1200, height: 600, id: "stimuli" });
    const feedback = el("div", { className: "feedback", id: "feedback" });
    const pending = el("div", { className: "pending", id: "pending" });
    const counter = el("span", { id: "trial-counter" });
    show(el("h1", { textContent: view.phase === "training" ? "Practice: pick the treasure" : "Pick the treasure" }),
      el("p", { className: "keys" }, el("kbd", { textContent: "F" }), " left   —   right ", el("kbd", { textContent: "J" }),
        el("span", { className: "muted", textContent: `   (or click) · ${view.deadline_ms / 1000} s per trial · ` }), counter),
      canvas, feedback, pending);
    for (;;) {
      // a trial is issued only to a page someone sees (a hidden tab's trial would time out unseen)
      await whenVisible();
      // the fixation cross comes first: the server's clock runs from issuing the trial, so it is drawn at once
      fixation(canvas);
      await sleep(500);
      if (document.visibilityState !== "visible") continue;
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
  };
})();
