// Step `active` (app/study/steps/active.py): the hunt in 3D, one per condition.
// Needs from the view: trial, n_trials, condition_text, duration_text, budget, notice, running, fullscreen,
// class_values, class_labels. Sends: POST /active/start ({viser_path, hud}); then the hunt's websocket
// (/ws/study/<id>): view_ready (the view drew its first frame), keys, reveal and classify in, the HUD out; the first-person view is viser's client in
// the iframe, through the relay (viser_path). At the hunt's end: GET /view.
"use strict";
window.STEPS = window.STEPS || {};

(() => {
  function hunt(view, started) {
    screen.hidden = true;
    const box = document.getElementById("hunt");
    box.hidden = false;
    const iframe = document.getElementById("view");
    const hint = document.getElementById("view-hint");
    hint.hidden = false;
    iframe.classList.remove("ready");
    iframe.addEventListener("load", () => {
      // viser's own W/A/S/D/arrow keys would move its camera if its frame had focus: stop them there
      try {
        iframe.contentWindow.addEventListener("keydown", (e) => e.stopImmediatePropagation(), true);
        iframe.contentDocument.hasFocus = () => true;  // viser reconnects only while focused
        // Nothing of viser's own interface over the participant's view (its control panel, share button,
        // notifications such as "Software WebGL rendering detected"): only its canvases are drawn.
        const style = iframe.contentDocument.createElement("style");
        style.textContent = "body * { visibility: hidden !important; } canvas { visibility: visible !important; }";
        iframe.contentDocument.head.append(style);
        iframe.classList.add("ready");
        watchFirstFrame(iframe.contentWindow);
      } catch (e) { /* same origin: never happens */ }
    });
    // The hunt's clock starts when the view has drawn (app/live/participants.py, "The clock"). viser's
    // client draws its empty scene before the hunt's arrives, so a draw counts only in an animation frame
    // that began after the HUD said the scene was sent (`view_attached`), one frame later still (the scene's
    // messages and the HUD travel on different sockets); the report goes on the frame after that draw,
    // once it was presented. The draw functions are wrapped as soon as the frame's new document exists. If
    // no report comes the server starts the clock after a short grace.
    let viewReady = false;
    let attachedFrame = null;  // the frame number from which a draw shows the hunt's scene
    let frameNo = 0;
    function watchFirstFrame(win) {
      if (!win || win.__huntWatched || !String(win.location.href).includes("/viser/")) return false;
      win.__huntWatched = true;
      let drew = false;
      for (const name of ["WebGLRenderingContext", "WebGL2RenderingContext"]) {
        const proto = win[name] && win[name].prototype;
        if (!proto) continue;
        for (const fn of ["drawArrays", "drawElements", "drawArraysInstanced", "drawElementsInstanced", "drawRangeElements"]) {
          const original = proto[fn];
          if (typeof original !== "function") continue;
          proto[fn] = function (...args) {
            if (attachedFrame !== null && frameNo >= attachedFrame) drew = true;
            return original.apply(this, args);
          };
        }
      }
      const poll = () => {
        if (ended) return;
        frameNo += 1;
        if (frameNo === attachedFrame) win.dispatchEvent(new win.Event("resize"));  // a draw, even on demand
        if (!drew) { win.requestAnimationFrame(poll); return; }
        win.requestAnimationFrame(() => { viewReady = true; send({ type: "view_ready" }); });
      };
      win.requestAnimationFrame(poll);
      return true;
    }
    const early = setInterval(() => {  // the new document, as soon as it replaces the old one
      try { if (ended || watchFirstFrame(iframe.contentWindow)) clearInterval(early); } catch (e) { /* not yet */ }
    }, 5);
    iframe.src = `/viser/?websocket=${encodeURIComponent(WS_BASE + started.viser_path)}`;
    const held = new Set();
    let hud = started.hud;
    let ws = null;
    let sentKeys = "";
    let ended = false;
    const send = (msg) => { if (ws && ws.readyState === 1) ws.send(JSON.stringify(msg)); };
    const KEYMAP = { arrowup: "f", w: "f", arrowdown: "b", s: "b", arrowleft: "l", a: "l", arrowright: "r", d: "r" };
    function sendKeys(repeat) {
      const forward = (held.has("f") ? 1 : 0) - (held.has("b") ? 1 : 0);
      const turn = (held.has("l") ? 1 : 0) - (held.has("r") ? 1 : 0);
      const k = `${forward},${turn}`;
      if (k !== sentKeys || (repeat && k !== "0,0")) { sentKeys = k; send({ type: "keys", forward, turn }); }
    }
    // Held keys expire on the server unless repeated (app/live/participants.py, KEY_HOLD_S = 0.5 s): a lost
    // or late key-up stops the avatar within half a second.
    const keyRepeat = setInterval(() => sendKeys(true), 100);
    const reveal = () => { if (hud && hud.target) send({ type: "reveal", target: hud.target.label }); };
    const classify = (i) => { if (hud && hud.target) send({ type: "classify", target: hud.target.label, label: view.class_values[i] }); };
    function onDown(ev) {
      const k = ev.key.toLowerCase();
      if (KEYMAP[k]) { ev.preventDefault(); held.add(KEYMAP[k]); sendKeys(); return; }
      if (ev.repeat) return;
      if (k === "r") reveal();
      else if (k === "t") classify(0);
      else if (k === "n") classify(1);
    }
    function onUp(ev) {
      const k = ev.key.toLowerCase();
      if (KEYMAP[k]) { ev.preventDefault(); held.delete(KEYMAP[k]); sendKeys(); }
    }
    document.addEventListener("keydown", onDown);
    document.addEventListener("keyup", onUp);
    window.addEventListener("blur", () => { held.clear(); sendKeys(); });
    document.getElementById("reveal").onclick = reveal;
    document.getElementById("classify-0").onclick = () => classify(0);
    document.getElementById("classify-1").onclick = () => classify(1);
    document.getElementById("classify-0").textContent = `${(view.class_labels || view.class_values)[0]} (T)`;
    document.getElementById("classify-1").textContent = `${(view.class_labels || view.class_values)[1]} (N)`;
    document.getElementById("hud-budget-row").hidden = view.budget === null;
    const tape = document.getElementById("compass-tape");
    const COMPASS_PX_PER_DEG = 2.4;
    if (!tape.childElementCount) {  // ticks every 15°, names every 45°, over three turns (it wraps)
      const names = ["N", "NE", "E", "SE", "S", "SW", "W", "NW"];
      for (let b = -360; b <= 720; b += 15) {
        const name = b % 45 === 0 ? names[(((b / 45) % 8) + 8) % 8] : "";
        tape.append(el("span", { textContent: name || "·", className: name ? (name.length === 1 ? "cardinal" : "") : "minor",
          style: `left: ${b * COMPASS_PX_PER_DEG}px` }));
      }
    }
    // The object in reach at the view's edge, or past it (S_I is 60° wide, a 4:3 view ~75°): an arrow at
    // that edge with its label. Its place from its bearing: tan(b) / tan(half the horizontal field), the
    // field from the camera's 60° vertical one and the view's shape.
    const marker = document.getElementById("reach-marker");
    function pointToReach(h) {
      const b = h.target && !h.ended ? h.target.bearing_deg : null;
      const box = iframe.getBoundingClientRect();
      if (b === null || b === undefined || !box.width) { marker.hidden = true; return; }
      const halfField = Math.tan(Math.PI / 6) * box.width / box.height;
      const x = Math.abs(b) >= 85 ? Math.sign(-b) * 9 : -Math.tan(b * Math.PI / 180) / halfField;  // -1 left edge, 1 right
      if (Math.abs(x) < 0.7) { marker.hidden = true; return; }  // well in view: its ring and label mark it
      marker.textContent = x < 0 ? `◀ ${h.target.label} in reach` : `${h.target.label} in reach ▶`;
      marker.classList.toggle("left", x < 0);
      marker.classList.toggle("right", x > 0);
      marker.hidden = false;
    }
    showHud(hud);

    function showHud(h) {
      if (!h) return;
      hud = h;
      const t = Math.max(0, Math.ceil(h.time_left_s));
      document.getElementById("hud-time").textContent = `${Math.floor(t / 60)}:${String(t % 60).padStart(2, "0")}`;
      if (h.budget_left !== null) document.getElementById("hud-budget").textContent = h.budget_left;
      document.getElementById("hud-classified").textContent = h.classified;
      const target = document.getElementById("hud-target");
      if (h.target) {
        target.className = "";
        target.replaceChildren(el("div", { className: "big", textContent: h.target.label }),
          ...h.target.features.map((f) => el("div", { className: "feature" }, el("span", { textContent: f.name }), el("b", { textContent: f.value ?? "?" }))),
          el("div", { className: "muted", textContent: h.target.classified ? `you said: ${h.target.classified}` : "" }));
      } else {
        target.className = "muted";
        target.textContent = "none: walk up to an object";
      }
      const can = !!h.target && !h.target.classified && !h.ended;
      document.getElementById("reveal").disabled = !can;
      document.getElementById("classify-0").disabled = !can;
      document.getElementById("classify-1").disabled = !can;
      document.getElementById("hud-message").textContent = h.message || "";
      if (h.heading_deg !== undefined) {  // a compass: bearing clockwise from the trial's own north
        const bearing = ((90 - h.heading_deg) % 360 + 360) % 360;
        tape.style.transform = `translateX(${-bearing * COMPASS_PX_PER_DEG}px)`;
      }
      document.getElementById("contact").hidden = !h.contact || !!h.ended;
      pointToReach(h);
      hint.hidden = h.started;
      if (h.view_attached && attachedFrame === null) attachedFrame = frameNo + 2;
      if (h.ended && !ended) finish(h.ended);
    }
    let dropped = false;  // the socket broke (network or server gone): a hunt found gone then was not ended by time
    function connect() {
      ws = new WebSocket(`${WS_BASE}/ws/study/${encodeURIComponent(STUDY)}?page=${PAGE}`);  // the live page (study.js)
      ws.onmessage = (ev) => { const m = JSON.parse(ev.data); if (m.type === "hud") { dropped = false; showHud(m); } };
      ws.onopen = () => { sentKeys = ""; sendKeys(); if (viewReady) send({ type: "view_ready" }); };
      ws.onclose = (ev) => {
        if (ended) return;
        if (ev.code === 4409) return dropped ? abandon() : finish();  // no hunt runs (any more)
        dropped = true;
        document.getElementById("hud-message").textContent = "Connection lost, reconnecting…";
        setTimeout(connect, 1000);  // a network blip: the hunt goes on, reconnect
      };
    }
    function leave() {
      if (ended) return false;
      ended = true;
      marker.hidden = true;
      clearInterval(keyRepeat);
      document.removeEventListener("keydown", onDown);
      document.removeEventListener("keyup", onUp);
      if (ws) ws.close();
      iframe.src = "about:blank";
      return true;
    }
    const ENDED_TITLES = { time_up: "Time is up", all_classified: "Every object is classified",
      stopped: "The hunt was interrupted", crashed: "The hunt was interrupted" };
    async function finish(reason) {
      if (!leave()) return;
      const title = ENDED_TITLES[reason] || "The hunt is over";
      show(el("h1", { textContent: title }), el("p", { className: "muted", textContent: "Saving…" }));
      await sleep(600);
      render(await api("/view"));
    }
    function abandon() {  // the server lost the hunt (it restarted): it says what comes now
      if (leave()) recover();
    }
    connect();
  }

  window.STEPS.active = async function active(view) {
    if (!view.running) {
      const go = el("button", { className: "primary", type: "button", textContent: "Start", id: "start-hunt" });
      show(el("h1", { textContent: `Hunt ${view.trial + 1} of ${view.n_trials}` }),
        ...(view.notice ? [el("p", { className: "notice", id: "hunt-notice", textContent: view.notice })] : []),
        el("p", { className: "text", textContent: `${view.condition_text}\nYou have ${view.duration_text}.` +
          (view.budget !== null ? ` You have ${view.budget} coins.` : "") }),
        el("p", { className: "muted", textContent: "Press Space or click Start." + (view.fullscreen ? " The hunt fills the screen." : "") }), go);
      await Promise.race([new Promise((r) => go.addEventListener("click", r, { once: true })), waitKey([" ", "Enter"])]);
    }
    if (view.fullscreen && window.Fullscreen) Fullscreen.request();  // inside the key's or click's activation
    const started = await api("/active/start", {});
    hunt(view, started);
  };
})();
