// Step `device` (app/study/steps/device.py): is this browser fit for the 3D hunt?
// Needs from the view: title, text, policy ("refuse" | "warn" | "allow"), min_width_px, min_height_px, min_fps.
// Measures: the WebGL renderer (WEBGL_debug_renderer_info, else the masked one), the window size, a key
// press (the space bar) and the frame rate (requestAnimationFrame over about a second).
// Sends: POST /device {step, renderer, vendor, width_px, height_px, fps, key, touch}. The server judges
// the report (it reads "software or not" from the renderer itself) and answers {verdict, problems, view}:
// pass / allow: go on; warn: show the problems, then go on; refuse: show them and offer to check again.
"use strict";
window.STEPS = window.STEPS || {};

(() => {
  function webgl() {
    const canvas = document.createElement("canvas");
    const gl = canvas.getContext("webgl2") || canvas.getContext("webgl") || canvas.getContext("experimental-webgl");
    if (!gl) return { renderer: null, vendor: null };
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const out = {
      renderer: String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER) || ""),
      vendor: String(gl.getParameter(info ? info.UNMASKED_VENDOR_WEBGL : gl.VENDOR) || ""),
    };
    const lose = gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();  // give the context back: the hunt's view needs one
    return out;
  }

  function frameRate(ms) {
    // frames drawn in `ms` of requestAnimationFrame, per second (a hidden tab draws none)
    return new Promise((resolve) => {
      let frames = 0, t0 = null;
      function tick(t) {
        if (t0 === null) t0 = t;
        else frames += 1;
        if (t - t0 < ms) requestAnimationFrame(tick);
        else resolve(Math.round((frames * 1000 / (t - t0)) * 10) / 10);
      }
      requestAnimationFrame(tick);
    });
  }

  async function check(view) {
    const status = el("p", { className: "muted", id: "device-status", textContent: "Measuring…" });
    show(el("h1", { textContent: view.title }), el("p", { className: "text", textContent: view.text }), status);
    const gl = webgl();
    const fps = await frameRate(1000);
    status.textContent = "Now press the space bar.";
    status.className = "big";
    const key = await waitKey([" "]);
    return {
      step: view.step, renderer: gl.renderer, vendor: gl.vendor, width_px: window.innerWidth,
      height_px: window.innerHeight, fps, key, touch: navigator.maxTouchPoints > 0,
    };
  }

  function problemsList(problems) {
    return el("ul", { className: "problems", id: "device-problems" }, ...problems.map((p) => el("li", { textContent: p })));
  }

  async function button(label, id) {
    const go = el("button", { className: "primary", type: "button", textContent: label, id });
    screen.append(el("p", { className: "muted", textContent: "Press Enter or click the button." }), go);
    go.focus();
    await Promise.race([new Promise((r) => go.addEventListener("click", r, { once: true })), waitKey(["Enter"])]);
    go.disabled = true;
  }

  window.STEPS.device = async function device(view) {
    for (;;) {
      const report = await check(view);
      const result = await api("/device", report);
      if (result.verdict === "pass" || result.verdict === "allow") return render(result.view);
      if (result.verdict === "warn") {
        show(el("h1", { textContent: "Your device may make the hunt hard" }), problemsList(result.problems),
          el("p", { className: "text", textContent: "You can go on, but the 3D view may be slow or small. A computer with a graphics card and a larger window work best." }));
        await button("Continue anyway", "device-continue");
        return render(result.view);
      }
      show(el("h1", { textContent: "This study cannot run on this device as it is" }), problemsList(result.problems),
        el("p", { className: "text", textContent: "Fix what is listed (a larger window, another browser or computer), then check again." }));
      await button("Check again", "device-again");
    }
  };
})();
