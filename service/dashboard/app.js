// knitshell dashboard: runs, catalog explorer, shell page, compare. Everything is filtered on the
// server; the page asks for samples (at most SAMPLE shells) and pages of the table, never the catalog.
"use strict";

const SAMPLE = 3000;      // scatter points (WebGL)
const LINES = 2000;       // parallel-coordinate lines (a 2D canvas draws them in about 0.2 s)
const PAGE = 50;
// the axes shown when the URL names none: the metrics that vary in the catalog (a column that is the same in every
// shell is no axis), these first, at most MAX_DIMS
const PREFERRED_DIMS = ["apex_height", "min_opening_height", "footprint_diameter", "max_strut_utilization", "load_factor",
  "curvature_wale", "curvature_course", "petal_width", "pocket_intersections", "max_knit_tension"];
const MAX_DIMS = 6;
let DEFAULT_DIMS = ["apex_height", "min_opening_height", "footprint_diameter", "petal_width", "pocket_intersections"];
const STAGES = ["design", "pattern", "fabrication", "form", "structure"];
const TABLE_FIELDS = ["apex_height", "min_opening_height", "footprint_diameter", "petal_width", "pocket_intersections",
  "verdict"];
// the verdicts, drawn in this order (the best on top): 'feasible' only from the physical model's structure stage
const VERDICTS = [["infeasible", "#d62728", 0.3], ["layout only", "#9467bd", 0.35], ["form only", "#7f7f7f", 0.4],
  ["feasible", "#1f77b4", 0.5]];
const verdictOf = (cols, i) => cols.verdict?.[i] ?? (cols.feasible?.[i] ? "feasible" : "infeasible");

let fields = {metrics: {}, parameters: [], about: {}};  // the score card, from /api/v1/fields
const unitOf = (name) => fields.about[name]?.unit ?? "";
let state = {view: "explore", dims: DEFAULT_DIMS.slice(), filters: {}, x: "footprint_diameter", y: "apex_height",
  sort: "id", order: "asc", passing: false, shell: null, compare: [], section: null};
let cursor = null;
let refreshTimer = null;
window.knitshell = {ready: false, tableIds: [], lastQuery: null, renders: 0, dims: () => state.dims};

// ------------------------------------------------------------------ state in the URL
function readHash() {
  const p = new URLSearchParams(location.hash.slice(1));
  const s = {...state, filters: {}};
  if (p.get("view")) s.view = p.get("view");
  s.dimsDefault = !p.get("dims");
  s.dims = s.dimsDefault ? DEFAULT_DIMS.slice() : p.get("dims").split(",");
  for (const k of ["x", "y", "sort", "order", "section"]) if (p.get(k)) s[k] = p.get(k);
  s.passing = p.get("passing") === "1";
  s.shell = p.get("shell") ? Number(p.get("shell")) : null;
  s.compare = p.get("compare") ? p.get("compare").split(",").map(Number) : [];
  for (const [k, v] of p) if (k.startsWith("f.")) s.filters[k.slice(2)] = v.split(":").map(Number);
  if (s.shell) s.view = "shell";
  return s;
}
function writeHash() {
  const p = new URLSearchParams();
  if (state.view !== "explore" && state.view !== "shell") p.set("view", state.view);
  if (!state.dimsDefault) p.set("dims", state.dims.join(","));
  for (const k of ["x", "y", "sort", "order"]) p.set(k, state[k]);
  if (state.passing) p.set("passing", "1");
  if (state.shell) p.set("shell", state.shell);
  if (state.section) p.set("section", state.section);
  if (state.compare.length) p.set("compare", state.compare.join(","));
  for (const [k, [lo, hi]] of Object.entries(state.filters)) p.set("f." + k, `${lo}:${hi}`);
  history.replaceState(null, "", "#" + p.toString());
}

// ------------------------------------------------------------------ plotting bundles
// Two partial plotly.js bundles, loaded when first needed and while the data is fetched: gl2d
// (parcoords, scatter, scattergl) for the explorer and the runs, gl3d (scatter3d, mesh3d, scatter)
// for the shell page and compare. Each plot is always drawn by the same bundle's Plotly.
const bundles = {};
function script(src, global) {
  if (!bundles[src]) bundles[src] = new Promise((resolve, reject) => {
    const s = document.createElement("script");
    s.src = src;
    s.onload = () => { performance.mark(src); resolve(window[global]); };  // load fires right after it ran
    s.onerror = () => reject(new Error(`${src} did not load (the dashboard's npm packages: make dashboard)`));
    document.head.append(s);
  });
  return bundles[src];
}
const plotly = (name) => script(`/vendor/plotly-${name}.min.js`, "Plotly");
const echartsLib = () => script("/vendor/echarts.min.js", "echarts");

// ------------------------------------------------------------------ API
async function download(shell, options, what) {
  // exports need the API key (a header a plain link cannot send), and a GET never starts work: POST the
  // export (202 with its status while it is queued or running; 200 when it is cached), poll it showing
  // its progress, then fetch its file and save the blob
  const headers = {"X-API-Key": key()};
  const status = document.getElementById("export-status");
  const asked = await fetch(`/api/v1/shells/${shell}/exports`, {method: "POST", body: JSON.stringify(options),
    headers: {...headers, "Content-Type": "application/json"}});
  let s = await asked.json();
  if (!asked.ok) throw new Error(`${what}: ${s.detail ?? asked.status}`);
  while (s.status === "queued" || s.status === "running") {
    status.textContent = `${what}: ${s.status}, ${Math.round(100 * s.progress)} % (${s.stage || ""})`;
    await new Promise((done) => setTimeout(done, 1000));
    s = await (await fetch(`/api/v1/exports/${s.id}`, {headers})).json();
  }
  status.textContent = "";
  if (s.status !== "done") throw new Error(`${what}: ${s.status}: ${s.error}`);
  const r = await fetch(s.download, {headers});
  if (!r.ok) throw new Error(`${what}: ${r.status} ${(await r.text()).slice(0, 300)}`);
  const name = (r.headers.get("content-disposition") || "").match(/filename="([^"]+)"/)?.[1] || `shell-${what}`;
  const a = el("a", {href: URL.createObjectURL(await r.blob()), download: name});
  document.body.append(a); a.click(); a.remove(); setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
}
function key() { return document.getElementById("api-key").value || sessionStorage.getItem("knitshell-key") || ""; }
async function api(path, opts = {}) {
  const r = await fetch(path, opts);
  const body = r.headers.get("content-type")?.includes("json") ? await r.json() : await r.text();
  // errors are problem details (RFC 9457): detail is one sentence, the wrong fields are under errors
  if (!r.ok) throw new Error(typeof body === "string" ? body : body.detail ?? JSON.stringify(body));
  return body;
}
function filterParams() {
  const p = new URLSearchParams();
  for (const [k, [lo, hi]] of Object.entries(state.filters)) { p.set("min_" + k, lo); p.set("max_" + k, hi); }
  if (state.passing) p.set("verdict", "feasible,form only");
  return p;
}
const fmt = (v) => v === null || v === undefined ? "–" : typeof v === "number" ?
  (Number.isInteger(v) ? String(v) : Math.abs(v) >= 1e4 || Math.abs(v) < 1e-3 ? v.toExponential(3) : v.toPrecision(4)) : String(v);
const el = (tag, attrs = {}, ...kids) => { const e = document.createElement(tag); Object.assign(e, attrs); e.append(...kids); return e; };

// ------------------------------------------------------------------ runs
async function refreshRuns() {
  try {
    const [runs, health] = await Promise.all([api("/api/v1/runs"), api("/health")]);
    document.getElementById("health").textContent =
      `queue ${health.queue_depth}, running ${health.running}, workers ${health.workers_seen}, ` +
      `${health.jobs_finished_last_minute} done in the last minute`;
    const sb = document.querySelector("#sweeps tbody"); sb.replaceChildren();
    for (const s of runs.sweeps) sb.append(el("tr", {}, ...[s.id, s.n, s.done, s.failed, s.feasible, s.form_only, s.rate_per_s, s.eta_s]
      .map((v) => el("td", {textContent: fmt(v)}))));
    const cb = document.querySelector("#campaigns tbody"); cb.replaceChildren();
    for (const c of runs.campaigns) {
      const cancel = el("button", {textContent: "cancel", disabled: !["queued", "running"].includes(c.status)});
      cancel.onclick = (ev) => { ev.stopPropagation(); cancelCampaign(c.id); };
      // the best as asked for (a maximized metric positive, without penalties), not the searched value
      const best = c.best_objective ? `${fmt(c.best_objective.value)}${c.best_objective.penalized ? " (penalized)" : ""}` : null;
      const row = el("tr", {}, ...[c.id, c.method, c.status, `${c.evaluations}/${c.budget}`, best]
        .map((v) => el("td", {textContent: fmt(v)})), el("td", {}, cancel));
      row.title = c.best_objective?.label ?? "";
      row.onclick = () => drawCurve(c);
      cb.append(row);
    }
    document.getElementById("campaign-curve").hidden = !runs.campaigns.length;
    if (runs.campaigns.length) drawCurve(runs.campaigns[0]);
  } catch (e) { document.getElementById("health").textContent = "API unreachable: " + e.message; }
}
function drawCurve(c) {
  // the searched values are minimized: a maximized objective is drawn as asked (its sign flipped), and the
  // evaluations carrying a penalty (a broken constraint, a failed point) as crosses along the top, off the scale
  const flip = (c.best_objective?.label ?? "").includes("maximized") ? -1 : 1;
  const v = (c.history || []).map((x) => flip * x), pen = c.history_penalized || [];
  let best = null;
  const bsf = v.map((x, i) => { if (!pen[i] && (best === null || flip * x < flip * best)) best = x; return best; });
  const clean = v.map((x, i) => (pen[i] ? null : x));
  const top = Math.max(...clean.filter((x) => x !== null), 0);
  const crosses = v.map((_, i) => i).filter((i) => pen[i]);
  plotly("gl2d").then((P) => P.react("campaign-curve", [
    {y: clean, mode: "markers", marker: {size: 4, opacity: 0.5}, name: "evaluation"},
    {x: crosses, y: crosses.map(() => top), mode: "markers", marker: {symbol: "x", size: 5, color: "#b00"},
      name: "penalized"},
    {y: bsf, mode: "lines", line: {shape: "hv", width: 2}, name: "best so far"}],
    {title: {text: `campaign ${c.id} (${c.method}): ${c.best_objective?.label ?? "objective"}`, font: {size: 12}},
      margin: {t: 30, l: 50, r: 10, b: 30}, showlegend: false}, {displayModeBar: false}));
}
async function cancelCampaign(id) {
  if (!key()) { alert("Cancelling needs an API key (top right)."); return; }
  await api(`/api/v1/campaigns/${id}`, {method: "DELETE", headers: {"X-API-Key": key()}}).catch((e) => alert(e.message));
  refreshRuns();
}

// ------------------------------------------------------------------ explorer
function defaultDims() {
  // the metrics that vary in the catalog: the preferred ones first, then any other
  const varying = fields.varying;
  if (!varying) return DEFAULT_DIMS;
  const numeric = new Set(Object.entries(fields.metrics).filter(([, k]) => k === "int" || k === "float").map(([n]) => n));
  const metrics = varying.metrics.filter((m) => numeric.has(m) && !["solve_ms", "residual_rel"].includes(m));
  const picked = [...PREFERRED_DIMS.filter((m) => metrics.includes(m)), ...metrics.filter((m) => !PREFERRED_DIMS.includes(m))];
  return picked.length >= 2 ? picked.slice(0, MAX_DIMS) : DEFAULT_DIMS;
}
function renderDimPicker() {
  // the axes: a search box over every numeric metric and design parameter, grouped by the stage that computes it;
  // those the same in every shell are greyed (an axis of one value says nothing)
  const box = document.getElementById("dims"); box.replaceChildren();
  const numeric = Object.entries(fields.metrics).filter(([, k]) => k === "int" || k === "float").map(([n]) => n);
  const same = (name) => fields.varying && !fields.varying.metrics.includes(name) && !fields.varying.parameters.includes(name);
  const groups = Object.fromEntries(STAGES.map((g) => [g, []]));
  for (const name of numeric) (groups[fields.about[name]?.stage] ?? groups.form).push(name);
  groups.design = fields.parameters.slice();
  for (const stage of STAGES) {
    if (!groups[stage].length) continue;
    const set = el("fieldset", {}, el("legend", {textContent: stage === "design" ? "design parameters" : `${stage} metrics`}));
    for (const name of groups[stage]) {
      const cb = el("input", {type: "checkbox", checked: state.dims.includes(name), value: name});
      cb.onchange = () => {
        state.dims = cb.checked ? [...state.dims, name] : state.dims.filter((d) => d !== name);
        state.dimsDefault = false; delete state.filters[name]; writeHash(); renderDimCount(); refreshExplorer();
      };
      const unit = unitOf(name);
      set.append(el("label", {className: "dim" + (stage === "design" ? " param" : "") + (same(name) ? " same" : ""),
        title: (fields.about[name]?.description ?? "design parameter") + (same(name) ? " (the same in every shell)" : "")},
      cb, name + (unit ? ` (${unit})` : "")));
    }
    box.append(set);
  }
  const search = document.getElementById("dim-search");
  search.oninput = () => {
    const q = search.value.trim().toLowerCase();
    for (const label of box.querySelectorAll("label")) label.hidden = !!q && !label.textContent.toLowerCase().includes(q);
    for (const set of box.querySelectorAll("fieldset")) set.hidden = ![...set.querySelectorAll("label")].some((l) => !l.hidden);
  };
  renderDimCount();
  for (const id of ["x", "y"]) {
    const sel = document.getElementById(id); sel.replaceChildren(...numeric.map((n) => el("option", {value: n, textContent: n})));
    sel.value = state[id];
    sel.onchange = () => { state[id] = sel.value; writeHash(); refreshScatter(); };
  }
}
function renderDimCount() { document.getElementById("dims-count").textContent = state.dims.length; }
// parallel coordinates: Apache ECharts on a 2D canvas, one series per feasibility; dragging along
// an axis selects a range (ECharts' axis area select), which becomes a server-side filter
const PC = {left: 40, right: 100, top: 40, bottom: 30};
let pc = null;
let pcRestoring = false;
function onAxisSelect() {
  if (pcRestoring) return;
  const next = {};
  state.dims.forEach((d, k) => {
    const iv = pc.getModel().getComponent("parallelAxis", k)?.activeIntervals;
    if (iv && iv.length) next[d] = [Number(iv[0][0].toPrecision(6)), Number(iv[0][1].toPrecision(6))];
  });
  state.filters = next; writeHash();
  clearTimeout(refreshTimer); refreshTimer = setTimeout(refreshFiltered, 150);
}
window.knitshell.parcoordsAxis = (k) => {  // page coordinates of axis k (for tests and benchmarks)
  const r = document.getElementById("parcoords").getBoundingClientRect(), n = state.dims.length;
  return {x: r.left + window.scrollX + PC.left + (n > 1 ? k * (r.width - PC.left - PC.right) / (n - 1) : 0),
    top: r.top + window.scrollY + PC.top, bottom: r.bottom + window.scrollY - PC.bottom};
};
async function refreshParcoords() {
  const p = new URLSearchParams({fields: [...state.dims, "verdict", "feasible"].join(","), limit: LINES});
  if (state.passing) p.set("verdict", "feasible,form only");
  const s = await api("/api/v1/shells/sample?" + p);
  document.getElementById("sample-note").textContent = s.sampled ?
    `${s.total} shells: the axes show a sample of ${s.columns.id.length} (1 in ${s.step}); filters apply to all` :
    `${s.total} shells`;
  const echarts = await echartsLib();
  if (!pc) {
    pc = echarts.init(document.getElementById("parcoords"));
    pc.on("axisareaselected", onAxisSelect);
    new ResizeObserver(() => pc.resize()).observe(document.getElementById("parcoords"));
  }
  const rows = (want) => {
    const out = [];
    s.columns.id.forEach((_, i) => { if (verdictOf(s.columns, i) === want) out.push(state.dims.map((d) => s.columns[d][i] ?? "-")); });
    return out;
  };
  pc.setOption({animation: false,
    parallel: {...PC, parallelAxisDefault: {scale: true, nameLocation: "end", nameGap: 12, nameTextStyle: {fontSize: 11},
      areaSelectStyle: {width: 18}}},
    parallelAxis: state.dims.map((d, k) => ({id: "ax-" + d, dim: k, name: d + (unitOf(d) ? ` (${unitOf(d)})` : "")})),
    legend: {top: 0, right: 0, data: VERDICTS.map(([v]) => v).reverse()},
    series: VERDICTS.map(([v, color, opacity]) =>  // feasible drawn last, on top
      ({type: "parallel", name: v, data: rows(v), lineStyle: {color, width: 1, opacity}}))}, {notMerge: true});
  pcRestoring = true;  // the URL's ranges drawn back onto their axes
  for (const d of state.dims) {
    if (state.filters[d]) pc.dispatchAction({type: "axisAreaSelect", parallelAxisId: "ax-" + d, intervals: [state.filters[d]]});
  }
  pcRestoring = false;
}
// a brush fires several queries while the mouse moves: each view draws only the answer to its newest
// query (an older answer arriving late would show a filter the user has already left)
const latest = {table: 0, scatter: 0};
async function refreshScatter() {
  const seq = ++latest.scatter;
  const p = filterParams(); p.set("fields", [state.x, state.y, "verdict", "feasible"].join(",")); p.set("limit", SAMPLE);
  const q = filterParams(); q.set("objectives", `${state.x}:${document.getElementById("px-sense").value},` +
    `${state.y}:${document.getElementById("py-sense").value}`);
  const [s, front] = await Promise.all([api("/api/v1/shells/sample?" + p), api("/api/v1/shells/pareto?" + q)]);
  if (seq !== latest.scatter) return;
  const verdicts = s.columns.id.map((_, i) => verdictOf(s.columns, i));
  const pick = (col, want) => s.columns[col].filter((_, i) => verdicts[i] === want);
  const pf = front.items.slice().sort((a, b) => a[state.x] - b[state.x]);
  const Plotly = await plotly("gl2d");
  await Plotly.react("scatter", [
    ...VERDICTS.map(([v, color, opacity]) => ({type: "scattergl", mode: "markers", x: pick(state.x, v), y: pick(state.y, v),
      name: v, marker: {size: v === "feasible" ? 5 : 4, color, opacity: Math.min(1, 2 * opacity)},
      customdata: pick("id", v)})),
    {type: "scatter", mode: "lines+markers", x: pf.map((i) => i[state.x]), y: pf.map((i) => i[state.y]),
      name: "Pareto front", line: {color: "#222", shape: "hv"}, marker: {size: 7, symbol: "diamond"},
      customdata: pf.map((i) => i.id)}],
    {xaxis: {title: {text: state.x}}, yaxis: {title: {text: state.y}}, margin: {t: 20, l: 60, r: 10, b: 50},
      title: {text: s.sampled ? `sample of ${s.columns.id.length} of ${s.total}` : "", font: {size: 11}}});
  const gd = document.getElementById("scatter");
  if (!gd._knitshellBound) { gd._knitshellBound = true; gd.on("plotly_click", (e) => openShell(e.points[0].customdata)); }
}
async function refreshTable(append = false) {
  const p = filterParams();
  p.set("sort", state.sort); p.set("order", state.order); p.set("limit", PAGE); p.set("fields", TABLE_FIELDS.join(","));
  if (append && cursor) p.set("cursor", cursor);
  const query = p.toString();
  const seq = ++latest.table;
  const page = await api("/api/v1/shells?" + query);
  if (seq !== latest.table) return;
  cursor = page.next_cursor;
  document.getElementById("more").hidden = !cursor;
  const head = document.querySelector("#shells thead");
  if (!head.children.length) {
    head.append(el("tr", {}, el("th", {textContent: "cmp"}), el("th", {textContent: "form"}), ...["id", ...TABLE_FIELDS].map((f) => {
      const th = el("th", {textContent: f});
      th.onclick = () => { state.order = state.sort === f && state.order === "asc" ? "desc" : "asc"; state.sort = f;
        writeHash(); refreshTable(); };
      return th;
    })));
  }
  const body = document.querySelector("#shells tbody");
  if (!append) { body.replaceChildren(); window.knitshell.tableIds = []; }
  for (const item of page.items) {
    const cb = el("input", {type: "checkbox", checked: state.compare.includes(item.id)});
    cb.onclick = (ev) => ev.stopPropagation();
    cb.onchange = () => toggleCompare(item.id, cb.checked);
    const thumb = el("img", {src: `/api/v1/shells/${item.id}/thumbnail.svg`, alt: `shell ${item.id}`, loading: "lazy",
      width: 64, height: 48});
    const row = el("tr", {}, el("td", {}, cb), el("td", {className: "thumb"}, thumb),
      ...["id", ...TABLE_FIELDS].map((f) => el("td", {textContent: fmt(item[f])})));
    row.dataset.id = item.id;
    row.onclick = () => openShell(item.id);
    body.append(row);
    window.knitshell.tableIds.push(item.id);
  }
  const n = Object.keys(state.filters).length;
  document.getElementById("filter-note").textContent = n ? `filtered on ${Object.keys(state.filters).join(", ")}` : "";
  window.knitshell.lastQuery = query;
}
async function refreshFiltered() {
  await Promise.all([refreshTable().then(() => performance.mark("table")), refreshScatter().then(() => performance.mark("scatter"))]);
  window.knitshell.renders += 1;
}
async function refreshExplorer() {
  performance.mark("explorer-start");
  await Promise.all([refreshParcoords().then(() => performance.mark("parcoords")), refreshFiltered()]);
  performance.mark("explorer-ready");
  window.knitshell.ready = true;
}
function toggleCompare(id, on) {
  state.compare = on ? [...new Set([...state.compare, id])].slice(-4) : state.compare.filter((c) => c !== id);
  document.getElementById("compare-count").textContent = state.compare.length; writeHash();
}

// ------------------------------------------------------------------ one shell
function openShell(id) { state.shell = id; state.view = "shell"; writeHash(); show(); }
function form3dTraces(g) {
  const x = g.form.nodes;
  const line = (members) => { const xs = [], ys = [], zs = [];
    for (const m of members) { for (const n of [m.i, m.j]) { xs.push(x[n][0]); ys.push(x[n][1]); zs.push(x[n][2]); }
      xs.push(null); ys.push(null); zs.push(null); }
    return [xs, ys, zs]; };
  const forces = g.form.struts.map((m) => m.force);
  const [cx, cy, cz] = line(g.form.cables);
  const traces = [{type: "mesh3d", x: x.map((p) => p[0]), y: x.map((p) => p[1]), z: x.map((p) => p[2]),
    i: g.triangles.map((t) => t[0]), j: g.triangles.map((t) => t[1]), k: g.triangles.map((t) => t[2]),
    color: "#f3e9d2", opacity: 0.55, name: "membrane", hoverinfo: "skip"},
  {type: "scatter3d", mode: "lines", x: cx, y: cy, z: cz, line: {color: "#999", width: 1}, name: "cables", hoverinfo: "skip"}];
  const lo = Math.min(...forces), hi = Math.max(...forces);
  const util = g.form.strut_utilization;  // the structure stage: worst load case, demand / capacity
  g.form.struts.forEach((m, k) => {
    // by utilization when checked (green 0 -> red 1, dark red above), else by force (blue -> red)
    const color = util ? (util[k] > 1 ? "#7f0000" : `hsl(${120 * (1 - util[k])}, 75%, 40%)`)
      : `hsl(${240 * (hi > lo ? (forces[k] - lo) / (hi - lo) : 0.5)}, 70%, 45%)`;
    traces.push({type: "scatter3d", mode: "lines", x: [x[m.i][0], x[m.j][0]], y: [x[m.i][1], x[m.j][1]],
      z: [x[m.i][2], x[m.j][2]], line: {width: 6, color}, showlegend: false,
      hovertext: `strut ${k}: ${fmt(forces[k])} N` + (util ? `, utilization ${fmt(util[k])}` : ""), hoverinfo: "text"});
  });
  // each load case's deflected form, one legend entry each (click to show)
  const palette = ["#6a1b9a", "#00838f", "#ef6c00", "#2e7d32"];
  Object.entries(g.form.load_cases || {}).forEach(([name, nodes], c) => {
    const xs = [], ys = [], zs = [];
    for (const m of [...g.form.struts, ...g.form.cables]) {
      for (const n of [m.i, m.j]) { xs.push(nodes[n][0]); ys.push(nodes[n][1]); zs.push(nodes[n][2]); }
      xs.push(null); ys.push(null); zs.push(null);
    }
    traces.push({type: "scatter3d", mode: "lines", x: xs, y: ys, z: zs, name: `load case: ${name}`,
      line: {color: palette[c % palette.length], width: 2}, visible: "legendonly", hoverinfo: "skip"});
  });
  return traces;
}
async function renderShell() {
  const id = state.shell;
  const [shell, g, Plotly] = await Promise.all([api(`/api/v1/shells/${id}`), api(`/api/v1/shells/${id}/geometry`),
    plotly("gl3d")]);
  const m = shell.metrics || {};
  document.getElementById("shell-title").textContent =
    `Shell ${id}: ${m.verdict ?? (m.feasible ? "feasible" : "infeasible")}, apex ${fmt(m.apex_height)} m, openings ≥ ${fmt(m.min_opening_height)} m` +
    (m.membrane_resolution ? `, membrane meshed at ${fmt(m.membrane_resolution)} m (${m.membrane_nodes} nodes, apex ± ${fmt(m.apex_height_error)} m)`
      : ", membrane at level 0");
  const actions = document.getElementById("shell-actions"); actions.replaceChildren();
  for (const f of ["zip", "knitout", "stitchmap", "manifest", "assembly", "obj", "glb", "3dm", "compas", "speckle"]) {
    const link = el("a", {href: `/api/v1/shells/${id}/export?format=${f}&validate=false`, textContent: f, className: "dim",
      download: ""});
    link.onclick = (e) => {
      e.preventDefault(); download(id, {format: f, validate: "false"}, f).catch((err) => alert(err.message)); };
    actions.append(link);
  }
  const cmp = el("button", {textContent: state.compare.includes(id) ? "in compare" : "add to compare"});
  cmp.onclick = () => { toggleCompare(id, true); cmp.textContent = "in compare"; };
  actions.append(cmp);
  if (g.form) {
    await Plotly.react("form3d", form3dTraces(g), {margin: {t: 10, l: 0, r: 0, b: 0},
      showlegend: Boolean(g.form.load_cases), legend: {x: 0, y: 1},
      scene: {aspectmode: "data", xaxis: {title: {text: "x (m)"}}, yaxis: {title: {text: "y (m)"}}, zaxis: {title: {text: "z (m)"}}}});
  }
  const flat = [];
  for (const o of g.flat.outlines) flat.push({x: [...o.map((p) => p[0]), o[0][0]], y: [...o.map((p) => p[1]), o[0][1]],
    mode: "lines", line: {color: "#888"}, fill: "toself", fillcolor: "rgba(243,233,210,0.6)", hoverinfo: "skip", showlegend: false});
  g.flat.kind.forEach((kind, s) => { const a = g.flat.ends[2 * s], b = g.flat.ends[2 * s + 1];
    flat.push({x: [a[0], b[0]], y: [a[1], b[1]], mode: "lines", line: {color: kind === 0 ? "#c2185b" : "#1565c0", width: 2},
      hovertext: `strut ${s}`, hoverinfo: "text", showlegend: false}); });
  flat.push({x: g.flat.ends.map((p) => p[0]), y: g.flat.ends.map((p) => p[1]), mode: "markers", name: "pockets",
    marker: {size: 5, color: "#2e7d32"}});
  await Plotly.react("flat", flat, {margin: {t: 10, l: 40, r: 10, b: 30}, yaxis: {scaleanchor: "x"},
    title: {text: "flat pattern: course struts pink, wale blue, pockets green", font: {size: 11}}});
  const table = document.getElementById("shell-metrics"); table.replaceChildren();
  for (const [k, v] of Object.entries(m)) {
    if (k === "reasons") continue;
    table.append(el("tr", {}, el("th", {textContent: k}), el("td", {textContent: Array.isArray(v) ? v.map(fmt).join(", ") : fmt(v)}),
      el("td", {textContent: unitOf(k)})));
  }
  const reasons = document.getElementById("shell-reasons");
  reasons.replaceChildren(...(m.reasons || []).map((r) => el("li", {textContent: r})));
  const sel = document.getElementById("section");
  sel.replaceChildren(...g.sections.map((s) => el("option", {value: s, textContent: s})));
  if (g.sections.length) {
    sel.value = state.section && g.sections.includes(state.section) ? state.section : g.sections[0];
    const load = () => { state.section = sel.value; writeHash();
      document.getElementById("stitchmap").src = `/api/v1/shells/${id}/export?format=stitchmap&section=${sel.value}&validate=false`; };
    sel.onchange = load; load();
  }
}

// ------------------------------------------------------------------ compare
async function renderCompare() {
  const grid = document.getElementById("compare-grid"); grid.replaceChildren();
  if (!state.compare.length) { grid.append(el("p", {textContent: "Tick up to four shells in the table to compare them."})); return; }
  const [Plotly, ...shells] = await Promise.all([plotly("gl3d"), ...state.compare.map((id) =>
    Promise.all([api(`/api/v1/shells/${id}`), api(`/api/v1/shells/${id}/geometry`)]))]);
  shells.forEach(([shell, g], k) => {
    const plot = el("div", {className: "plot", id: `cmp-${k}`});
    const t = el("table");
    for (const f of [...TABLE_FIELDS, "curvature_wale", "curvature_course", "stable"]) t.append(el("tr", {},
      el("th", {textContent: f}), el("td", {textContent: fmt(shell.metrics?.[f])}), el("td", {textContent: unitOf(f)})));
    const link = el("a", {href: `#shell=${shell.id}`, textContent: `shell ${shell.id}`});
    grid.append(el("div", {}, el("h3", {}, link), plot, t));
    // drawn once the cell is laid out, at the cell's width, and redrawn with it (responsive)
    if (g.form) requestAnimationFrame(() => Plotly.newPlot(plot, form3dTraces(g), {autosize: true,
      width: plot.clientWidth || undefined, margin: {t: 0, l: 0, r: 0, b: 0}, showlegend: false,
      scene: {aspectmode: "data"}}, {displayModeBar: false, responsive: true}));
  });
}

// ------------------------------------------------------------------ views and start
function show() {
  for (const v of ["explore", "shell", "compare"]) document.getElementById(v).hidden = state.view !== v;
  document.getElementById("compare-count").textContent = state.compare.length;
  if (state.view === "shell") return renderShell();
  if (state.view === "compare") return renderCompare();
  return refreshExplorer();
}
async function start() {
  document.getElementById("api-key").value = sessionStorage.getItem("knitshell-key") || "";
  document.getElementById("api-key").onchange = (e) => sessionStorage.setItem("knitshell-key", e.target.value);
  state = readHash();
  plotly(state.view === "explore" ? "gl2d" : "gl3d");  // starts the downloads; the data is fetched meanwhile
  if (state.view === "explore") echartsLib();
  const picker = api("/api/v1/fields?varying=true").then((f) => {
    fields = f; DEFAULT_DIMS = defaultDims();
    if (state.dimsDefault) state.dims = DEFAULT_DIMS.slice();
    renderDimPicker();
  });
  document.getElementById("passing-only").checked = state.passing;
  document.getElementById("passing-only").onchange = (e) => { state.passing = e.target.checked; writeHash(); refreshExplorer(); };
  document.getElementById("clear-filters").onclick = () => { state.filters = {}; writeHash(); refreshExplorer(); };
  document.getElementById("more").onclick = () => refreshTable(true);
  for (const id of ["px-sense", "py-sense"]) document.getElementById(id).onchange = refreshScatter;
  document.getElementById("nav-explore").onclick = (e) => { e.preventDefault(); state.view = "explore"; state.shell = null; writeHash(); show(); };
  document.getElementById("nav-compare").onclick = (e) => { e.preventDefault(); state.view = "compare"; state.shell = null; writeHash(); show(); };
  document.getElementById("sweep-form").onsubmit = async (e) => {
    e.preventDefault();
    const f = new FormData(e.target), msg = e.target.querySelector(".form-msg");
    if (!key()) { msg.textContent = "starting a sweep needs an API key (top right)"; return; }
    try {
      const body = {preset: f.get("preset"), vary: JSON.parse(f.get("vary")), n: Number(f.get("n")), method: "sobol", seed: 1};
      const r = await api("/api/v1/sweeps", {method: "POST", headers: {"X-API-Key": key(), "content-type": "application/json"},
        body: JSON.stringify(body)});
      msg.textContent = `sweep ${r.id} queued`; refreshRuns();
    } catch (err) { msg.textContent = err.message; }
  };
  document.getElementById("campaign-form").onsubmit = async (e) => {
    e.preventDefault();
    const msg = e.target.querySelector(".form-msg");
    if (!key()) { msg.textContent = "starting a campaign needs an API key (top right)"; return; }
    try {
      const body = JSON.parse(new FormData(e.target).get("spec"));
      const r = await api("/api/v1/campaigns", {method: "POST", headers: {"X-API-Key": key(), "content-type": "application/json"},
        body: JSON.stringify(body)});
      msg.textContent = `campaign ${r.id} queued`; refreshRuns();
    } catch (err) { msg.textContent = err.message; }
  };
  window.addEventListener("hashchange", () => { const s = readHash(); if (s.shell !== state.shell || s.view !== state.view) { state = s; show(); } });
  refreshRuns(); setInterval(refreshRuns, 3000);
  await picker.catch(() => null);  // the axes first: the explorer draws the ones that vary
  await show();
}
start();
