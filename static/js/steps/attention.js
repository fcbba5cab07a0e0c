// Step `attention` (app/study/steps/attention.py): an attention check, scored on the server.
// Needs from the view: title, question, options (the right one is never sent).
// Sends: POST /attention {step, option} (the option's index); the answer moves the participant on.
"use strict";
window.STEPS = window.STEPS || {};

window.STEPS.attention = async function attention(view) {
  const buttons = view.options.map((text, i) => el("button", { type: "button", className: "option", id: `option-${i}`, textContent: text }));
  show(el("h1", { textContent: view.title }), el("p", { className: "text", textContent: view.question }),
    el("div", { className: "options" }, ...buttons));
  const option = await new Promise((resolve) => buttons.forEach((b, i) => b.addEventListener("click", () => resolve(i), { once: true })));
  buttons.forEach((b) => { b.disabled = true; });
  render(await api("/attention", { step: view.step, option }));
};
