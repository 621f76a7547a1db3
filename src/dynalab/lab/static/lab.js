// The dynalab lab page: builds the scenario form from GET /api/models/{name}, runs
// POST /api/simulate, draws the curves (uPlot) and the mechanism (2-D canvas), and
// downloads POST /api/export/{fmt}. Plain JS, no build step. Every text is by id from
// dynalab's catalog (i18n.js: GET /api/i18n/{lang}); the API answers in the page's language
// (each request says it in Accept-Language), so model texts and messages follow it.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const LIVE_LIMIT_S = 0.05;   // sliders re-simulate while a run takes under this
  const DEBOUNCE_MS = 120;
  const I18N = window.dynalabI18n;
  const state = {
    lang: null, model: null, result: null, plots: [], frame: 0,
    playing: false, lastTick: 0, simTime: 0, lastElapsed: 0, seq: 0, equationsRendered: false,
    spanEdited: false,
  };

  // ---- texts ------------------------------------------------------------
  const t = (key, vars) => I18N.t(key, vars);

  // The page's texts in `lang`, whose table is loaded (at once: no request on the way).
  function applyLanguage(lang) {
    state.lang = lang;
    I18N.use(lang);
    document.documentElement.lang = lang;
    $("lang").value = lang;
    for (const el of document.querySelectorAll("[data-i18n]")) el.textContent = t(el.dataset.i18n);
    $("play").textContent = t(state.playing ? "anim.pause" : "anim.play");
    if ($("run").disabled) $("run").textContent = t("running");
    if (!$("live-note").hidden) showLiveNote();
    if (state.result) { renderSummary(); drawCurves(); }
  }

  // The user's choice: kept for the next visit; the model's texts asked again in `lang`.
  async function changeLanguage(lang) {
    try { localStorage.setItem("dynalab.lang", lang); } catch (e) { /* private mode */ }
    if (!I18N.has(lang)) await I18N.load(lang);
    applyLanguage(lang);
    await refreshModelTexts(lang);
  }

  // The catalog's titles and the model's descriptions and notes in `lang`; the form keeps
  // what the user typed (only texts change).
  async function refreshModelTexts(lang) {
    const data = await (await api("/api/models")).json();
    if (lang !== state.lang) return;   // changed again meanwhile
    const titles = new Map(data.models.map((m) => [m.name, m.title]));
    for (const o of $("model").options)
      if (titles.has(o.value)) o.textContent = o.value + " — " + titles.get(o.value);
    const name = state.model && state.model.name;
    if (!name) return;
    const m = await (await api("/api/models/" + encodeURIComponent(name))).json();
    if (lang !== state.lang || !state.model || state.model.name !== name) return;
    for (const key of ["title", "description", "equations", "controls"]) state.model[key] = m[key];
    $("model-description").textContent = m.description || m.title || "";
    $("equations").textContent = m.equations || "";
    for (const p of m.parameters) {
      const wrap = document.querySelector('#params label[data-param-for="' + CSS.escape(p.name) + '"]');
      if (!wrap) continue;
      wrap.title = p.description || "";
      const small = wrap.querySelector("small");
      if (small) small.textContent = p.description || "";
      else if (p.description) wrap.append(el("small", {}, p.description));
    }
    const c = (m.controls || []).find((k) => k.name === $("control").value);
    $("control-description").textContent = c ? c.description || "" : "";
  }

  // ---- numbers and fields -------------------------------------------------
  function fmt(v) {
    if (v === null || v === undefined) return "—";
    const a = Math.abs(v);
    return (a !== 0 && (a < 1e-3 || a >= 1e5)) ? v.toExponential(3) : String(+v.toPrecision(6));
  }

  function parseNumber(text, field) {
    const s = String(text).trim();
    const v = s === "" ? NaN : Number(s);
    if (!Number.isFinite(v)) throw { error: t("error.notnumber", { field: field, value: s }), field: field };
    return v;
  }

  function optionalNumber(text, field) {
    return String(text).trim() === "" ? null : parseNumber(text, field);
  }

  function el(tag, attrs, text) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function labelled(name, unit) {
    return unit && unit !== "1" ? name + " [" + unit + "]" : name;
  }

  // A parameter: a number box and a slider from 0 to 2x its default (log-free, classroom range).
  function paramField(p) {
    const wrap = el("label", { class: "param", title: p.description || "", "data-param-for": p.name });
    wrap.append(el("span", {}, labelled(p.name, p.unit)));
    const box = el("input", { type: "text", value: String(p.value),
      "data-param": p.name, "data-field": "params." + p.name });
    const hi = p.value === 0 ? 1 : 2 * Math.abs(p.value);
    const lo = p.value < 0 ? -hi : 0;
    const slider = el("input", { type: "range", min: String(lo), max: String(hi),
      step: String((hi - lo) / 200), value: String(p.value), "aria-label": p.name });
    slider.addEventListener("input", () => { box.value = String(+Number(slider.value).toPrecision(6)); liveRun(); });
    box.addEventListener("change", () => { slider.value = box.value; });
    wrap.append(box, slider);
    if (p.description) wrap.append(el("small", {}, p.description));
    return wrap;
  }

  function valueField(name, unit, value, attr, field) {
    const wrap = el("label", {});
    wrap.append(el("span", {}, labelled(name, unit)));
    const attrs = { type: "text", value: String(value), "data-field": field };
    attrs[attr] = name;
    wrap.append(el("input", attrs));
    return wrap;
  }

  // ---- models -------------------------------------------------------------
  // The API answers in the page's language (dynalab.lab.language: Accept-Language).
  async function api(path, body) {
    const headers = state.lang ? { "Accept-Language": state.lang } : {};
    const init = body === undefined ? { headers: headers } : {
      method: "POST", headers: Object.assign({ "Content-Type": "application/json" }, headers),
      body: JSON.stringify(body) };
    let resp;
    try { resp = await fetch(path, init); } catch (e) {
      throw { error: t("error.network", { detail: e.message || e }), field: null };
    }
    if (resp.ok) return resp;
    let data = null;
    try { data = await resp.json(); } catch (e) { /* not JSON */ }
    if (data && data.error) throw data;
    if (resp.status === 503) throw { error: t("error.busy"), field: null };
    if (resp.status === 413) throw { error: t("error.toolarge"), field: null };
    throw { error: t("error.http", { status: resp.status }), field: null };
  }

  async function loadModels() {
    const sel = $("model");
    sel.replaceChildren(el("option", { value: "" }, t("model.loading")));
    const data = await (await api("/api/models")).json();
    sel.replaceChildren(...data.models.map((m) => el("option", { value: m.name }, m.name + " — " + m.title)));
    const wanted = new URLSearchParams(location.search).get("model");
    if (wanted && data.models.some((m) => m.name === wanted)) sel.value = wanted;
    await chooseModel(sel.value);
  }

  async function chooseModel(name) {
    clearErrors();
    stopPlaying();
    const m = await (await api("/api/models/" + encodeURIComponent(name))).json();
    state.model = m;
    $("model-description").textContent = m.description || m.title || "";
    $("equations").textContent = m.equations || "";
    state.equationsRendered = window.dynalabEquations.show($("equations-math"), $("equations-text"),
                                                           m.equations_latex);
    $("params").replaceChildren(...m.parameters.map(paramField));
    $("x0").replaceChildren(...m.states.map((s) => valueField(s.name, s.unit, s.x0, "data-state", "x0")));
    buildInput(m);
    buildControls(m);
    const d = m.defaults || {};
    $("solver").value = d.solver || "ode45";
    $("reltol").value = String(d.RelTol !== undefined ? d.RelTol : 1e-3);
    $("abstol").value = String(d.AbsTol !== undefined ? d.AbsTol : 1e-6);
    state.spanEdited = false;
    showSpan(d.tspan || [0, 10]);
    state.result = null;
    state.body = null;
    $("curves").replaceChildren();
    for (const id of ["summary", "anim-box", "player", "downloads"]) $(id).hidden = true;
    $("results-empty").hidden = false;
  }

  function showSpan(span) {
    $("t0").value = String(span[0]);
    $("tf").value = String(span[span.length - 1]);
  }

  function buildInput(m) {
    const none = m.inputs.length === 0;
    $("u-none").hidden = !none;
    $("input-modes").hidden = none;
    $("u-constant").replaceChildren(...m.inputs.map((i) => valueField(i.name, i.unit, i.u0, "data-input", "u")));
    $("u-expr").value = m.inputs.map((i) => String(i.u0)).join(", ");
    setInputMode("default");
  }

  function setInputMode(mode) {
    for (const r of document.querySelectorAll("input[name=umode]")) r.checked = r.value === mode;
    const none = !state.model || state.model.inputs.length === 0;
    $("u-constant").hidden = none || mode !== "constant";
    $("u-expression").hidden = none || mode !== "expression";
    $("u-default").hidden = none || mode !== "default";
  }

  function buildControls(m) {
    const controls = m.controls || [];
    $("control-set").hidden = controls.length === 0;
    const sel = $("control");
    sel.replaceChildren(el("option", { value: "", "data-i18n": "setup.control.none" }, t("setup.control.none")),
      ...controls.map((c) => el("option", { value: c.name }, c.name)));
    sel.value = "";
    controlChanged();
  }

  function controlChanged() {
    const c = (state.model.controls || []).find((k) => k.name === $("control").value);
    $("control-options").hidden = !c;
    $("control-description").textContent = c ? c.description || "" : "";
    // Closed loops run on ode45 and are not rerun tighter (the API refuses both).
    $("input-set").hidden = Boolean(c);
    $("solver").disabled = Boolean(c);
    $("check").disabled = Boolean(c);
    if (c) { $("solver").value = "ode45"; $("check").checked = false; }
    // Until the user types a span, a closed loop runs on its scenario's own (the request
    // leaves tspan out), and the fields show it.
    if (!state.spanEdited) showSpan(c && c.tspan ? c.tspan : (state.model.defaults || {}).tspan || [0, 10]);
    if (!c) return;
    $("control-umax").value = c.umax === null || c.umax === undefined ? "" : String(c.umax);
    const tracks = c.tracks || [];
    $("control-track-label").hidden = tracks.length === 0;
    $("control-track").replaceChildren(el("option", { value: "" }, "—"),
      ...tracks.map((k) => el("option", { value: k }, k)));
  }

  // ---- the request ----------------------------------------------------------
  function scenario() {
    const m = state.model;
    const params = {};
    for (const box of document.querySelectorAll("#params input[data-param]"))
      params[box.dataset.param] = parseNumber(box.value, "params." + box.dataset.param);
    const x0 = [...document.querySelectorAll("#x0 input[data-state]")].map(
      (box) => parseNumber(box.value, "x0"));
    const body = {
      model: m.name, params: params, x0: x0, solver: $("solver").value,
      tspan: [parseNumber($("t0").value, "tspan"), parseNumber($("tf").value, "tspan")],
      options: { RelTol: parseNumber($("reltol").value, "options"),
                 AbsTol: parseNumber($("abstol").value, "options") },
      check: $("check").checked, control: null, u: null, points: 400,
    };
    const control = $("control").value;
    if (control && !state.spanEdited) body.tspan = null;  // the scenario's own span
    if (control) {
      body.control = { name: control, umax: optionalNumber($("control-umax").value, "control"),
        Ts: optionalNumber($("control-Ts").value, "control"), track: $("control-track").value || null };
    } else if (m.inputs.length) {
      const mode = document.querySelector("input[name=umode]:checked").value;
      if (mode === "expression") body.u = $("u-expr").value;
      else if (mode === "constant")
        body.u = [...document.querySelectorAll("#u-constant input[data-input]")].map((b) => parseNumber(b.value, "u"));
    }
    return body;
  }

  // ---- errors -----------------------------------------------------------------
  function clearErrors() {
    $("banner").hidden = true;
    $("banner").textContent = "";
    for (const e of document.querySelectorAll(".field-error")) e.textContent = "";
    for (const e of document.querySelectorAll(".invalid")) e.classList.remove("invalid");
  }

  // The API names the field ("x0", "params.m1", "options.RelTol", "u"): the message goes
  // beside that field's group, and on the banner so it is seen on a phone too.
  function showError(err) {
    const text = err && err.error ? err.error : String(err);
    const field = err && err.field ? String(err.field) : null;
    $("banner").textContent = text;
    $("banner").hidden = false;
    if (!field) return;
    const group = field.split(/[.[]/)[0];
    const slot = document.querySelector('.field-error[data-error-for="' + CSS.escape(group) + '"]');
    if (slot) slot.textContent = text;
    const input = document.querySelector('[data-field="' + CSS.escape(field) + '"]');
    if (input) input.classList.add("invalid");
  }

  // ---- running ----------------------------------------------------------------
  async function run(live) {
    let body;
    clearErrors();
    try { body = scenario(); } catch (e) { showError(e); return; }
    const seq = ++state.seq;
    if (!live) { $("run").disabled = true; $("run").textContent = t("running"); }
    try {
      const res = await (await api("/api/simulate", body)).json();
      if (seq !== state.seq) return;   // a newer run was started meanwhile
      state.lastElapsed = res.stats && res.stats.elapsed_s !== null ? res.stats.elapsed_s : Infinity;
      state.body = body;
      showResult(res);
      // One column (a phone): the results are below the form, so bring them up.
      if (!live && window.matchMedia("(max-width: 899px)").matches) $("results-title").scrollIntoView();
    } catch (e) {
      if (seq === state.seq) showError(e);
    } finally {
      $("run").disabled = false;
      $("run").textContent = t("run");
    }
  }

  function showLiveNote() {
    $("live-note").hidden = false;
    $("live-note").textContent = t("live.slow", { ms: Math.round(state.lastElapsed * 1000) });
  }

  let liveTimer = null;
  function liveRun() {
    if (!$("live").checked || !state.result) return;
    if (state.lastElapsed >= LIVE_LIMIT_S) { showLiveNote(); return; }
    clearTimeout(liveTimer);
    liveTimer = setTimeout(() => run(true), DEBOUNCE_MS);
  }

  function showResult(res) {
    state.result = res;
    $("results-empty").hidden = true;
    for (const id of ["summary", "player", "downloads"]) $(id).hidden = false;
    $("live-note").hidden = true;
    if (!res.success && res.message) showError({ error: t("warn.unsuccessful", { message: res.message }) });
    const n = res.t.length;
    $("scrub").max = String(n - 1);
    state.frame = Math.min(state.frame, n - 1);
    $("anim-box").hidden = false;
    $("mechanism").hidden = !res.geometry;
    $("anim-none").hidden = Boolean(res.geometry);
    state.mech = res.geometry ? window.dynalabMechanism.prepare(res.geometry) : null;
    renderSummary();
    drawCurves();
    setFrame(state.frame);
  }

  function renderSummary() {
    const res = state.result;
    const s = res.stats || {};
    const parts = [t("stats.nsteps") + " " + s.nsteps, t("stats.nfailed") + " " + s.nfailed,
      t("stats.nfevals") + " " + s.nfevals,
      t("stats.elapsed") + " " + (s.elapsed_s === null ? "—" : (s.elapsed_s * 1000).toFixed(1) + " ms")];
    if (res.switches && res.switches.length) parts.push(t("stats.switches") + " " + res.switches.length);
    $("stats").textContent = parts.join(" · ");
    const v = $("verdict");
    v.className = "verdict";
    if (res.check) {
      v.textContent = res.check.text || res.check.verdict;
      v.classList.add({ "converged": "ok", "not converged": "bad" }[res.check.verdict] || "na");
    } else {
      v.textContent = t("check.none");
    }
  }

  // ---- curves (uPlot) -------------------------------------------------------------
  // A vertical line at the animation's time on every plot.
  function cursorPlugin() {
    return { hooks: { draw: [(u) => {
      const res = state.result;
      if (!res) return;
      const x = Math.round(u.valToPos(res.t[state.frame], "x", true));
      const ctx = u.ctx;
      ctx.save();
      ctx.strokeStyle = "#d62728";
      ctx.lineWidth = 1.5 * devicePixelRatio;
      ctx.beginPath();
      ctx.moveTo(x, u.bbox.top);
      ctx.lineTo(x, u.bbox.top + u.bbox.height);
      ctx.stroke();
      ctx.restore();
    }] } };
  }

  function panelWidth() {
    return Math.max(260, Math.min($("curves").clientWidth || 600, 900) - 8);
  }

  function makePlot(title, ylabel, series, data, index) {
    const box = el("div", { class: "plot", "data-plot": String(index), "data-ylabel": ylabel });
    $("curves").append(box);
    const colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"];
    const opts = {
      title: title, width: panelWidth(), height: 170,
      cursor: { sync: { key: "dynalab" } }, legend: { show: series.length > 1 },
      scales: { x: { time: false } },
      axes: [{ label: t("results.time"), size: 40 }, { label: ylabel, size: 60 }],
      series: [{ label: "t" }, ...series.map((s, i) => ({
        label: s.label, stroke: s.dash ? "#555" : colors[i % colors.length], width: 1.5,
        dash: s.dash ? [6, 4] : undefined }))],
      plugins: [cursorPlugin()],
    };
    const plot = new uPlot(opts, data, box);
    state.plots.push(plot);
  }

  function drawCurves() {
    const res = state.result;
    for (const p of state.plots) p.destroy();
    state.plots = [];
    $("curves").replaceChildren();
    const col = (rows, j) => rows.map((r) => (r[j] === null ? null : r[j]));
    res.state_names.forEach((name, j) => {
      const ylabel = labelled(name, res.state_units[j]);
      const series = [{ label: name }];
      const data = [res.t, col(res.x, j)];
      if (res.reference && res.reference[0] && res.reference[0].length > j) {
        series.push({ label: t("results.reference"), dash: true });
        data.push(col(res.reference, j));
      }
      makePlot(ylabel, ylabel, series, data, j);
    });
    if (res.input_names.length) {
      const units = [...new Set(res.input_units)];
      const ylabel = res.input_names.length === 1 ? labelled(res.input_names[0], res.input_units[0])
        : t("results.input") + (units.length === 1 ? " [" + units[0] + "]" : "");
      makePlot(t("results.input") + ": " + ylabel, ylabel,
        res.input_names.map((n) => ({ label: n })),
        [res.t, ...res.input_names.map((n, j) => col(res.u, j))], res.state_names.length);
    }
  }

  function drawMechanism() {
    if (state.mech && !$("mechanism").hidden) window.dynalabMechanism.draw($("mechanism"), state.mech, state.frame);
  }

  // ---- time cursor and playback -----------------------------------------------------
  function setFrame(k) {
    const res = state.result;
    if (!res) return;
    state.frame = Math.max(0, Math.min(res.t.length - 1, k | 0));
    state.simTime = res.t[state.frame];
    $("scrub").value = String(state.frame);
    $("time-display").textContent = "t = " + res.t[state.frame].toFixed(3) + " s";
    for (const p of state.plots) p.redraw(false, false);
    drawMechanism();
  }

  function frameAt(time) {
    const t_ = state.result.t;
    const dt = (t_[t_.length - 1] - t_[0]) / Math.max(1, t_.length - 1);
    return Math.round((time - t_[0]) / (dt || 1));
  }

  function tick(now) {
    if (!state.playing) return;
    const res = state.result;
    const speed = Number($("speed").value);
    state.simTime += speed * Math.min(0.1, (now - state.lastTick) / 1000);
    state.lastTick = now;
    const tEnd = res.t[res.t.length - 1];
    if (state.simTime >= tEnd) { setFrame(res.t.length - 1); stopPlaying(); return; }
    const keep = state.simTime;
    setFrame(frameAt(keep));
    state.simTime = keep;   // keep sub-frame time so slow speeds still advance
    requestAnimationFrame(tick);
  }

  function startPlaying() {
    const res = state.result;
    if (!res) return;
    if (state.frame >= res.t.length - 1) setFrame(0);
    state.playing = true;
    state.lastTick = performance.now();
    $("play").textContent = t("anim.pause");
    requestAnimationFrame(tick);
  }

  function stopPlaying() {
    state.playing = false;
    $("play").textContent = t("anim.play");
  }

  // ---- downloads -----------------------------------------------------------------------
  // The file of the run on screen (the last scenario that ran), not of half-edited fields.
  async function download(fmtName) {
    clearErrors();
    const body = state.body;
    if (!body) return;
    try {
      const resp = await api("/api/export/" + fmtName, body);
      const blob = await resp.blob();
      const disp = resp.headers.get("Content-Disposition") || "";
      const match = /filename\*?=(?:UTF-8'')?"?([^";]+)"?/i.exec(disp);
      const name = match ? decodeURIComponent(match[1]) : body.model + "." + (fmtName === "m" ? "zip" : fmtName);
      const url = URL.createObjectURL(blob);
      const a = el("a", { href: url, download: name });
      document.body.append(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    } catch (e) { showError(e); }
  }

  // ---- wiring ----------------------------------------------------------------------------
  function wire() {
    $("lang").addEventListener("change", () => changeLanguage($("lang").value).catch(showError));
    $("model").addEventListener("change", () => chooseModel($("model").value).catch(showError));
    $("run").addEventListener("click", () => run(false));
    $("control").addEventListener("change", controlChanged);
    for (const id of ["t0", "tf"]) $(id).addEventListener("input", () => { state.spanEdited = true; });
    for (const r of document.querySelectorAll("input[name=umode]"))
      r.addEventListener("change", () => setInputMode(r.value));
    $("play").addEventListener("click", () => (state.playing ? stopPlaying() : startPlaying()));
    $("scrub").addEventListener("input", () => { stopPlaying(); setFrame(Number($("scrub").value)); });
    for (const b of document.querySelectorAll("[data-export]"))
      b.addEventListener("click", () => download(b.dataset.export));
    let resizeTimer = null;
    window.addEventListener("resize", () => {
      clearTimeout(resizeTimer);
      resizeTimer = setTimeout(() => {
        for (const p of state.plots) p.setSize({ width: panelWidth(), height: 170 });
        drawMechanism();
      }, 150);
    });
  }

  // The page's language: the user's last choice, else the browser's, else the server's
  // (dynalab serve --lang). Every language's table is fetched before the form is built, so
  // that switching later is at once.
  async function start() {
    let saved = null;
    try { saved = localStorage.getItem("dynalab.lang"); } catch (e) { /* private mode */ }
    const info = await I18N.languages();
    const lang = I18N.choose(saved, navigator.languages || [navigator.language], info.languages,
                             info.default);
    await I18N.load(lang);
    await Promise.all(info.languages.map((l) => I18N.load(l).catch(() => null)));
    applyLanguage(lang);
    await loadModels();
  }

  wire();
  start().catch(showError);
  // For scripts and tests: the page's state, read-only by convention.
  window.dynalabLab = { state: state, run: run, setFrame: setFrame };
})();
