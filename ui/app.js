// The cycle page: runs POST /v1/cycle and draws the response with uPlot (vendored).
// Written for `Content-Security-Policy: default-src 'self'`: no inline code or styles, the DOM is
// built with createElement/textContent (server text is never parsed as HTML), and sizes are set
// through the CSSOM only.
"use strict";

(() => {
  /** Most points per plotted series; the page asks the server for `output.every` to stay below. */
  const MAX_POINTS = 20000;
  const PLOT_HEIGHT = 300;
  const KEY_STORE = "crusher-cycle.api-key";
  const LEG_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf"];

  const $ = (id) => document.getElementById(id);
  const el = (tag, attrs = {}, ...children) => {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (k === "class") node.className = v;
      else if (k.startsWith("data-")) node.setAttribute(k, v);
      else node[k] = v;
    }
    for (const c of children) node.append(c);
    return node;
  };

  let charts = [];
  let inflight = null;

  const setState = (state) => {
    document.body.dataset.state = state;
  };
  const isNum = (x) => typeof x === "number" && Number.isFinite(x);

  /** A number for people: four significant digits, exponent only when very small or large. */
  function fmt(x, digits = 4) {
    if (!isNum(x)) return "—";
    if (x === 0) return "0";
    const a = Math.abs(x);
    if (a >= 1e-3 && a < 1e7) return x.toLocaleString("en-US", { maximumSignificantDigits: digits });
    return x.toExponential(digits - 1);
  }

  // ---- HTTP ---------------------------------------------------------------------------------

  class Problem extends Error {
    constructor(problem) {
      super(problem.detail || problem.title || "request failed");
      this.problem = problem;
    }
  }

  async function api(path, options = {}) {
    const headers = new Headers(options.headers || {});
    const key = $("api-key").value.trim();
    if (key) headers.set("Authorization", `Bearer ${key}`);
    let response;
    try {
      response = await fetch(path, { ...options, headers });
    } catch (e) {
      if (e.name === "AbortError") throw e;
      throw new Problem({ title: "The server could not be reached", detail: String(e.message || e) });
    }
    if (response.ok) return response.json();
    let problem = {};
    try {
      problem = await response.json();
    } catch (_) {
      problem = {};
    }
    if (typeof problem !== "object" || problem === null) problem = {};
    problem.status = problem.status || response.status;
    problem.title = problem.title || response.statusText || `HTTP ${response.status}`;
    if (response.status === 401) {
      problem.hint = key
        ? "The server refused this API key. Check it in the API key field above and run again."
        : "This server requires an API key: enter it in the API key field above (it is sent as Authorization: Bearer …) and run again.";
    }
    throw new Problem(problem);
  }

  // ---- status, problems, warnings -------------------------------------------------------------

  function status(text) {
    $("status").textContent = text;
  }

  function showProblem(problem) {
    const box = $("problem");
    box.replaceChildren();
    const head = problem.status ? `${problem.status} · ${problem.title || "Problem"}` : problem.title || "Problem";
    box.append(el("div", { class: "title" }, head));
    const dl = el("dl");
    const row = (name, value, key) => {
      if (value === undefined || value === null || value === "") return;
      dl.append(el("dt", {}, name), el("dd", { "data-problem": key }, String(value)));
    };
    row("Detail", problem.detail, "detail");
    row("Field", problem.field, "field");
    row("Reason", problem.reason, "reason");
    row("Type", problem.type, "type");
    if (dl.childElementCount) box.append(dl);
    if (problem.hint) box.append(el("p", { "data-problem": "hint" }, problem.hint));
    box.hidden = false;
    // Results of an earlier request would read as this one's: clear them.
    destroyCharts();
    $("cards").replaceChildren();
    $("warnings").hidden = true;
    $("zones").replaceChildren(el("p", { class: "empty" }, "No zones: the request was not analysed."));
    status("The request was not analysed.");
    setState("error");
  }

  function showWarnings(response) {
    const list = $("warnings");
    list.replaceChildren();
    const seen = new Set();
    const sources = [
      response.warnings,
      response.summary && response.summary.warnings,
      response.size_reduction && response.size_reduction.warnings,
      response.chamber && response.chamber.warnings,
    ];
    for (const w of sources.flat()) {
      if (!w || typeof w !== "object") continue;
      const key = `${w.code}|${w.message}|${w.leg}`;
      if (seen.has(key)) continue;
      seen.add(key);
      const where = [];
      if (isNum(w.leg)) where.push(`leg ${w.leg}`);
      if (isNum(w.first_time)) {
        where.push(isNum(w.last_time) && w.last_time !== w.first_time
          ? `t = ${fmt(w.first_time)} – ${fmt(w.last_time)} s` : `t = ${fmt(w.first_time)} s`);
      }
      if (isNum(w.count) && w.count > 0) where.push(`${w.count} samples`);
      list.append(el("li", {}, el("span", { class: "code" }, w.code || "warning"), w.message || "",
        where.length ? ` (${where.join(", ")})` : ""));
    }
    list.hidden = list.childElementCount === 0;
  }

  // ---- cards ----------------------------------------------------------------------------------

  function cards(r, run) {
    const s = r.summary || {};
    const e = r.energy || {};
    const sr = r.size_reduction || {};
    const ch = r.chamber || {};
    const list = [];
    const add = (key, label, value, unit, note, cls) => {
      if (typeof value === "boolean") {
        list.push({ key, label, text: value ? "yes" : "no", raw: String(value), unit: "", note, cls: cls || (value ? "good" : "bad") });
      } else if (isNum(value)) {
        list.push({ key, label, text: fmt(value), raw: String(value), unit, note, cls });
      }
    };
    add("feasible", "Feasible", s.feasible, "",
      typeof s.force_within_rating === "boolean" ? `forces within rating: ${s.force_within_rating ? "yes" : "no"}` : "strokes and conditioning");
    add("force-peak", "Peak actuator force |F|", isNum(s.force_peak_abs) ? s.force_peak_abs / 1000 : undefined, "kN",
      isNum(s.force_peak_leg) ? `leg ${s.force_peak_leg} at t = ${fmt(s.force_peak_time)} s` : "");
    add("cond-max", "Worst cond(J_x)", s.jacobian_condition_max, "–", isNum(s.jacobian_condition_max_time) ? `at t = ${fmt(s.jacobian_condition_max_time)} s` : "");
    if (Array.isArray(s.stroke_margin) && s.stroke_margin.length) {
      const m = Math.min(...s.stroke_margin);
      add("stroke-margin", "Smallest stroke margin", m * 1000, "mm", `leg ${s.stroke_margin.indexOf(m) + 1}`, m > 0 ? undefined : "bad");
    }
    if (Array.isArray(s.stroke_used) && s.stroke_used.length) {
      const u = Math.max(...s.stroke_used);
      add("stroke-used", "Largest stroke used", u * 100, "%", `leg ${s.stroke_used.indexOf(u) + 1}`);
    }
    add("e0", "E0, no-load energy per cycle", e.no_load_per_cycle, "J", "actuators, Σ (P⁺ − η P⁻)");
    if (!isNum(e.no_load_per_cycle)) add("e0-interval", "E0 over the analysed interval", e.no_load, "J", "trajectory not periodic");
    add("e1", "E1, crushing energy per cycle", e.crushing, "J", ch.zones ? "chamber pressure integral" : "size-reduction zones");
    const loadedBasis = e.total_basis === "loaded_actuators";
    add("e-total", loadedBasis ? "E, actuator energy under load per cycle" : "E = E1 + E0 per cycle", e.total, "J", loadedBasis ? "loaded forces, Σ (P⁺ − η P⁻)" : "");
    if (loadedBasis) add("e1-e0", "E1 + E0 per cycle", e.crushing_plus_no_load, "J", "the seed's decomposition (eq. 53)");
    add("crushing-power", "Crushing power E1/T", e.crushing_power, "W", "");
    add("total-power", "Total power E/T", e.total_power, "W", "");
    add("power-peak", "Peak actuator power Σ P_i", s.power_peak, "W", isNum(s.power_peak_time) ? `at t = ${fmt(s.power_peak_time)} s` : "");
    add("f80", "F80 (feed)", isNum(sr.f80) ? sr.f80 * 1000 : undefined, "mm", "80 % of the feed passes");
    add("p80", "P80 (product)", isNum(sr.p80) ? sr.p80 * 1000 : undefined, "mm", "80 % of the product passes");
    add("reduction-ratio", "Reduction ratio F80/P80", sr.reduction_ratio, "–", "");
    add("specific-energy", "Specific energy", isNum(e.specific_energy) ? e.specific_energy : sr.specific_energy, "kWh/t", "crushing power / throughput");
    if (ch.capacity) {
      add("capacity", "Capacity", ch.capacity.throughput_t_per_h, "t/h", isNum(ch.capacity.mass_flow) ? `${fmt(ch.capacity.mass_flow)} kg/s` : "");
    }
    add("css", "Closed side setting", isNum(ch.css) ? ch.css * 1000 : undefined, "mm", isNum(ch.oss) ? `open side ${fmt(ch.oss * 1000)} mm` : "");
    add("samples", "Samples analysed", run.samples, "", run.every > 1 ? `plotted 1 in ${run.every} (${run.points.toLocaleString("en-US")} points)` : "all plotted");

    const box = $("cards");
    box.replaceChildren(...list.map((c) => el("div", { class: `card ${c.cls || ""}`, "data-card": c.key, "data-value": c.raw },
      el("div", { class: "label" }, c.label),
      el("div", { class: "value" }, c.text, c.unit && c.unit !== "–" ? el("span", { class: "unit" }, c.unit) : ""),
      c.note ? el("div", { class: "note" }, c.note) : "")));
  }

  // ---- figures --------------------------------------------------------------------------------

  function destroyCharts() {
    for (const c of charts) c.u.destroy();
    charts = [];
    for (const fig of document.querySelectorAll("[data-figure]")) {
      fig.querySelector(".plot").replaceChildren();
      fig.removeAttribute("data-points");
    }
  }

  function figure(name, x, series, axes) {
    const fig = document.querySelector(`[data-figure="${name}"]`);
    const plot = fig.querySelector(".plot");
    const drawn = series.filter((s) => Array.isArray(s.data) && s.data.length === x.length && x.length > 1);
    if (!drawn.length) {
      plot.replaceChildren(el("p", { class: "empty" }, "Not in this response."));
      return;
    }
    // Tick labels with as many decimals as the tick spacing needs (uPlot's default keeps three).
    const ticks = (u, splits, axisIdx, space, incr) => {
      const decimals = Math.min(12, Math.max(0, -Math.floor(Math.log10(incr) + 1e-9)));
      return splits.map((v) => (v == null ? "" : v.toLocaleString("en-US", { minimumFractionDigits: decimals, maximumFractionDigits: decimals })));
    };
    // x axis: 44 px of tick labels; y axis: 64 px (six-digit labels). uPlot's log axis labels itself.
    const axis = (label, { log = false, size }) => ({
      label,
      ...(log ? {} : { values: ticks }),
      stroke: "#3b4654",
      labelSize: 22,
      size,
      grid: { stroke: "#e6e9ee", width: 1 },
      ticks: { stroke: "#c4cad3", width: 1 },
    });
    const opts = {
      width: Math.max(plot.clientWidth, 320),
      height: PLOT_HEIGHT,
      scales: { x: axes.xLog ? { time: false, distr: 3, log: 10 } : { time: false } },
      axes: [axis(axes.x, { log: !!axes.xLog, size: 44 }), axis(axes.y, { size: 64 })],
      series: [
        { label: axes.x, value: (u, v) => fmt(v) },
        ...drawn.map((s) => ({
          label: s.label,
          stroke: s.color,
          width: s.width || 1.5,
          dash: s.dash,
          points: { show: s.points || false, size: 5 },
          value: (u, v) => fmt(v),
        })),
      ],
      cursor: { drag: { x: true, y: false } },
      legend: { live: true },
    };
    const u = new uPlot(opts, [x, ...drawn.map((s) => s.data)], plot);
    fig.setAttribute("data-points", String(x.length));
    charts.push({ u, plot });
  }

  const scaled = (data, k) => (Array.isArray(data) ? data.map((v) => v * k) : data);
  const legSeries = (legs, field, k = 1, label = (i) => `leg ${i + 1}`, dash) =>
    legs.map((leg, i) => ({ label: label(i), color: LEG_COLORS[i % LEG_COLORS.length], data: scaled(leg && leg[field], k), dash }));

  /** Picks the unit (base or kilo) that keeps the numbers of a series readable. */
  function kilo(arrays, base) {
    let peak = 0;
    for (const a of arrays) if (Array.isArray(a)) for (const v of a) peak = Math.max(peak, Math.abs(v));
    return peak >= 1e4 ? { k: 1e-3, unit: `k${base}` } : { k: 1, unit: base };
  }

  function figures(r) {
    destroyCharts();
    const t = Array.isArray(r.t) ? r.t : [];
    const legs = Array.isArray(r.legs) ? r.legs : [];
    figure("leg-lengths", t, legSeries(legs, "length"), { x: "time t (s)", y: "leg length (m)" });
    figure("leg-velocities", t, legSeries(legs, "velocity"), { x: "time t (s)", y: "leg velocity (m/s)" });
    figure("leg-accelerations", t, legSeries(legs, "acceleration"), { x: "time t (s)", y: "leg acceleration (m/s²)" });

    const loaded = legs.some((l) => l && Array.isArray(l.force_no_load));
    const f = kilo(legs.flatMap((l) => [l && l.force, l && l.force_no_load]), "N");
    figure("forces", t, [
      ...legSeries(legs, "force", f.k, (i) => (loaded ? `leg ${i + 1} loaded` : `leg ${i + 1}`)),
      ...(loaded ? legSeries(legs, "force_no_load", f.k, (i) => `leg ${i + 1} no-load`, [6, 4]) : []),
    ], { x: "time t (s)", y: `actuator force (${f.unit})` });

    const p = kilo([r.power, r.power_no_load], "W");
    figure("power", t, [
      { label: r.power_no_load ? "total, loaded" : "total", color: "#1f3b5c", data: scaled(r.power, p.k), width: 2 },
      { label: "total, no-load", color: "#f0a830", data: scaled(r.power_no_load, p.k), width: 2, dash: [6, 4] },
    ], { x: "time t (s)", y: `power (${p.unit})` });

    const sr = r.size_reduction || {};
    const sieves = Array.isArray(sr.sieves) ? sr.sieves : [];
    // uPlot wants x ascending; sieves are listed coarsest first.
    const rev = (a) => (Array.isArray(a) ? a.slice().reverse() : a);
    const pct = (a) => scaled(rev(a), 100);
    figure("size-distribution", rev(sieves).map((v) => v * 1000), [
      { label: "feed", color: "#7a8594", data: pct(sr.feed && sr.feed.passing), width: 2, dash: [6, 4], points: true },
      { label: "product", color: "#b3261e", data: pct(sr.product && sr.product.passing), width: 2, points: true },
    ], { x: "sieve aperture (mm)", y: "cumulative passing (%)", xLog: true });
  }

  function resizeCharts() {
    for (const c of charts) {
      const width = Math.max(c.plot.clientWidth, 320);
      if (Math.abs(width - c.u.width) > 1) c.u.setSize({ width, height: PLOT_HEIGHT });
    }
  }

  // ---- zones table ----------------------------------------------------------------------------

  function zonesTable(r) {
    const box = $("zones");
    const cz = (r.chamber && r.chamber.zones) || {};
    const sz = (r.size_reduction && Array.isArray(r.size_reduction.zones)) ? r.size_reduction.zones : [];
    const n = Math.max(sz.length, Array.isArray(cz.top) ? cz.top.length : 0);
    if (!n) {
      box.replaceChildren(el("p", { class: "empty" }, "This response has no crushing zones."));
      return;
    }
    const col = (head, unit, value) => ({ head, unit, value });
    const from = (arr, k = 1) => (i) => (Array.isArray(arr) && isNum(arr[i]) ? arr[i] * k : undefined);
    const columns = [
      col("top", "mm", from(cz.top, 1000)),
      col("bottom", "mm", from(cz.bottom, 1000)),
      col("fall time", "ms", from(cz.fall_time, 1000)),
      col("closed gap", "mm", from(cz.closed_gap, 1000)),
      col("open gap", "mm", from(cz.open_gap, 1000)),
      col("compression ε", "–", from(cz.epsilon)),
      col("bed height", "mm", from(cz.bed_height, 1000)),
      col("liner area", "m²", from(cz.area)),
      col("E1 per cycle", "J", (i) => (from(cz.energy)(i) ?? (sz[i] && sz[i].energy))),
      col("feed spread σ", "–", (i) => sz[i] && sz[i].feed_sigma),
      col("P80 out", "mm", (i) => (sz[i] && isNum(sz[i].p80) ? sz[i].p80 * 1000 : undefined)),
    ].filter((c) => Array.from({ length: n }, (_, i) => c.value(i)).some(isNum));
    const head = el("tr", {}, el("th", {}, "zone"), ...columns.map((c) => el("th", {}, `${c.head} (${c.unit})`)));
    const rows = Array.from({ length: n }, (_, i) =>
      el("tr", {}, el("td", {}, String(i + 1)), ...columns.map((c) => el("td", {}, fmt(c.value(i))))));
    box.replaceChildren(el("table", { class: "zones" }, el("thead", {}, head), el("tbody", {}, ...rows)));
  }

  // ---- running --------------------------------------------------------------------------------

  /** floor((end − start)/step) + 1, the server's sample count (Time in the OpenAPI document). */
  function sampleCount(request) {
    const t = request.time;
    if (!t || !isNum(t.end) || !isNum(t.step) || !(t.step > 0)) return null;
    const start = isNum(t.start) ? t.start : 0;
    const n = Math.floor((t.end - start) / t.step) + 1;
    return n > 0 ? n : null;
  }

  const frames = () => new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));

  async function run() {
    if (inflight) inflight.abort();
    const controller = new AbortController();
    inflight = controller;
    $("problem").hidden = true;
    $("warnings").hidden = true;
    let request;
    try {
      request = JSON.parse($("request").value);
    } catch (e) {
      showProblem({ title: "The request is not valid JSON", detail: e.message });
      return;
    }
    if (typeof request !== "object" || request === null || Array.isArray(request)) {
      showProblem({ title: "The request is not a JSON object", detail: "A cycle request is an object with design, trajectory and time." });
      return;
    }
    const samples = sampleCount(request);
    const own = request.output && isNum(request.output.every) ? request.output.every : 1;
    const every = Math.max(own, samples ? Math.ceil(samples / MAX_POINTS) : 1);
    // The page needs every series, so `output.fields` is dropped; the summary, energies and size
    // reduction are computed by the server from every sample whatever `every` is.
    const body = { ...request, output: { every } };
    setState("running");
    $("run").disabled = true;
    status(samples ? `Analysing ${samples.toLocaleString("en-US")} samples…` : "Analysing…");
    const started = performance.now();
    try {
      const response = await api("/v1/cycle", {
        method: "POST",
        headers: { "Content-Type": "application/json" },
        body: JSON.stringify(body),
        signal: controller.signal,
      });
      if (controller !== inflight) return;
      const points = Array.isArray(response.t) ? response.t.length : 0;
      const ms = performance.now() - started;
      cards(response, { samples: samples ?? undefined, every, points });
      showWarnings(response);
      figures(response);
      zonesTable(response);
      await frames();
      if (controller !== inflight) return;
      status(`Analysed ${samples ? samples.toLocaleString("en-US") : "?"} samples in ${fmt(ms / 1000, 3)} s` +
        (every > 1 ? `; plotted 1 sample in ${every} (${points.toLocaleString("en-US")} points per series).` : "."));
      setState("ready");
    } catch (e) {
      if (e.name === "AbortError") return;
      if (controller !== inflight) return;
      showProblem(e instanceof Problem ? e.problem : { title: "The page failed", detail: String(e && e.message || e) });
    } finally {
      if (controller === inflight) {
        $("run").disabled = false;
        inflight = null;
      }
    }
  }

  async function loadExample(name) {
    $("example").value = name;
    history.replaceState(null, "", `?example=${encodeURIComponent(name)}`);
    status(`Loading the ${name} example…`);
    try {
      const request = await api(`/v1/examples/${encodeURIComponent(name)}`);
      $("request").value = JSON.stringify(request, null, 1);
    } catch (e) {
      showProblem(e instanceof Problem ? e.problem : { title: "The example could not be loaded", detail: String(e) });
      return;
    }
    await run();
  }

  function toggleEditor(show) {
    const box = $("editor-box");
    box.hidden = show === undefined ? !box.hidden : !show;
    $("toggle-editor").textContent = box.hidden ? "Show request" : "Hide request";
    $("toggle-editor").setAttribute("aria-expanded", String(!box.hidden));
  }

  function init() {
    const key = $("api-key");
    try {
      key.value = sessionStorage.getItem(KEY_STORE) || "";
    } catch (_) { /* storage disabled: the key is simply not kept */ }
    key.addEventListener("change", () => {
      try {
        if (key.value.trim()) sessionStorage.setItem(KEY_STORE, key.value.trim());
        else sessionStorage.removeItem(KEY_STORE);
      } catch (_) { /* storage disabled */ }
    });
    $("run").addEventListener("click", run);
    $("toggle-editor").addEventListener("click", () => toggleEditor());
    $("example").addEventListener("change", (e) => {
      if (e.target.value) loadExample(e.target.value);
    });
    $("upload").addEventListener("change", async (e) => {
      const file = e.target.files && e.target.files[0];
      if (!file) return;
      $("request").value = await file.text();
      $("example").value = "";
      history.replaceState(null, "", location.pathname);
      toggleEditor(true);
      await run();
    });
    $("request").addEventListener("keydown", (e) => {
      if (e.key === "Enter" && (e.ctrlKey || e.metaKey)) run();
    });
    if (typeof ResizeObserver === "function") new ResizeObserver(resizeCharts).observe(document.querySelector(".figures"));
    fetch("/healthz").then((r) => (r.ok ? r.json() : null)).then((h) => {
      if (h && h.version) $("version").textContent = `v${h.version}`;
    }).catch(() => {});
    const example = new URLSearchParams(location.search).get("example");
    if (example) loadExample(example);
  }

  if (typeof uPlot !== "function") {
    showProblem({ title: "The plotting library did not load", detail: "/ui/vendor/uplot-1.6.32/uPlot.iife.min.js" });
  } else {
    init();
  }
})();
