// microdex operator interface: one page over the JSON API (see /openapi.json). No build step.
"use strict";

let COLORS = []; // fingers 1, 2, 3: the report's colours, sent with every plan (view.finger_colours)
const PHASE_FILL = ["rgba(31,95,168,0.07)", "rgba(31,95,168,0.16)"];
const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const TOKEN = params.get("token") || sessionStorage.getItem("microdex_token") || "";
if (TOKEN) sessionStorage.setItem("microdex_token", TOKEN);

const state = { scene: null, sceneName: "", campaign: null, plan: null, sim: null,
  frame: 0, playing: false, campJob: null, campSource: null, run: null, runSource: null,
  cameraOn: false, stopNote: "" };
window.microdex = state; // for tests and the curious

// plotly.js (served by our server from the installed plotly package) is loaded once the
// page is usable: its 4.8 MB take seconds to compile on a cold, slow machine.
let plotlyResolve;
const plotlyReady = new Promise((resolve) => { plotlyResolve = resolve; });
function loadPlotly() {
  if (window.Plotly) { plotlyResolve(window.Plotly); return; }
  const s = document.createElement("script");
  s.src = withToken("/static/plotly.min.js");
  s.onload = () => { document.body.dataset.plotly = "1"; plotlyResolve(window.Plotly); };
  s.onerror = () => showError(new Error("plotly.min.js could not be loaded"));
  document.head.append(s);
}
async function plot(method, div, ...args) { const P = await plotlyReady; return P[method](div, ...args); }

// ---------------------------------------------------------------- API

function withToken(url) {
  if (!TOKEN) return url;
  return url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(TOKEN);
}

async function api(method, path, body) {
  // X-Microdex marks the page's own requests: a cross-site page cannot send it (the server
  // grants no CORS preflight), so state-changing requests without it are refused.
  const opts = { method, headers: { "X-Microdex": "1" } };
  if (TOKEN) opts.headers["X-Microdex-Token"] = TOKEN;
  if (body instanceof FormData) opts.body = body;
  else if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  if (!r.ok) throw new Error((data && (data.error || data.detail)) || `HTTP ${r.status}`);
  return data;
}

function showError(e) {
  const el = $("error");
  el.textContent = "error: " + (e && e.message ? e.message : String(e));
  el.hidden = false;
}
function clearError() { $("error").hidden = true; $("error").textContent = ""; }

async function guarded(fn) {
  clearError();
  try { return await fn(); } catch (e) { showError(e); return undefined; }
}

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : String(c));
  return e;
}

function fillTable(table, head, rows, rowClass) {
  table.replaceChildren();
  table.append(el("tr", {}, ...head.map((h) => el("th", {}, h))));
  rows.forEach((r, i) => {
    const tr = el("tr", rowClass ? { class: rowClass(i) } : {},
      ...r.map((c) => (c instanceof Node ? el("td", {}, c) : el("td", {}, c))));
    table.append(tr);
  });
}

const fmt = (x, d = 4) => (x === null || x === undefined ? "–" :
  typeof x === "number" ? Number(x.toPrecision(d)).toString() : String(x));

// ---------------------------------------------------------------- tabs

function showTab(name) {
  document.querySelectorAll("#tabs button").forEach((b) =>
    b.classList.toggle("active", b.dataset.tab === name));
  document.querySelectorAll(".panel").forEach((p) =>
    p.classList.toggle("active", p.id === "panel-" + name));
  state.cameraOn = name === "station";
  if (state.cameraOn) refreshCamera();
  window.dispatchEvent(new Event("resize")); // plotly relayout in shown panels
}

// ---------------------------------------------------------------- scene

const FIELDS = [
  ["object", "side", "side L"], ["object", "width", "width"], ["object", "height", "height"],
  ["object", "thickness", "thickness h"], ["object", "material", "material"],
  ["fingers", "radius", "fibre radius R_d"], ["fingers", "length", "free length H_d"],
  ["fingers", "young_modulus", "Young's modulus E"],
  ["fingers", "yield_strength", "yield strength R_e"],
  ["contact", "friction", "friction μ"], ["contact", "substrate_friction", "substrate μ_s"],
  ["contact", "substrate_adhesion", "adhesion f_ad"],
  ["contact", "finger_pull_off", "finger pull-off A_fo"],
  ["task", "grasp_force", "grasp force"], ["task", "rotation_force", "rotation force F_r"],
  ["stages", "velocity", "stage velocity"],
];

function setScene(out) {
  state.scene = out.scene;
  state.sceneName = out.name;
  state.campaign = out.campaign_toml || null;
  state.plan = null; state.sim = null;
  $("scene-badge").textContent = "scene: " + out.name;
  $("scene-name").textContent = "(" + out.name + ")";
  const form = $("params");
  form.replaceChildren();
  for (const [sec, key, label] of FIELDS) {
    const v = (out.scene[sec] || {})[key];
    if (v === undefined) continue;
    const input = el("input", { id: `f-${sec}-${key}`, "data-sec": sec, "data-key": key,
      "data-num": typeof v === "number" ? "1" : "" });
    input.value = String(v);
    form.append(el("label", {}, label, input));
  }
  const s = out.summary;
  fillTable($("scene-summary"), ["quantity", "value"], [
    ["shape", `${s.shape} ${s.material || ""}`],
    ["edges", s.edge_lengths_um.map((e) => fmt(e) + " µm").join(", ")],
    ["stiffness k = 3EI/H³", fmt(s.stiffness_N_per_m) + " N/m"],
    ["substrate pull-off (14)", fmt(s.substrate_pull_off_uN) + " µN"],
    ["task", `rotate ${fmt(s.rotation_deg)}°, translate (${s.translation_um.map((v) => fmt(v)).join(", ")}) µm`],
  ]);
  const t = out.scene.task || {};
  if (t.rotation) $("plan-rotation").value = t.rotation;
  if (t.translation) { $("plan-dx").value = t.translation[0]; $("plan-dy").value = t.translation[1]; }
  $("plan-release").checked = t.release !== false;
  $("camp-spec").value = state.campaign || DEFAULT_CAMPAIGN;
  $("scene-status").textContent = "valid";
  $("st-run").disabled = true;
  clearResults();
}

function editedScene() {
  const scene = JSON.parse(JSON.stringify(state.scene));
  document.querySelectorAll("#params input").forEach((i) => {
    const v = i.value.trim();
    scene[i.dataset.sec][i.dataset.key] =
      i.dataset.num && v !== "" && !isNaN(Number(v)) ? Number(v) : v;
  });
  scene.task = { ...(scene.task || {}), release: $("plan-release").checked };
  return scene;
}

async function loadExamples() {
  const list = await api("GET", "/api/examples");
  const sel = $("example");
  sel.replaceChildren(...list.map((x) => el("option", { value: x.name, title: x.title }, x.name)));
  const pick = list.find((x) => x.name.startsWith("paper_220")) || list[0];
  if (pick) { sel.value = pick.name; setScene(await api("GET", "/api/examples/" + encodeURIComponent(pick.name))); }
}

// ---------------------------------------------------------------- design

async function runDesign() {
  const d = await api("POST", "/api/design", { scene: editedScene() });
  const st = $("design-status");
  st.textContent = d.feasible ? "all limits satisfied" : `${d.violations.length} violation(s)`;
  st.className = "outcome " + (d.feasible ? "success" : "failure");
  const scale = (u) => (u === "m" ? [1e6, " µm"] : u === "N" ? [1e6, " µN"] : u === "Pa" ? [1e-9, " GPa"]
    : [1, u ? " " + u : ""]);
  fillTable($("design-limits"), ["rule", "eq.", "value", "limit", ""],
    d.limits.map((l) => { const [k, u] = scale(l.unit);
      return [l.rule, l.equation, fmt(l.value * k) + u, fmt(l.limit * k) + u, l.ok ? "ok" : "VIOLATED"]; }),
    (i) => (d.limits[i].ok ? "ok" : "bad"));
  $("design-violations").replaceChildren(...d.violations.map((v) =>
    el("div", { class: "violation" }, el("span", { class: "eq" }, v.equation + " "), v.message)));
  $("design-cautions").replaceChildren(...(d.cautions.length ? d.cautions.map((c) =>
    el("li", {}, `${c.equation} ${c.message}`)) : [el("li", { class: "muted" }, "none")]));
  fillTable($("design-values"), ["quantity", "eq.", "value"], DESIGN_VALUES.map(([k, label, eq, unit]) =>
    [label, eq, designValue(d.report[k], unit)]));
}

// report key, label, equation, unit (the key's own: _um is µm, _uN µN, ...)
const DESIGN_VALUES = [
  ["contact_area_um2", "contact area S_contact", "(14)", "µm²"],
  ["pull_off_uN", "substrate pull-off F_ad", "(14)", "µN"],
  ["grasp_force_min_uN", "least grasping force F_grasping", "(3), (15)", "µN"],
  ["stiffness_N_per_m", "fibre stiffness k = 3EI/H_d³", "(1)", "N/m"],
  ["bending_at_grasp_um", "bending at F_grasping", "(1)", "µm"],
  ["root_stress_at_grasp_GPa", "root stress at F_grasping", "(13a)", "GPa"],
  ["finger_radius_max_um", "largest fibre radius R_d", "(17)", "µm"],
  ["finger_length_max_um", "largest fibre length H_d (as printed)", "(16)", "µm"],
  ["binding_length_constraint", "length bound by", "(16a) / (16b)", ""],
  ["rotation_max_without_regrasp_deg", "largest rotation without regrasp", "(7)", "°"],
  ["regrasp_feasible", "regrasp feasible (R_d ≤ μL)", "(8)", ""],
];
function designValue(v, unit) {
  if (typeof v === "boolean") return v ? "yes" : "no";
  return fmt(v) + (unit && typeof v === "number" ? (unit === "°" ? unit : " " + unit) : "");
}

// ---------------------------------------------------------------- plan

async function runPlan() {
  $("plan-status").textContent = "planning…";
  const body = { scene: editedScene(), rotation: $("plan-rotation").value.trim(),
    translation: [$("plan-dx").value.trim(), $("plan-dy").value.trim()] };
  let p;
  try { p = await api("POST", "/api/plan", body); } catch (e) {
    clearPlan();  // nothing of the previous plan may stay on screen
    $("plan-status").textContent = "refused: " + e.message;
    $("plan-status").className = "outcome failure";
    throw e;
  }
  state.plan = p; state.sim = null; state.frame = 0;
  COLORS = p.view.finger_colours;
  $("plan-status").className = "";
  $("plan-status").textContent = `plan ${p.id}: ${fmt(p.execution_time_s)} s, ${p.samples} samples`;
  fillTable($("plan-phases"), ["phase", "from (s)", "to (s)", "fingers"],
    p.phases.map((ph) => [ph.name, fmt(ph.t_start), fmt(ph.t_end), ph.fingers.join(", ") || "–"]));
  fillTable($("plan-checks"), ["check", "eq.", "value", "limit", ""],
    p.checks.map((c) => [c.rule, c.equation, c.display_value, (c.upper ? "≤ " : "≥ ") + c.display_limit,
      c.ok ? "ok" : c.warning ? "WARNING" : "FAILED"]),
    (i) => (p.checks[i].ok ? "ok" : p.checks[i].warning ? "warn" : "bad"));
  const warned = p.checks.filter((c) => c.warning && !c.ok);
  if (warned.length) {
    $("plan-status").className = "outcome warn";
    $("plan-status").textContent += " — WARNING: " + warned.map((c) =>
      `${c.rule} ${c.equation}: ${c.display_value} ${c.upper ? ">" : "<"} ${c.display_limit}`).join("; ");
  }
  const dl = $("plan-download");
  dl.href = withToken("/api/plans/" + p.id); dl.hidden = false;
  dl.setAttribute("download", `plan-${p.id}.json`);
  setupAnimation(p.view);
  await plotBases(p);
  $("st-run").disabled = !state.stationConnected;
  clearSim();
}

function phaseShapes(phases) {
  const shapes = [], notes = [];
  phases.forEach((ph, i) => {
    shapes.push({ type: "rect", xref: "x", yref: "paper", x0: ph.t_start, x1: ph.t_end, y0: 0,
      y1: 1, fillcolor: PHASE_FILL[i % 2], line: { width: 0 }, layer: "below" });
    notes.push({ x: (ph.t_start + ph.t_end) / 2, y: 1.0, xref: "x", yref: "paper",
      yanchor: "bottom", text: ph.name, showarrow: false, font: { size: 10 }, textangle: -30 });
  });
  return { shapes, annotations: notes };
}

async function plotBases(p) {
  const v = p.view, traces = [];
  for (let f = 0; f < 3; f++) for (let d = 0; d < 2; d++) {
    traces.push({ x: v.t, y: v.base_um.map((s) => s[f][d]), name: `finger ${f + 1} ${"xy"[d]}`,
      mode: "lines", line: { color: COLORS[f], dash: d ? "dot" : "solid" },
      yaxis: d ? "y2" : "y" });
  }
  const ph = phaseShapes(p.phases);
  await plot("react", "base-plot", traces, {
    margin: { t: 50, r: 10, b: 40, l: 60 }, shapes: ph.shapes, annotations: ph.annotations,
    xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "base x (µm)" }, domain: [0.54, 1] },
    yaxis2: { title: { text: "base y (µm)" }, domain: [0, 0.46] }, legend: { orientation: "h", y: -0.15 },
  }, { responsive: true, displaylogo: false });
}

// ---------------------------------------------------------------- animation (SVG)

const SVG = "http://www.w3.org/2000/svg";
function svg(tag, attrs) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  return e;
}

function setupAnimation(v) {
  const root = $("anim");
  root.replaceChildren();
  let xs = [], ys = [];
  v.base_um.forEach((s) => s.forEach(([x, y]) => { xs.push(x); ys.push(y); }));
  v.pose.forEach(([x, y]) => { xs.push(x); ys.push(y); });
  const r = Math.max(...v.body_um.map(([x, y]) => Math.hypot(x, y)));
  const pad = r * 0.5 + 20;
  const x0 = Math.min(...xs) - r - pad, x1 = Math.max(...xs) + r + pad;
  const y0 = Math.min(0, Math.min(...ys)) - pad, y1 = Math.max(...ys) + r + pad;
  root.setAttribute("viewBox", `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  const px = (x1 - x0) / 560;
  const g = svg("g", { transform: "scale(1,-1)" });
  g.append(svg("rect", { x: x0, y: y0, width: x1 - x0, height: v.substrate_level_um - y0,
    fill: "#c9ced6" }));
  g.append(svg("line", { x1: x0, x2: x1, y1: v.substrate_level_um, y2: v.substrate_level_um,
    stroke: "#7a828e", "stroke-width": px }));
  const parts = { supports: [], bases: [], fibres: [], tips: [] };
  for (let f = 0; f < 3; f++) {
    const sup = svg("polygon", { points: v.supports_um[f].map((p) => p.join(",")).join(" "),
      fill: COLORS[f], "fill-opacity": 0.18, stroke: COLORS[f], "stroke-width": px,
      class: "support" });
    parts.supports.push(sup); g.append(sup);
  }
  // the object with a mark fixed to it near its first vertex: the orientation is visible
  const body = svg("g", { id: "anim-body" });
  body.append(svg("polygon", { points: v.body_um.map((p) => p.join(",")).join(" "),
    fill: "#5b6270", "fill-opacity": 0.85, stroke: "#2b2f36", "stroke-width": px }));
  const [vx, vy] = v.body_um[0];
  body.append(svg("circle", { cx: 0.7 * vx, cy: 0.7 * vy, r: 0.08 * r, fill: "#ffffff",
    stroke: "#2b2f36", "stroke-width": px, class: "orient" }));
  g.append(body);
  for (let f = 0; f < 3; f++) {
    const fib = svg("line", { stroke: COLORS[f], "stroke-width": 2 * px, class: "fibre" });
    const base = svg("circle", { r: 3 * px, fill: "none", stroke: COLORS[f], "stroke-width": px,
      class: "base" });
    const tip = svg("circle", { r: Math.max(v.finger_radius_um, 3 * px), fill: COLORS[f],
      class: "tip" });
    parts.fibres.push(fib); parts.bases.push(base); parts.tips.push(tip);
    g.append(fib, base, tip);
  }
  // text and the scale bar in unflipped coordinates (y down: -y of the work frame)
  const top = svg("g", { class: "overlay" });
  const font = 13 * px;
  const labels = [0, 1, 2].map((f) => {
    const t = svg("text", { class: "finger-label", fill: COLORS[f], "font-size": font,
      "font-weight": "bold", "text-anchor": "middle", "dominant-baseline": "central" });
    t.textContent = String(f + 1);
    top.append(t);
    return t;
  });
  const bar = niceLength((x1 - x0) / 5), bx = x0 + pad / 2, by = -(y0 + 0.35 * (v.substrate_level_um - y0));
  top.append(svg("line", { x1: bx, x2: bx + bar, y1: by, y2: by, stroke: "#1b1e23",
    "stroke-width": 3 * px, class: "scale-bar" }));
  const sl = svg("text", { x: bx + bar / 2, y: by - 4 * px, "font-size": font, "text-anchor": "middle",
    fill: "#1b1e23", class: "scale-label" });
  sl.textContent = `${bar} µm`;
  top.append(sl);
  root.append(g, top);
  state.anim = { v, body, labels, label_offset: Math.max(v.finger_radius_um, 3 * px) + font, ...parts };
  const slider = $("plan-slider");
  slider.max = String(v.t.length - 1); slider.value = "0"; slider.disabled = false;
  $("play-btn").disabled = false;
  drawFrame(0);
}

// a round length near `x`: 1, 2 or 5 times a power of ten
function niceLength(x) {
  const e = 10 ** Math.floor(Math.log10(x)), m = x / e;
  return (m >= 5 ? 5 : m >= 2 ? 2 : 1) * e;
}

function drawFrame(i) {
  const a = state.anim; if (!a) return;
  const v = a.v; i = Math.max(0, Math.min(v.t.length - 1, i)); state.frame = i;
  const [x, y, th] = v.pose[i];
  a.body.setAttribute("transform", `translate(${x},${y}) rotate(${th})`);
  for (let f = 0; f < 3; f++) {
    const [bx, by] = v.base_um[i][f], [tx, ty] = v.tip_um[i][f];
    a.supports[f].setAttribute("transform", `translate(${bx},${by})`);
    a.bases[f].setAttribute("cx", bx); a.bases[f].setAttribute("cy", by);
    a.tips[f].setAttribute("cx", tx); a.tips[f].setAttribute("cy", ty);
    a.fibres[f].setAttribute("x1", bx); a.fibres[f].setAttribute("y1", by);
    a.fibres[f].setAttribute("x2", tx); a.fibres[f].setAttribute("y2", ty);
    // each label beside its tip, away from the object's centre (y down in the overlay)
    const ux = tx - x, uy = ty - y, n = Math.hypot(ux, uy) || 1;
    a.labels[f].setAttribute("x", tx + (a.label_offset * ux) / n);
    a.labels[f].setAttribute("y", -(ty + (a.label_offset * uy) / n));
  }
  const t = v.t[i];
  const ph = state.plan.phases.find((p) => t >= p.t_start && t <= p.t_end);
  $("plan-time").textContent = `t = ${t.toFixed(3)} s ${ph ? "· " + ph.name : ""} · θ = ${th.toFixed(1)}°`;
  $("plan-slider").value = String(i);
}

function togglePlay() {
  if (!state.anim) return;
  state.playing = !state.playing;
  $("play-btn").textContent = state.playing ? "❚❚ pause" : "▶ play";
  if (!state.playing) return;
  const v = state.anim.v;
  if (state.frame >= v.t.length - 1) state.frame = 0;
  let t0 = performance.now(), s0 = v.t[state.frame];
  const step = (now) => {
    if (!state.playing) return;
    const t = s0 + (now - t0) / 1000;
    let i = state.frame;
    while (i < v.t.length - 1 && v.t[i + 1] <= t) i++;
    drawFrame(i);
    if (i >= v.t.length - 1) { state.playing = false; $("play-btn").textContent = "▶ play"; return; }
    requestAnimationFrame(step);
  };
  requestAnimationFrame(step);
}

// ---------------------------------------------------------------- simulate

async function runSimulate() {
  if (!state.plan) await runPlan();
  $("sim-outcome").textContent = "simulating…"; $("sim-outcome").className = "outcome";
  const s = await api("POST", "/api/simulate", { plan_id: state.plan.id });
  state.sim = s;
  const o = $("sim-outcome");
  o.textContent = s.success ? "success" : "failure: " + s.cause;
  o.className = "outcome " + (s.success ? "success" : "failure");
  fillTable($("sim-events"), ["t (s)", "event", "finger", "values"],
    s.events.map((e) => [e.t.toFixed(4), e.kind, e.finger || "object",
      Object.entries(e.values).map(([k, x]) => `${k}=${eventValue(k, x)}`).join(", ")]),
    (i) => (s.cause === s.events[i].kind ? "bad" : ""));  // events of the failure's kind
  $("sim-text").textContent = s.text;
  await plotForces();
}

const EVENT_UNITS = { normal: [1e6, " µN"], tangential: [1e6, " µN"], limit: [1e6, " µN"],
  pull: [1e6, " µN"], pull_off: [1e6, " µN"], force: [1e6, " µN"], bending: [1e6, " µm"],
  depth: [1e6, " µm"], abscissa: [1e6, " µm"], x: [1e6, " µm"], y: [1e6, " µm"],
  excursion: [1e6, " µm"], stress: [1e-9, " GPa"], yield: [1e-9, " GPa"],
  tilt: [180 / Math.PI, "°"], theta: [180 / Math.PI, "°"] };
function eventValue(k, x) {
  const u = EVENT_UNITS[k];
  return u && typeof x === "number" ? fmt(x * u[0]) + u[1] : fmt(x);
}

async function plotForces() {
  const s = state.sim; if (!s) return;
  const comp = $("force-comp").value;
  const val = comp === "x" ? (f) => f[0] : comp === "y" ? (f) => f[1] : (f) => Math.hypot(f[0], f[1]);
  const traces = [0, 1, 2].map((f) => ({ x: s.t, y: s.force_uN.map((r) => val(r[f])),
    name: `finger ${f + 1}`, mode: "lines", line: { color: COLORS[f] } }));
  const ph = phaseShapes(s.phases);
  await plot("react", "force-plot", traces, { margin: { t: 50, r: 10, b: 40, l: 60 },
    shapes: ph.shapes, annotations: ph.annotations, xaxis: { title: { text: "t (s)" } },
    yaxis: { title: { text: { "norm": "|f|", x: "f_x", y: "f_y" }[comp] + " (µN)" } },
    legend: { orientation: "h", y: -0.15 } }, { responsive: true, displaylogo: false });
}

function clearSim() {
  state.sim = null; $("sim-outcome").textContent = ""; $("sim-text").textContent = "";
  $("sim-events").replaceChildren();
  if (window.Plotly) Plotly.purge("force-plot");
}

function clearPlan() {
  clearSim();
  state.plan = null; state.playing = false;
  ["plan-phases", "plan-checks"].forEach((i) => $(i).replaceChildren());
  $("plan-status").textContent = ""; $("plan-status").className = "";
  $("anim").replaceChildren(); state.anim = null;
  $("plan-slider").disabled = true; $("play-btn").disabled = true; $("plan-time").textContent = "";
  $("plan-download").hidden = true;
  $("st-run").disabled = true;
  if (window.Plotly) Plotly.purge("base-plot");
}

function clearResults() {
  clearPlan();
  ["design-limits", "design-values"].forEach((i) => $(i).replaceChildren());
  $("design-violations").replaceChildren(); $("design-cautions").replaceChildren();
  $("design-status").textContent = "";
}

// ---------------------------------------------------------------- campaign

const DEFAULT_CAMPAIGN = `[campaign]
trials = 20
seed = 0

[campaign.vary]
friction = { dist = "uniform", low = 0.24, high = 0.34 }
`;

async function startCampaign() {
  // TOML (as in campaign files) goes to the server as text; a JSON object as a mapping
  const text = $("camp-spec").value;
  let table = text;
  if (text.trim().startsWith("{")) {
    try { table = JSON.parse(text); } catch (e) {
      throw new Error("[campaign] table is not valid JSON (" + e.message + ")");
    }
  }
  const body = { scene: editedScene(), campaign: table,
    workers: Number($("camp-workers").value) || 1 };
  if (state.plan) body.plan_id = state.plan.id;
  const job = await api("POST", "/api/campaigns", body);
  state.campJob = job.id;
  $("camp-cancel").disabled = false; $("camp-start").disabled = true;
  $("camp-summary").textContent = ""; $("camp-charts").replaceChildren();
  showCampaignProgress(job);
  if (state.campSource) state.campSource.close();
  const es = new EventSource(withToken(`/api/campaigns/${job.id}/stream`));
  state.campSource = es;
  es.onmessage = (ev) => showCampaignProgress(JSON.parse(ev.data));
  es.addEventListener("end", (ev) => { es.close(); finishCampaign(JSON.parse(ev.data)); });
  es.onerror = () => { es.close(); api("GET", `/api/campaigns/${job.id}`).then(finishCampaign, showError); };
}

function showCampaignProgress(j) {
  const p = j.progress;
  $("camp-bar").max = p.total; $("camp-bar").value = p.done;
  $("camp-progress").textContent = `${j.status}: ${p.done}/${p.total} trials · ` +
    `${fmt(p.trials_per_s, 3)} trials/s · ETA ${p.eta_s === null ? "–" : fmt(p.eta_s, 2) + " s"}`;
}

function finishCampaign(j) {
  if (j.status === "running") return;
  showCampaignProgress(j);
  $("camp-cancel").disabled = true; $("camp-start").disabled = false;
  if (j.status === "error") { showError(new Error(j.message)); return; }
  const r = j.result; if (!r) return;
  $("camp-summary").textContent = r.text;
  const box = $("camp-charts"); box.replaceChildren();
  r.rates.forEach((c, k) => {
    const div = el("div", { id: `camp-chart-${k}`, class: "plot camp-chart" });
    box.append(div);
    const ok = c.rate.map((x) => x !== null);
    const xs = c.x.filter((_, i) => ok[i]), ys = c.rate.filter((_, i) => ok[i]);
    const lo = c.low.filter((_, i) => ok[i]), hi = c.high.filter((_, i) => ok[i]);
    plot("newPlot", div, [{ x: xs, y: ys.map((y) => 100 * y), type: "scatter",
      mode: "markers+lines", name: "success rate",
      error_y: { type: "data", symmetric: false, array: hi.map((h, i) => 100 * (h - ys[i])),
        arrayminus: lo.map((l, i) => 100 * (ys[i] - l)) },
      text: c.trials.filter((_, i) => ok[i]).map((n) => n + " trials") }],
    { margin: { t: 30, r: 10, b: 50, l: 60 }, title: { text: `success rate vs ${c.parameter}`, font: { size: 13 } },
      xaxis: { title: { text: c.parameter + (c.unit ? ` (${c.unit})` : "") } },
      yaxis: { title: { text: "success (%), 95 % Wilson interval" }, range: [-5, 105] } },
    { responsive: true, displaylogo: false });
  });
}

async function cancelCampaign() {
  if (state.campJob) showCampaignProgress(await api("POST", `/api/campaigns/${state.campJob}/cancel`));
}

async function loadCampaignParameters() {
  try {
    const ps = await api("GET", "/api/campaigns/parameters");
    $("camp-params").textContent = "parameters: " + ps.map((p) => p.name + (p.unit ? ` (${p.unit})` : "")).join(", ");
  } catch (e) { $("camp-params").textContent = ""; }
}

// ---------------------------------------------------------------- station

function showAxes(axes) {
  fillTable($("st-axes"), ["axis", "position (µm)", "state"], axes.map((a) =>
    [a.axis, a.position_um === null ? "–" : a.position_um.toFixed(3),
      a.fault ? "fault: " + a.fault : a.moving ? "moving" : "stopped"]),
  (i) => (axes[i].fault ? "bad" : ""));
}

function showStation(st) {
  state.stationConnected = st.connected;
  $("st-estop").disabled = !st.connected;
  $("st-run").disabled = !(st.connected && state.plan) || (st.run && st.run.status === "running");
  if (!st.connected) { $("st-status").textContent = "not connected"; return; }
  showAxes(st.axes);
  const run = st.run;
  $("st-status").textContent = `${st.url}` + (st.simulated_time ? " (simulated time)" : "") + ": " +
    (run ? `run ${run.id} ${run.status}` : "idle") +
    (st.all_stopped ? " · all axes stopped" : "");
}

async function connectStation() {
  const st = await api("POST", "/api/station/connect", { url: $("st-url").value.trim() || "sim",
    simulated_time: $("st-simtime").checked });
  showStation(st);
  refreshCamera();
}

async function runOnStation() {
  if (!state.plan) throw new Error("plan first (Plan tab)");
  const body = { plan_id: state.plan.id };
  if ($("st-closed").checked) body.closed_loop = true;
  const run = await api("POST", "/api/station/runs", body);
  state.run = run.id;
  $("st-run").disabled = true;
  state.stopNote = "";
  $("st-log").replaceChildren();
  showObject(null);
  showClosedLoop(run);
  $("st-status").textContent = `run ${run.id} running`;
  if (state.runSource) state.runSource.close();
  const es = new EventSource(withToken(`/api/station/runs/${run.id}/stream`));
  state.runSource = es;
  es.onmessage = (ev) => showRun(JSON.parse(ev.data));
  es.addEventListener("end", (ev) => { es.close(); endRun(JSON.parse(ev.data)); });
  es.onerror = () => { es.close(); };
}

function showRun(r) {
  const q = r.progress.positions_um;
  if (q) showAxes(q.map((x, j) => ({ axis: `finger ${Math.floor(j / 2) + 1} ${"xy"[j % 2]}`,
    position_um: x, moving: r.status === "running", fault: null })));
  $("st-status").textContent = `run ${r.id} ${r.status} · ${(100 * r.progress.fraction).toFixed(0)} %`;
  showClosedLoop(r);
}

// the supervisor's measurements: each correction's pose error, the μ and adhesion it measured,
// the re-planned grasp force, the stop reason
function showClosedLoop(r) {
  const cl = r && r.progress && r.progress.closed_loop;
  $("st-cl").hidden = !cl;
  if (!cl) return;
  const parts = [`phase ${cl.phase || "planning"}`, `${cl.frames} frames`,
    `${cl.corrections.length} corrections`, `${cl.squeezes} squeezes`,
    `μ used ${cl.friction_mu === null ? "–" : fmt(cl.friction_mu)}`,
    `adhesion measured ${cl.adhesion_kPa === null ? "–" : fmt(cl.adhesion_kPa) + " kPa"}`];
  if (cl.grasp_force_uN !== null) parts.push(`grasp re-planned at ${fmt(cl.grasp_force_uN)} µN`);
  if (cl.stopped) parts.push(`stopped: ${cl.stopped}`);
  else if (r.status !== "running") parts.push(`ended: ${r.status}${r.message ? " · " + r.message : ""}`);
  $("st-cl-status").textContent = parts.join(" · ");
  $("st-cl-status").className = "mono" + (cl.stopped ? " outcome failure" : "");
  fillTable($("st-cl-table"), ["correction", "t (s)", "pose error x (µm)", "y (µm)", "θ (°)"],
    cl.corrections.map((c, i) => [String(i + 1), fmt(c.t), fmt(c.error_um[0]), fmt(c.error_um[1]),
      fmt(c.error_deg)]));
}

async function endRun(r) {
  const msg = r.message ? " · " + r.message : "";
  const st = await api("GET", "/api/station");
  showStation(st);
  // the run's end may be reported after the operator's stop: keep the stop's confirmation
  $("st-status").textContent = (state.stopNote ? state.stopNote + " · " : "") +
    $("st-status").textContent + ` · run ${r.status}${msg}`;
  showObject(r);
  showClosedLoop(r);
  await showLog(r.id);
}

function showObject(r) {
  const o = r && r.result && r.result.object;
  const box = $("st-object");
  const source = r && r.closed_loop ? "closed loop, judged by the simulator" : "digital twin";
  box.textContent = o ? `simulated object (${source}): ` + o.text : "";
  box.className = "outcome " + (o ? (o.success ? "success" : "failure") : "");
}

// consecutive schedule holds (a stalled host loop, see Executor._resume) make one row
function logRows(log) {
  const rows = [];
  for (const x of log) {
    const shown = (x.type === "event" && x.kind !== "late_tick") || x.type === "final" ||
      (x.type === "closed_loop" && x.kind !== "measure" && x.kind !== "lift_step");
    if (!shown) continue;
    const last = rows[rows.length - 1];
    if (x.kind === "schedule_held" && last && last.kind === "schedule_held") {
      last.holds.push(x);
    } else rows.push(x.kind === "schedule_held" ? { ...x, holds: [x] } : x);
  }
  return rows;
}

function logWhat(x) {
  if (x.type === "final") return `${x.status}${x.error ? ": " + x.error : ""}`;
  if (x.kind === "schedule_held") {
    const h = x.holds, held = h.reduce((a, r) => a + (r.held_s || 0), 0);
    const expired = h.filter((r) => r.keepalive_expired).length;
    return (h.length > 1 ? `${h.length} holds, ` : "") + `schedule held ${fmt(held, 3)} s in all ` +
      `(control loop stalled; ticks ${h[0].k}–${h[h.length - 1].resume_k})` +
      (expired ? ` · keep-alive expired ${expired}×, re-armed` : "");
  }
  if (x.reason || x.message) return x.reason || x.message;
  if (x.type === "closed_loop") {
    const what = closedLoopWhat(x);
    if (what !== null) return what;
  }
  if (x.latency_s !== undefined) return `latency ${fmt(x.latency_s)} s`;
  const skip = new Set(["type", "t", "kind", "sync"]);  // anything else: its fields
  return Object.entries(x).filter(([k]) => !skip.has(k))
    .map(([k, v]) => `${k}=${Array.isArray(v) ? v.map((y) => fmt(y)).join("/") : fmt(v)}`).join(", ");
}

function closedLoopWhat(x) {
  const um = (v) => v.map((y) => fmt(y)).join(", ");
  if (x.kind === "correct") return `pose error (${um(x.error_um)}) µm, ${fmt(x.error_deg)}°`;
  if (x.kind === "detached") return `object off the substrate (${fmt(x.rise_um)} µm): ` +
    `adhesion ${fmt(x.adhesion_kPa)} kPa`;
  if (x.kind === "tare") return `tip offsets (µm): ${x.offset_um.map((p) => `(${um(p)})`).join(" ")}`;
  if (x.kind === "squeeze") return `squeeze (µm): ${x.move_um.map((p) => `(${um(p)})`).join(" ")}`;
  if (x.kind === "friction") return (x.mu === null ? "friction not measured" :
    `friction μ ${fmt(x.mu)} ± ${fmt(x.mu_sigma)}`) + `, μ used ${fmt(x.used)}`;
  return null;  // any other record: its fields
}

async function showLog(id) {
  const log = await api("GET", `/api/station/runs/${id}/log`);
  const late = log.filter((x) => x.kind === "late_tick").length;
  const rows = logRows(log);
  const t0 = rows.length && rows[0].type !== "closed_loop" && typeof rows[0].t === "number" ? rows[0].t : 0;
  $("st-late").textContent = late ? `${late} late control ticks (not shown)` : "";
  fillTable($("st-log"), ["t (s)", "record", "what"], rows.map((x) => [
    typeof x.t === "number" ? (x.t - t0).toFixed(3) : "–",
    x.type === "final" ? "final" : x.kind, logWhat(x),
  ]), (i) => (["stop_all", "fault", "stop"].includes(rows[i].kind) ? "bad" : ""));
}

async function emergencyStop() {
  const r = await api("POST", "/api/station/estop");
  // during a run the stop answers once every axis is told to stop; the axes are read once
  // the run has ended (it owns the controller link until then)
  const axes = r.ending ? await axesAfterRun(r.run_id) : r.axes;
  showAxes(axes);
  const all = axes.every((a) => !a.moving);
  state.stopNote = (r.stopped ? "EMERGENCY STOP: " : "STOP FAILED: ") +
    (all ? "all axes stopped" : "axes still moving") + ` (${(1000 * r.latency_s).toFixed(1)} ms)` +
    (r.failures.length ? " · " + r.failures.join("; ") : "");
  $("st-status").textContent = state.stopNote;
  if (r.run_id) {
    if (state.runSource) state.runSource.close();
    await showLog(r.run_id);
    const run = await api("GET", `/api/station/runs/${r.run_id}`);
    showObject(run);
    showClosedLoop(run);
  }
  $("st-run").disabled = !state.plan;
}

async function axesAfterRun(id) {
  for (let i = 0; i < 200; i++) {
    const run = await api("GET", `/api/station/runs/${id}`);
    if (run.status !== "running") break;
    await new Promise((resolve) => { setTimeout(resolve, 50); });
  }
  return (await api("GET", "/api/station")).axes;
}

function refreshCamera() {
  if (!state.cameraOn || !state.stationConnected || state.cameraBusy) return;
  state.cameraBusy = true;
  const img = $("st-camera");
  const url = withToken("/api/station/camera.png?t=" + Date.now());
  const running = state.runSource && state.runSource.readyState !== 2;
  img.onload = img.onerror = () => { state.cameraBusy = false; setTimeout(refreshCamera, running ? 500 : 300); };
  img.src = url;
}

// ---------------------------------------------------------------- wiring

function on(id, ev, fn) { $(id).addEventListener(ev, (e) => { e.preventDefault(); guarded(fn); }); }

document.addEventListener("DOMContentLoaded", () => {
  document.querySelectorAll("#tabs button").forEach((b) =>
    b.addEventListener("click", () => showTab(b.dataset.tab)));
  on("load-example", "click", async () =>
    setScene(await api("GET", "/api/examples/" + encodeURIComponent($("example").value))));
  $("upload-file").addEventListener("change", () => guarded(async () => {
    const f = $("upload-file").files[0]; if (!f) return;
    const fd = new FormData(); fd.append("file", f);
    try { setScene(await api("POST", "/api/scenes/upload", fd)); }
    finally { $("upload-file").value = ""; }
  }));
  on("apply-params", "click", async () => {
    $("scene-status").textContent = "checking…";
    try { setScene(await api("POST", "/api/scenes/validate", { scene: editedScene() })); }
    catch (e) { $("scene-status").textContent = "invalid"; throw e; }
  });
  on("params", "submit", async () => $("apply-params").click());
  on("design-btn", "click", runDesign);
  on("plan-btn", "click", runPlan);
  on("sim-btn", "click", runSimulate);
  $("force-comp").addEventListener("change", plotForces);
  $("plan-slider").addEventListener("input", () => drawFrame(Number($("plan-slider").value)));
  on("play-btn", "click", togglePlay);
  on("camp-start", "click", startCampaign);
  on("camp-cancel", "click", cancelCampaign);
  on("st-connect", "click", connectStation);
  on("st-run", "click", runOnStation);
  on("st-estop", "click", emergencyStop);
  guarded(async () => {
    const h = await api("GET", "/api/health");
    $("server-badge").textContent = `microdex ${h.version}` + (h.token_required ? " · token" : " · local");
    await loadExamples();
    loadCampaignParameters();
    showStation(await api("GET", "/api/station"));
    document.body.dataset.ready = "1";
    loadPlotly();
  });
});
