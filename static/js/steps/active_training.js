// Step `active_training` (app/study/steps/active_training.py): what treasure looks like, before the hunts.
// Needs from the view: trial, n_trials, feature_ms, class_ms, items (the current one and those after it:
// each one's features in order, then its class).
// Sends: POST /advance {step, trial} after each item; the server paces them (425 names the wait).
"use strict";
window.STEPS = window.STEPS || {};

(() => {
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

  window.STEPS.active_training = async function activeTraining(view) {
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
  };
})();
