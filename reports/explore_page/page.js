// pstopt explore: the interactive report's page (reports/interactive.py inlines it).
// Everything it shows is in the JSON payload #pstopt-data; with payload.live (pstopt explore)
// the what-if panel asks POST /api/score and /api/save of the server that served the page.
"use strict";
const P = JSON.parse(document.getElementById("pstopt-data").textContent);
const LABELS = {engine_energy_kj: "engine energy [kJ]", fuel_kg: "fuel [kg]", cost: "unit cost [-]",
  displacement_cc: "displacement [cc]", mass_kg: "unit mass [kg]"};
const RATIO_LABELS = {gear_ratio_1: "i_I", gear_ratio_2: "i_II", axle_ratio: "i_axle",
  engine_speed_rpm: "n_E [rpm]", planetary_ratio: "i_o", planetary_ratio_2: "i_o 2",
  split_ratio_1: "i1", split_ratio_2: "i2"};
const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
  "#7f7f7f", "#bcbd22", "#17becf"];
for (const o of P.study.objectives) LABELS[o.column] = o.label;
const state = {selected: null, pinned: null, whatif: null, cycle: P.study.cycles[0][0]};
const $ = (id) => document.getElementById(id);
const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
const fmt = (v, d = 4) => (v === null || v === undefined || Number.isNaN(v)) ? "-" :
  (typeof v === "number" ? Number(v.toPrecision(d)).toString() : esc(v));

function category(set, col, k) { const c = set.categories[col]; return c.labels[c.codes[k]]; }
function axisColumns() {
  const cols = P.study.objectives.map((o) => o.column);
  for (const c of ["engine_energy_kj", "fuel_kg", "cost", "displacement_cc", "mass_kg"])
    if (!cols.includes(c) && P.points.values[c]) cols.push(c);
  return cols;
}

// --- filters ---------------------------------------------------------------------------------
function checkboxes(id, labels, name) {
  const box = $(id);
  for (const lab of labels) {
    const l = document.createElement("label");
    l.innerHTML = `<input type="checkbox" checked data-filter="${name}" value="${esc(lab)}"> ${esc(lab)}`;
    box.appendChild(l);
  }
  box.addEventListener("change", drawFront);
}
function allowed(name) {
  return new Set([...document.querySelectorAll(`input[data-filter="${name}"]`)]
    .filter((e) => e.checked).map((e) => e.value));
}
function passes(set, k, f) {
  return f.family.has(category(set, "family", k)) && f.architecture.has(category(set, "architecture", k))
    && f.unit.has(category(set, "unit1", k)) && f.unit.has(category(set, "unit2", k));
}
function filters() { return {family: allowed("family"), architecture: allowed("architecture"), unit: allowed("unit")}; }

// --- the front -------------------------------------------------------------------------------
function hoverText(set, k) {
  const v = set.values;
  let t = `${category(set, "architecture", k)} ${category(set, "unit1", k)} / ${category(set, "unit2", k)}`;
  for (const r of Object.keys(RATIO_LABELS)) if (v[r] && v[r][k] !== null) t += `<br>${RATIO_LABELS[r]} ${fmt(v[r][k])}`;
  for (const o of P.study.objectives) t += `<br>${o.label}: ${fmt(v[o.column][k], 6)}`;
  return t;
}
function cloudTraces(x, y, f) {
  const by = $("colour").value, groups = new Map();
  const pts = P.points, n = pts.n, xs = pts.values[x], ys = pts.values[y];
  for (let k = 0; k < n; k++) {
    if (!passes(pts, k, f) || xs[k] === null || ys[k] === null) continue;
    const g = category(pts, by, k);
    if (!groups.has(g)) groups.set(g, {x: [], y: [], idx: []});
    const e = groups.get(g); e.x.push(xs[k]); e.y.push(ys[k]); e.idx.push(k);
  }
  const labels = pts.categories[by].labels;
  return [...groups.entries()].map(([g, e]) => ({
    type: "scattergl", mode: "markers", name: `${g} (${e.x.length})`, x: e.x, y: e.y,
    customdata: e.idx, meta: {kind: "cloud", group: g},
    marker: {size: 4, opacity: 0.45, color: PALETTE[labels.indexOf(g) % PALETTE.length]},
    hoverinfo: "text", text: e.idx.length <= 20000 ? e.idx.map((k) => hoverText(pts, k)) : undefined,
    hovertemplate: e.idx.length > 20000 ? `${g}<br>%{x:.5g}, %{y:.5g}<extra></extra>` : undefined,
  }));
}
function frontTraces(x, y, f) {
  const F = P.front, keep = [];
  for (let k = 0; k < F.n; k++) if (passes(F, k, f)) keep.push(k);
  keep.sort((a, b) => F.values[x][a] - F.values[x][b]);
  const out = [{type: "scatter", mode: "lines+markers", name: `Pareto front (${keep.length})`,
    x: keep.map((k) => F.values[x][k]), y: keep.map((k) => F.values[y][k]), customdata: keep,
    meta: {kind: "front"}, line: {shape: "hv", color: "#000", width: 1.2},
    marker: {size: 9, color: "#000"}, text: keep.map((k) => hoverText(F, k)), hoverinfo: "text"}];
  if (F.knee !== null && keep.includes(F.knee)) out.push({type: "scatter", mode: "markers",
    name: "knee point", x: [F.values[x][F.knee]], y: [F.values[y][F.knee]], customdata: [F.knee],
    meta: {kind: "knee"}, marker: {size: 20, symbol: "diamond-open", color: "#d00", line: {width: 3}},
    hovertext: [`knee point (${P.front.knee_rule})`], hoverinfo: "text"});
  return out;
}
function baselineTraces(x, y) {
  const out = [], shapes = [];
  for (const b of P.baselines) {
    const bx = b.values[x], by = b.values[y];
    if (bx !== undefined && by !== undefined) {
      out.push({type: "scatter", mode: "markers+text", name: b.name + (b.feasible ? "" : " (infeasible)"),
        x: [bx], y: [by], text: [b.name], textposition: "top right", meta: {kind: "baseline"},
        marker: {size: 16, symbol: "star", line: {width: 1, color: "#000"}}, hoverinfo: "name+x+y"});
    } else if (by !== undefined || bx !== undefined) {   // e.g. a converter machine: no unit cost
      const vertical = bx !== undefined;
      shapes.push({type: "line", xref: vertical ? "x" : "paper", yref: vertical ? "paper" : "y",
        x0: vertical ? bx : 0, x1: vertical ? bx : 1, y0: vertical ? 0 : by, y1: vertical ? 1 : by,
        line: {dash: "dash", color: "#a00", width: 1.5}, name: b.name});
      out.push({type: "scatter", mode: "lines", name: `${b.name} (${b.note || "one axis only"})`,
        x: [null], y: [null], line: {dash: "dash", color: "#a00"}, meta: {kind: "baseline-line", name: b.name}});
    }
  }
  return {traces: out, shapes};
}
function whatifTrace(x, y) {
  const w = state.whatif;
  if (!w || !w.objectives) return [];
  const vals = {...w.objectives, cost: w.cost, displacement_cc: w.displacement_cc, mass_kg: w.mass_kg, ...w.weighted};
  return [{type: "scatter", mode: "markers", name: "what-if design", x: [vals[x]], y: [vals[y]],
    meta: {kind: "whatif"}, marker: {size: 18, symbol: "x", color: "#e0a000", line: {width: 2}}}];
}
function drawFront() {
  const x = $("xaxis").value, y = $("yaxis").value, f = filters();
  const base = baselineTraces(x, y);
  const data = [...cloudTraces(x, y, f), ...frontTraces(x, y, f), ...base.traces, ...whatifTrace(x, y)];
  const layout = {xaxis: {title: {text: LABELS[x] || x}}, yaxis: {title: {text: LABELS[y] || y}},
    hovermode: "closest", shapes: base.shapes, margin: {t: 30, r: 10}, legend: {font: {size: 11}},
    title: {text: `${P.drawn}`, font: {size: 13}}, uirevision: x + y};
  return Plotly.react("front", data, layout, {responsive: true, displaylogo: false});
}

// --- the detail panel --------------------------------------------------------------------------
function table(head, rows) {
  return `<table><thead><tr>${head.map((h) => `<th>${esc(h)}</th>`).join("")}</tr></thead><tbody>`
    + rows.map((r) => `<tr>${r.map((c) => `<td>${c}</td>`).join("")}</tr>`).join("") + "</tbody></table>";
}
function lossColumns(d) { return Object.keys(d.weighted || {}).filter((c) => c.startsWith("loss_")); }
function detailHtml(d) {
  const ratios = Object.entries(d.ratios).filter(([, v]) => v !== null)
    .map(([k, v]) => [esc(RATIO_LABELS[k] || k), fmt(v, 6)]);
  let h = `<h2 id="detail-title">${esc(d.name)}: ${esc(d.architecture)} (${esc(d.family)})</h2>`
    + `<p id="detail-units">Unit 1 <b>${esc(d.unit1)}</b>, Unit 2 <b>${esc(d.unit2)}</b>; cost ${fmt(d.cost)}, `
    + `displacement ${fmt(d.displacement_cc)} cc, mass ${fmt(d.mass_kg)} kg</p>`
    + `<button id="pin">${state.pinned && state.pinned.name === d.name ? "unpin" : "pin"} this design</button>`;
  h += `<div id="detail-ratios">${table(["ratio", "value"], ratios)}</div>`;
  const teeth = Object.entries(d.teeth || {}).map(([k, v]) => `${esc(k)} ${esc(v)} (sun/planet/ring)`).join("; ");
  h += `<p>topology ${esc(d.topology || "-")}; teeth ${teeth || "-"}; binding: ${esc(d.binds || "none")}</p>`;
  if (d.norms) h += "<h3>Sizing norms (margin: share left before the norm is broken)</h3>"
    + table(["norm", "margin", ""], [...d.norms].sort((a, b) => a.margin - b.margin).map((n) =>
      [esc(n.norm), `${(100 * n.margin).toFixed(2)} %`, n.holds ? '<span class="ok">holds</span>' : '<span class="bad">broken</span>']));
  if (d.cycles) {
    const cols = ["engine_energy_kj", "fuel_kg", "efficiency", "max_dp_bar"];
    h += `<h3>Score on each cycle (control: ${esc(d.control)})</h3>`
      + table(["cycle", "weight", ...cols, "verdict"], d.cycles.map((c) => [esc(c.cycle), fmt(c.weight),
        ...cols.map((k) => `<span data-col="${k}" data-cycle="${esc(c.cycle)}" data-value="${c[k]}">${fmt(c[k], 10)}</span>`),
        c.reasons && c.reasons.length ? `<span class="bad">${esc(c.reasons.join("; "))}</span>` : "feasible"]))
      + `<p id="weighted">weighted sum: engine energy <b data-col="weighted-energy" data-value="${d.weighted.engine_energy_kj}">${fmt(d.weighted.engine_energy_kj, 10)}</b> kJ, fuel ${fmt(d.weighted.fuel_kg, 6)} kg</p>`;
    h += "<h3>Losses by component, weighted over the cycles [kJ]</h3>"
      + table(["component", "kJ"], lossColumns(d).map((c) => [esc(c.slice(5, -3).replace(/_/g, " ")), fmt(d.weighted[c], 5)]));
  } else h += `<p class="hint">${esc(d.note || "")}</p>`;
  if (d.controls) h += controlsHtml(d.controls);
  return h;
}
// Fuel under each engine-speed control (pstopt simulate --control X): a column per control.
function controlsHtml(c) {
  const controls = [...new Set(c.rows.map((r) => r.control))], cycles = [...new Set(c.rows.map((r) => r.cycle))];
  const cell = (r) => {
    if (!r) return "-";
    const v = `<span data-fuel-control="${esc(r.control)}" data-cycle="${esc(r.cycle)}" data-value="${r.fuel_kg}">${fmt(r.fuel_kg, 8)}</span>`
      + (r.mean_engine_speed_rpm !== null ? ` <small>(${fmt(r.mean_engine_speed_rpm, 4)} rpm)</small>` : "");
    return r.feasible ? v : `<span class="bad" title="${esc(r.reasons.join("; "))}">${v} infeasible</span>`;
  };
  const rows = cycles.map((cy) => [esc(cy), ...controls.map((k) => cell(c.rows.find((r) => r.cycle === cy && r.control === k)))]);
  if (cycles.length > 1) rows.push(["weighted sum", ...controls.map((k) => fmt(c.weighted[k], 8))]);
  return "<h3>Fuel under each engine-speed control [kg] (mean engine speed)</h3>"
    + table(["cycle", ...controls], rows)
    + '<p class="hint">paper: the constant engine_speed_rpm (Section 4.4); best-speed: the least-fuel speed in each interval; dp: dynamic programming with the engine\'s inertia and a speed-rate limit.</p>';
}
// The dynamic model's verdict: the study report's, one re-run here (pstopt explore), or none.
function dynamicHtml(d) {
  const v = d.dynamic;
  let h = "<h3>Dynamic verdict (the paper's Section 4 model)</h3>";
  if (!v) h += `<p id="dynamic-verdict">not re-run${P.live ? "" : " (pstopt report runs the dynamic model on the front's first designs only, and this file found no verdict of this one; pstopt explore re-runs any design)"}</p>`;
  else {
    const rows = v.cycles.map((c) => c.verdict !== undefined
      ? [esc(c.cycle), esc(c.verdict), esc(c.engine_energy_text), esc(c.quasistatic_text), esc(c.difference_text)]
      : [esc(c.cycle), c.feasible ? '<span class="ok">feasible</span>' : `<span class="bad">${c.completed ? "infeasible" : "run ended"}: ${esc(c.reasons.join("; "))}</span>`,
        `<span data-dynamic-energy="${esc(c.cycle)}" data-value="${c.engine_energy_kj}">${fmt(c.engine_energy_kj, 8)}</span>`,
        fmt(c.quasistatic_energy_kj, 8), c.difference === null ? "-" : `${(100 * c.difference).toFixed(2)} %`]);
    h += `<div id="dynamic-verdict"><p>${v.feasible ? '<span class="ok">feasible</span>' : '<span class="bad">not feasible</span>'} (control ${esc(v.control)}; ${esc(v.source)})</p>`
      + table(["cycle", "verdict", "dynamic E_CE [kJ]", "quasi-static E_CE [kJ]", "difference"], rows) + "</div>";
  }
  if (P.live) h += '<button id="dynamic-run">run the dynamic model on this design</button> <span id="dynamic-status" class="hint"></span>';
  return h;
}
async function runDynamic(d) {
  $("dynamic-status").textContent = "running the dynamic model...";
  const t0 = performance.now();
  const r = await fetch("/api/dynamic", {method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify({...changeOf(d), control: d.control})});
  const out = await r.json();
  if (!r.ok) { $("dynamic-status").textContent = out.error; return; }
  d.dynamic = out;
  if (state.selected !== d) return;
  $("dynamic-box").innerHTML = dynamicHtml(d);
  $("dynamic-run").onclick = () => runDynamic(d);
  $("dynamic-status").textContent = `ran in ${(performance.now() - t0).toFixed(0)} ms`;
}
function rowDetail(set, k, name) {   // a point without a scored detail: what the table holds
  const ratios = {};
  for (const r of Object.keys(RATIO_LABELS)) ratios[r] = set.values[r] ? set.values[r][k] : null;
  return {name, architecture: category(set, "architecture", k), family: category(set, "family", k),
    unit1: category(set, "unit1", k), unit2: category(set, "unit2", k), ratios,
    cost: set.values.cost ? set.values.cost[k] : null, displacement_cc: set.values.displacement_cc ? set.values.displacement_cc[k] : null,
    mass_kg: set.values.mass_kg ? set.values.mass_kg[k] : null, teeth: {},
    note: P.live ? "scoring..." : (set === P.front
      ? `Beyond the first ${P.detail_limit} front designs this file details (its size); \`pstopt explore RESULTS\` scores it on demand.`
      : "Scored at build time for the front's designs only; `pstopt explore RESULTS` scores any design on demand.")};
}
function changeOf(d) {
  return {name: d.name, architecture: d.architecture, unit1: d.unit1, unit2: d.unit2, ...d.ratios};
}
async function select(d) {
  state.selected = d;
  $("detail").innerHTML = detailHtml(d) + (d.cycles ? `<div id="dynamic-box">${dynamicHtml(d)}</div>` : "");
  if ($("dynamic-run")) $("dynamic-run").onclick = () => runDynamic(d);
  $("pin").onclick = () => { state.pinned = state.pinned && state.pinned.name === d.name ? null : d; select(d); };
  drawCompare(); drawTraces(); drawTractive();
  if (P.live) buildWhatif(d);
  if (P.live && !d.cycles) select(await score(changeOf(d)));
}
async function onClick(ev) {
  const p = ev.points && ev.points[0], t0 = performance.now();
  if (!p || !p.data.meta) return;
  const kind = p.data.meta.kind, k = p.customdata;
  if (kind === "front" || kind === "knee") await select(P.details[k] || rowDetail(P.front, k, `front-${k + 1}`));
  else if (kind === "cloud") {   // a front design is also in the cloud: its front detail
    const x = $("xaxis").value, y = $("yaxis").value, F = P.front;
    let f = -1;
    for (let j = 0; j < F.n && f < 0; j++)
      if (F.values[x][j] === P.points.values[x][k] && F.values[y][j] === P.points.values[y][k]) f = j;
    await select(f >= 0 ? (P.details[f] || rowDetail(F, f, `front-${f + 1}`)) : rowDetail(P.points, k, `design-${k + 1}`));
  }
  window.pstoptClickMs = performance.now() - t0;   // the page's share of a click's response
}

// --- pin and compare -------------------------------------------------------------------------
function drawCompare() {
  const a = state.pinned, b = state.selected;
  if (!a || !b || a === b) { $("compare").innerHTML = ""; return; }
  const rows = [["units", esc(`${a.unit1} / ${a.unit2}`), esc(`${b.unit1} / ${b.unit2}`), ""]];
  for (const r of Object.keys(RATIO_LABELS)) {
    const va = a.ratios[r], vb = b.ratios[r];
    if (va === null && vb === null) continue;
    rows.push([esc(RATIO_LABELS[r]), fmt(va, 6), fmt(vb, 6), va !== null && vb !== null ? fmt(vb - va, 4) : "-"]);
  }
  const cols = new Set([...(a.weighted ? lossColumns(a) : []), ...(b.weighted ? lossColumns(b) : []), "engine_energy_kj", "fuel_kg"]);
  for (const c of cols) {
    const va = a.weighted ? a.weighted[c] : null, vb = b.weighted ? b.weighted[c] : null;
    rows.push([esc(c.replace(/^loss_/, "loss ").replace(/_kj$/, " [kJ]")), fmt(va, 6), fmt(vb, 6),
      va != null && vb != null ? fmt(vb - va, 4) : "-"]);
  }
  for (const k of ["paper", "best-speed", "dp"]) {
    const va = a.controls ? a.controls.weighted[k] : null, vb = b.controls ? b.controls.weighted[k] : null;
    if (va == null && vb == null) continue;
    rows.push([esc(`fuel under ${k} [kg]`), fmt(va, 6), fmt(vb, 6), va != null && vb != null ? fmt(vb - va, 4) : "-"]);
  }
  $("compare").innerHTML = `<h2>Compare: ${esc(a.name)} (pinned) and ${esc(b.name)}</h2>`
    + table(["", a.name, b.name, "difference (second - first)"], rows);
}

// --- traces and the tractive-force diagram -----------------------------------------------------
function drawTraces() {
  const d = state.selected, tr = d && d.traces && d.traces[state.cycle];
  if (!tr) { Plotly.purge("traces"); $("traces").innerHTML = '<p class="hint">No traces for this design.</p>'; return; }
  const t = tr.time_s, rows = [["speed_kmh", "speed [km/h]"], ["dp_bar", "line pressure [bar]"],
    ["beta1", "displacements [-]"], ["engine_speed_rpm", "engine speed [rpm]"], ["engine_torque_nm", "engine torque [N m]"]];
  if (tr.unit1_speed_rpm) rows.push(["unit1_speed_rpm", "unit speeds [rpm]"]);
  const data = [], layout = {grid: {rows: rows.length, columns: 1, pattern: "independent"}, showlegend: true,
    margin: {t: 20}, height: 180 * rows.length};
  rows.forEach(([c, label], i) => {
    const ax = i === 0 ? "" : String(i + 1);
    if (c === "unit1_speed_rpm") {   // each unit's speed, its max_speed_rpm drawn as +/- lines
      const lim = d.unit_limits || {}, ends = [t[0], t[t.length - 1]];
      [1, 2].forEach((u) => {
        const color = PALETTE[u === 1 ? 9 : 8], max = lim[`unit${u}_max_speed_rpm`];
        data.push({type: "scatter", mode: "lines", x: t, y: tr[`unit${u}_speed_rpm`], name: `Unit ${u} speed (${esc(d[`unit${u}`])})`,
          meta: {kind: "unit-speed", unit: u}, line: {color}, xaxis: "x" + ax, yaxis: "y" + ax});
        if (max !== undefined) data.push({type: "scatter", mode: "lines", x: [...ends, null, ...ends], y: [max, max, null, -max, -max],
          name: `Unit ${u} max speed (+/-${fmt(max)} rpm)`, meta: {kind: "unit-limit", unit: u, limit: max},
          line: {color, dash: "dash", width: 1.5}, xaxis: "x" + ax, yaxis: "y" + ax});
      });
      layout["yaxis" + ax] = {title: {text: label, font: {size: 11}}};
      return;
    }
    data.push({type: "scatter", mode: "lines", x: t, y: tr[c], name: label, xaxis: "x" + ax, yaxis: "y" + ax});
    if (c === "beta1") data.push({type: "scatter", mode: "lines", x: t, y: tr.beta2, name: "Unit 2 displacement", xaxis: "x" + ax, yaxis: "y" + ax});
    if (c === "speed_kmh" && tr.speed_cmd_kmh) data.push({type: "scatter", mode: "lines", x: t, y: tr.speed_cmd_kmh, name: "command", line: {dash: "dot"}, xaxis: "x" + ax, yaxis: "y" + ax});
    layout["yaxis" + ax] = {title: {text: label, font: {size: 11}}};
  });
  layout["xaxis" + rows.length] = {title: {text: "time [s]"}};
  Plotly.react("traces", data, layout, {displaylogo: false});
}
function drawTractive() {
  const d = state.selected, T = d && d.tractive;
  if (!T) { Plotly.purge("tractive"); return; }
  const data = T.gears.map((g) => ({type: "scatter", mode: "lines", name: `gear ${g.gear}: pressure and engine limit`, x: g.speed_kmh, y: g.force_kn, line: {width: 3}}));
  data.push({type: "scatter", mode: "lines", name: `engine power hyperbola (${fmt(T.rated_power_kw)} kW)`, x: T.hyperbola.speed_kmh, y: T.hyperbola.force_kn, line: {dash: "dash", color: "#555"}});
  data.push({type: "scatter", mode: "markers+text", name: "Table 2 load scenarios", x: T.scenarios.map((s) => s.speed_kmh), y: T.scenarios.map((s) => s.force_kn), text: T.scenarios.map((s) => s.name), textposition: "top center", marker: {size: 12, symbol: "square", color: "#c00"}});
  for (const [c, dm] of Object.entries(T.demand)) data.push({type: "scatter", mode: "markers", name: `demand on ${c}`, x: dm.speed_kmh, y: dm.force_kn, marker: {size: 3, opacity: 0.5}});
  const top = Math.max(...T.scenarios.map((s) => s.force_kn), ...T.gears.map((g) => Math.max(...g.force_kn))) * 1.2;
  Plotly.react("tractive", data, {xaxis: {title: {text: "vehicle speed [km/h]"}}, yaxis: {title: {text: "wheel force [kN]"}, range: [0, top]}, margin: {t: 20}}, {displaylogo: false});
}
function drawParcoords() {
  const F = P.front;
  if (!F.n) return;
  const dims = [];
  for (const c of [...Object.keys(RATIO_LABELS), ...P.study.objectives.map((o) => o.column)]) {
    const v = F.values[c];
    if (!v || v.every((x) => x === null)) continue;
    dims.push({label: RATIO_LABELS[c] || LABELS[c] || c, values: v.map((x) => x === null ? NaN : x)});
  }
  const first = F.values[P.study.objectives[0].column];
  Plotly.newPlot("parcoords", [{type: "parcoords", dimensions: dims, line: {color: first, colorscale: "Viridis", showscale: true}}], {margin: {l: 60, r: 60}}, {displaylogo: false});
}

// --- the what-if panel (pstopt explore) --------------------------------------------------------
async function score(change) {
  const r = await fetch("/api/score", {method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(change)});
  const out = await r.json();
  if (!r.ok) { $("whatif-status").textContent = out.error; throw new Error(out.error); }
  return out;
}
function currentChange() {
  const d = state.selected, ch = changeOf(d);
  ch.unit1 = $("wi-unit1").value; ch.unit2 = $("wi-unit2").value; ch.name = "what-if";
  ch.control = $("wi-control").value;
  const own = (d.teeth || {}).planetary;   // the design's own tooth set while i_o is its own
  if (own && ch.planetary_ratio === d.ratios.planetary_ratio) {
    const [zs, zp, zr] = own.split("/").map(Number);
    Object.assign(ch, {topology: d.topology, sun_teeth: zs, planet_teeth: zp, ring_teeth: zr});
  }
  const t = state.teeth;
  if (t && ch.planetary_ratio === t.planetary_ratio) Object.assign(ch, {sun_teeth: t.sun_teeth, planet_teeth: t.planet_teeth, ring_teeth: t.ring_teeth});
  for (const e of document.querySelectorAll("input[data-var]")) ch[e.dataset.var] = parseFloat(e.value);
  return ch;
}
async function rescore() {
  $("whatif-status").textContent = "scoring...";
  const t0 = performance.now();
  const w = await score({...currentChange(), controls: false});   // the sliders: no control runs
  state.whatif = w;
  $("whatif-status").textContent = `scored in ${(performance.now() - t0).toFixed(0)} ms; ${w.feasible ? "feasible" : "not feasible"}`;
  $("whatif-result").innerHTML = detailHtml(w);
  const pin = $("whatif-result").querySelector("#pin"); if (pin) pin.remove();
  drawFront();
  showIntervals(w);
}
function showIntervals(d) {
  for (const [v, iv] of Object.entries(d.intervals || {})) {
    const bar = document.querySelector(`.interval[data-var="${v}"] span`);
    if (!bar) continue;
    const lo = iv.study_low, span = iv.study_high - iv.study_low || 1;
    bar.style.left = iv.low === null ? "0" : `${100 * (iv.low - lo) / span}%`;
    bar.style.width = iv.low === null ? "0" : `${100 * (iv.high - iv.low) / span}%`;
    bar.title = iv.low === null ? "no value holds every norm" : `norms hold from ${fmt(iv.low)} to ${fmt(iv.high)}`;
  }
}
function buildWhatif(d) {
  const box = $("whatif"); box.hidden = false;
  const opts = (sel) => P.study.units.map((u) => `<option ${u === sel ? "selected" : ""}>${esc(u)}</option>`).join("");
  let h = `<h2>What if</h2><label>Unit 1 <select id="wi-unit1">${opts(d.unit1)}</select></label> `
    + `<label>Unit 2 <select id="wi-unit2">${opts(d.unit2)}</select></label>`;
  for (const [v, iv] of Object.entries(d.intervals || {})) {
    const step = iv.step || "any";   // "any": the design's own value, not snapped
    h += `<div class="slider-row"><label>${esc(RATIO_LABELS[v] || v)} <output id="wi-${v}-value">${fmt(d.ratios[v], 6)}</output> (study bounds ${fmt(iv.study_low)} to ${fmt(iv.study_high)}; green: every norm holds)<input type="range" data-var="${v}" id="wi-${v}" min="${iv.study_low}" max="${iv.study_high}" step="${step}" value="${d.ratios[v]}"></label>`
      + `<div class="interval" data-var="${v}"><span></span></div></div>`;
  }
  const ctl = (c) => `<option ${c === (d.control || "paper") ? "selected" : ""}>${c}</option>`;
  h += `<div><label>engine-speed control <select id="wi-control">${["paper", "best-speed", "dp"].map(ctl).join("")}</select></label></div>`;
  if ((d.tooth_choices || []).length) h += `<div><label>tooth set (z_S/z_P/z_R: i_o) <select id="wi-teeth"><option value="">as the slider</option>`
    + d.tooth_choices.map((t, k) => `<option value="${k}">${t.sun_teeth}/${t.planet_teeth}/${t.ring_teeth}: ${fmt(t.planetary_ratio, 6)} (${esc(t.arrangement)})</option>`).join("")
    + "</select></label></div>";
  h += `<p id="whatif-status" class="hint"></p><label>save as <input id="wi-path" size="40" placeholder="path/NAME.toml"></label> <button id="wi-save">save design file</button> <span id="wi-saved"></span><div id="whatif-result"></div>`;
  box.innerHTML = h;
  showIntervals(d);
  for (const e of box.querySelectorAll("input[data-var]")) e.addEventListener("change", () => { $(`${e.id}-value`).textContent = fmt(parseFloat(e.value), 6); rescore(); });
  for (const e of box.querySelectorAll("select:not(#wi-teeth)")) e.addEventListener("change", rescore);
  if ($("wi-teeth")) $("wi-teeth").addEventListener("change", (e) => {
    const t = d.tooth_choices[e.target.value], io = $("wi-planetary_ratio");
    if (!t || !io) return;
    io.value = t.planetary_ratio; $("wi-planetary_ratio-value").textContent = fmt(t.planetary_ratio, 6);
    state.teeth = t; rescore();
  });
  $("wi-save").onclick = async () => {
    const r = await fetch("/api/save", {method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify({design: currentChange(), path: $("wi-path").value})});
    const out = await r.json();
    $("wi-saved").textContent = r.ok ? `wrote ${out.path}` : out.error;
  };
}

// --- start -------------------------------------------------------------------------------------
function start() {
  $("title").textContent = `Study ${P.study.name}` + (P.live ? " (pstopt explore)" : "");
  $("summary").textContent = `${P.study.description || ""} Drawn: ${P.drawn}, from ${P.source}; ${P.front.n} on the Pareto front. Cycles: `
    + P.study.cycles.map(([c, w]) => `${c} (weight ${w})`).join(", ") + ". All objectives minimised.";
  $("notes").innerHTML = P.notes.map((n) => `<li>${esc(n)}</li>`).join("");
  const cols = axisColumns();
  for (const [id, pick] of [["xaxis", cols[1] || cols[0]], ["yaxis", cols[0]]])
    $(id).innerHTML = cols.map((c) => `<option value="${c}" ${c === pick ? "selected" : ""}>${esc(LABELS[c] || c)}</option>`).join("");
  for (const id of ["xaxis", "yaxis", "colour"]) $(id).addEventListener("change", drawFront);
  const pts = P.points.categories, fr = P.front.categories;
  const union = (c) => [...new Set([...pts[c].labels, ...fr[c].labels])].sort();
  checkboxes("filter-family", union("family"), "family");
  checkboxes("filter-architecture", union("architecture"), "architecture");
  checkboxes("filter-unit", [...new Set([...union("unit1"), ...union("unit2")])].sort(), "unit");
  $("trace-cycle").innerHTML = P.study.cycles.map(([c]) => `<option>${esc(c)}</option>`).join("");
  $("trace-cycle").addEventListener("change", (e) => { state.cycle = e.target.value; drawTraces(); });
  const k = P.front.knee;
  $("knee-text").textContent = k === null ? "" : `Knee point (red diamond): front design ${k + 1}, ${P.front.knee_rule}.`;
  const t0 = performance.now();
  drawFront().then(() => {
    $("front").on("plotly_click", onClick);
    window.pstoptRendered = performance.now() - t0;
    drawParcoords();
    if (P.details.length) select(P.details[k !== null && P.details[k] ? k : 0]);
  });
}
// Test and measurement hooks: where a point of the front plot lies on the page.
window.pstopt = {
  payload: P, state,
  pagePosition(x, y) {
    const gd = $("front"), L = gd._fullLayout, r = gd.getBoundingClientRect();
    return {x: r.left + L._size.l + L.xaxis.l2p(x), y: r.top + L._size.t + L.yaxis.l2p(y)};
  },
  redraw: () => drawFront(),
  cloudCount() { return $("front").data.filter((t) => t.meta && t.meta.kind === "cloud").reduce((s, t) => s + t.x.length, 0); },
};
start();
