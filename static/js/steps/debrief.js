// Step `debrief` (app/study/steps/debrief.py): what the study was about, and an optional comment.
// Needs from the view: title, text, comments (show a comment box).
// Sends: POST /debrief {step, comment} (comment null when empty or not asked for).
"use strict";
window.STEPS = window.STEPS || {};

window.STEPS.debrief = async function debrief(view) {
  const box = view.comments ? el("textarea", { id: "debrief-comment", rows: 4, maxLength: 4000, placeholder: "Any comments? (optional)" }) : null;
  const go = el("button", { className: "primary", type: "button", textContent: "Finish", id: "continue" });
  show(el("h1", { textContent: view.title }), el("p", { className: "text", textContent: view.text }),
    ...(box ? [el("label", { htmlFor: "debrief-comment", textContent: "Comments (optional)" }), box] : []), el("p", {}, go));
  await new Promise((r) => go.addEventListener("click", r, { once: true }));
  go.disabled = true;
  const comment = box && box.value.trim() ? box.value.trim() : null;
  render(await api("/debrief", { step: view.step, comment }));
};
