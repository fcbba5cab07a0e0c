// Step `instructions` (app/study/steps/instructions.py): a page of text; Space or Continue moves on.
// Needs from the view: title, text.
// Sends: POST /advance {step}; the answer is the next view.
"use strict";
window.STEPS = window.STEPS || {};

window.STEPS.instructions = async function instructions(view) {
  const go = el("button", { className: "primary", type: "button", textContent: "Continue", id: "continue" });
  show(el("h1", { textContent: view.title }), el("p", { className: "text", textContent: view.text }),
    el("p", { className: "muted", textContent: "Press Space or click Continue." }), go);
  await Promise.race([new Promise((r) => go.addEventListener("click", r, { once: true })), waitKey([" ", "Enter"])]);
  go.disabled = true;
  render(await api("/advance", { step: view.step }));
};
