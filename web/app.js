// regrow's page: experiments list and experiment view (curves, region viewer, runs).
// No build step: ES modules, uPlot vendored under vendor/. Polls the server every few
// seconds; charts are updated in place (setData), so refreshes neither flicker nor
// lose the user's zoom.

import uPlot from "./vendor/uplot/uPlot.esm.js";
import { rewardColor, variantColor, withAlpha } from "./lib/colors.js";
import { ago, boundsOf, compact, fitTransform, percent } from "./lib/format.js";
import { chartSvg, curvesCsv } from "./lib/export.js";
import { ema, seedLines, smoothed, uplotData } from "./lib/series.js";
import { ACTIVE, RETRYABLE, RUN_STATES } from "./lib/states.js";

const API = "/api/v1";
const POLL_MS = 3000;
const MAX_POINTS = 500;
// The headline is the evaluation with sampled actions (docs/algorithm.md, "Evaluation").
const METRICS = [
  { name: "train/success_rate", y: "success rate", title: "Training reward (success rate of training episodes)" },
  { name: "eval/success_rate", y: "success rate", title: "Evaluation success on uniform start-goal pairs (sampled actions)" },
  { name: "eval/success_rate_mean_action", y: "success rate", title: "Evaluation success, mean action",
    empty: "No data yet (runs from before this metric existed never record it)." },
  { name: "sampler/sigma", y: "sigma", title: "Sampling sigma", empty: "No region variant reports sigma yet.", auto: true },
  { name: "policy/std", y: "std", title: "Policy std (mean over action dimensions)", auto: true,
    empty: "No data yet (runs from before this metric existed never record it)." },
];

// State the browser tests read.
const regrow = (window.regrow = { charts: {}, chartData: {}, region: null, failures: null, view: null,
                                  refreshes: 0 });

const $ = (sel, root = document) => root.querySelector(sel);
const main = $("#main");

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (v !== null && v !== undefined && v !== false) e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

// ---------------------------------------------------------------- server access

let unreachableSince = null;

function banner(text, kind = "warn") {
  const b = $("#banner");
  b.textContent = text ?? "";
  b.className = text ? `banner ${kind === "error" ? "error" : ""}` : "banner hidden";
}

// A private server (REGROW_PRIVATE) answers reads 401 until the page has its session: the
// user gives the token once, the page exchanges it for the server's session cookie
// (POST /api/v1/session, the token in the body, never in a URL), and the browser sends
// that cookie with every read, the MCAP links and videos included, until the session ends.
let session = null;

function readSession() {
  session ??= (async () => {
    for (;;) {
      const t = prompt("This server is private: the token to read it (kept for this browser session):");
      if (t === null || !t.trim()) throw new Error("401: this server is private; reload to give the token");
      const r = await fetch(API + "/session", { method: "POST", headers: { "Content-Type": "application/json" },
                                               body: JSON.stringify({ token: t }) });
      if (r.ok) return;
      alert("Wrong token.");
    }
  })().finally(() => { session = null; });
  return session;
}

async function api(path, options = {}, retried = false) {
  const headers = { ...(options.headers ?? {}) };
  const token = localStorage.getItem("regrow-token");
  if (token && options.method && options.method !== "GET") headers.Authorization = `Bearer ${token}`;
  let r;
  try {
    r = await fetch(API + path, { ...options, headers });
    if (r.status === 401 && (options.method ?? "GET") === "GET" && !retried) {
      await readSession();
      return api(path, options, true);
    }
  } catch (e) {
    if (e.message?.startsWith("401")) { banner(e.message, "error"); throw Object.assign(e, { status: 401 }); }
    unreachableSince ??= Date.now();
    banner(`The server is unreachable (${e.message}). Retrying every ${POLL_MS / 1000} s; ` +
           "what is shown is the last data received.", "error");
    throw e;
  }
  if (unreachableSince !== null) { unreachableSince = null; banner(null); }
  if (!r.ok) {
    let detail = r.statusText;
    try { const body = await r.json(); detail = typeof body.detail === "string" ? body.detail : JSON.stringify(body.detail); } catch { /* not JSON */ }
    const err = new Error(`${r.status}: ${detail}`);
    err.status = r.status;
    throw err;
  }
  return r.status === 204 ? null : r.json();
}

$("#token-button").addEventListener("click", () => {
  const t = prompt("Token for writes (cancel, retry); empty to clear:",
                   localStorage.getItem("regrow-token") ?? "");
  if (t === null) return;
  if (t) localStorage.setItem("regrow-token", t); else localStorage.removeItem("regrow-token");
});

async function write(path) {
  try {
    await api(path, { method: "POST" });
  } catch (e) {
    if (e.status === 401) alert("This server needs a token for writes: set it with 'token' at the top right.");
    else alert(`Could not do that: ${e.message}`);
  }
  refresh();
}

// ---------------------------------------------------------------- experiments list

function stateBadge(state) {
  return el("span", { class: `state ${state}` }, state);
}

function progressBar(fraction) {
  return el("div", { class: "bar", title: percent(fraction) },
            el("span", { style: `width: ${(100 * fraction).toFixed(1)}%` }));
}

async function showList() {
  const page = await api("/experiments?limit=200");
  regrow.view = "list";
  if (!page.items.length) {
    main.replaceChildren(el("div", { class: "empty" },
      el("h1", {}, "No experiments yet"),
      el("p", {}, "Submit one with ", el("code", {}, "regrow submit demo"), " or over HTTP:"),
      el("pre", { class: "code" },
         `curl -X POST ${location.origin}${API}/experiments -H 'content-type: application/json' \\\n` +
         `  -d '{"name": "demo", "env": "PointRoom", "iterations": 40,\n` +
         `       "variants": [{"name": "uniform", "sampler": "uniform"},\n` +
         `                    {"name": "adaptive", "sampler": "region", "sigma": "adaptive"}]}'`),
      el("p", { class: "muted" }, "then start workers: ", el("code", {}, `regrow worker --server ${location.origin}`))));
    return;
  }
  const rows = page.items.map((e) => el("tr", { class: "clickable", onclick: () => (location.hash = `#/experiments/${e.id}`) },
    el("td", {}, el("a", { href: `#/experiments/${e.id}` }, e.name)),
    el("td", {}, e.env), el("td", {}, e.goal_mode),
    el("td", {}, ...RUN_STATES
      .filter((s) => e.counts[s]).map((s) => el("span", {}, stateBadge(s), ` ${e.counts[s]} `))),
    el("td", {}, progressBar(e.progress), el("span", { class: "muted" }, ` ${e.iterations_done} / ${e.iterations_total}`)),
    el("td", { class: "muted" }, new Date(e.created_at * 1000).toLocaleString())));
  main.replaceChildren(el("h1", {}, "Experiments"),
    el("p", {}, el("a", { href: "#/compare", id: "compare-link" }, "Compare variants across experiments →")),
    el("table", { id: "experiments" },
       el("thead", {}, el("tr", {}, ...["name", "environment", "goals", "runs", "progress", "created"].map((h) => el("th", {}, h)))),
       el("tbody", {}, rows)));
}

// ---------------------------------------------------------------- experiment view

let view = null;  // {id, detail, xKey, hidden:Set, charts:{metric: {u, variants}}, region:{...}}

function chartOptions(metric, variants, width, seeds = []) {
  const series = [{ label: view.xKey === "env_steps" ? "env steps" : "iteration" }];
  const bands = [];
  variants.forEach((v) => {
    const color = variantColor(view.detail.variants.indexOf(v));
    const show = !view.hidden.has(v);
    const base = series.length;
    series.push({ label: v, stroke: color, width: 2, spanGaps: true, show, points: { show: false } },
                { label: `${v} -std`, stroke: withAlpha(color, 0.0), spanGaps: true, show, points: { show: false } },
                { label: `${v} +std`, stroke: withAlpha(color, 0.0), spanGaps: true, show, points: { show: false } });
    bands.push({ series: [base + 2, base + 1], fill: withAlpha(color, 0.18) });
  });
  for (const s of seeds) {  // after all the variants' triples: thin, one per seed
    const color = variantColor(view.detail.variants.indexOf(s.variant));
    series.push({ label: `${s.variant} seed ${s.seed}`, stroke: withAlpha(color, 0.55), width: 1,
                  spanGaps: true, show: !view.hidden.has(s.variant), points: { show: false } });
  }
  return {
    width, height: 240, series, bands,
    legend: { show: false },
    scales: { x: { time: false }, y: metric.auto ? { auto: true } : { range: [0, 1.02] } },
    axes: [{ label: series[0].label, values: (u, ticks) => ticks.map(compact) },
           { label: metric.y, size: 56 }],
    cursor: { drag: { x: true, y: false } },
    hooks: { setCursor: [(u) => readout(metric.name, u)] },
  };
}

function readout(metricName, u) {
  const out = view?.charts[metricName]?.readout;
  const c = view?.charts[metricName];
  if (!out || !c) return;
  const i = u.cursor.idx;
  if (i === null || i === undefined) { out.textContent = ""; return; }
  const parts = [`${u.series[0].label} ${compact(u.data[0][i])}`];
  c.variants.forEach((v, k) => {
    if (view.hidden.has(v)) return;
    const mean = u.data[1 + 3 * k][i];
    if (mean === null || mean === undefined) return;
    const sd = u.data[3 + 3 * k][i] - mean;
    parts.push(`${v}: ${mean.toFixed(3)} ± ${sd.toFixed(3)} (n=${c.n[v][i]})`);
  });
  out.textContent = parts.join("   ");
}

async function loadSeeds(runs) {
  // GET /runs/{id}/metrics per run; a finished run's answer is kept, a running one's re-read
  const query = METRICS.map((m) => `metric=${encodeURIComponent(m.name)}`).join("&");
  await Promise.all(runs.map(async (r) => {
    const cached = view.seedCache.get(r.id);
    if (cached && cached.state === r.state && !ACTIVE.includes(r.state)) return;
    view.seedCache.set(r.id, { state: r.state, run: r, data: await api(`/runs/${r.id}/metrics?${query}`) });
  }));
  const seeds = {};
  for (const { run, data } of view.seedCache.values()) {
    for (const [name, values] of Object.entries(data.metrics)) {
      const byIteration = new Map();
      data.iteration.forEach((it, i) => { if (values[i] !== null) byIteration.set(it, values[i]); });
      ((seeds[name] ??= {})[run.variant] ??= []).push({ seed: run.seed, values: byIteration });
    }
  }
  for (const byVariant of Object.values(seeds)) {
    for (const list of Object.values(byVariant)) list.sort((a, b) => a.seed - b.seed);
  }
  view.seeds = seeds;
}

/** The legend, x axis, (seeds,) smoothing and zoom hint above the charts of a view. */
function chartControls({ seeds }) {
  return el("div", { class: "controls" },
    el("div", { class: "legend", id: "legend" }),
    el("label", {}, "x axis ",
       el("select", { id: "x-axis", onchange: (e) => { view.xKey = e.target.value; refresh(); } },
          el("option", { value: "iteration" }, "iteration"), el("option", { value: "env_steps" }, "env steps"))),
    seeds ? el("label", {}, el("input", { type: "checkbox", id: "per-seed",
                                          onchange: (e) => { view.perSeed = e.target.checked; refresh(); } }),
               " seeds") : "",
    el("label", {}, "smoothing ",
       el("input", { type: "range", id: "smoothing", min: 0, max: 0.99, step: 0.01, value: 0,
                     oninput: (e) => { view.smoothing = Number(e.target.value);
                                       $("#smoothing-value").textContent = view.smoothing ? view.smoothing.toFixed(2) : "off";
                                       if (view.curves) updateCharts(view.curves); } }),
       el("span", { id: "smoothing-value", class: "muted" }, "off")),
    el("span", { class: "muted" }, "drag to zoom, double-click to reset"));
}

function download(name, blob) {
  const a = el("a", { href: URL.createObjectURL(blob), download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

function exportChart(metric, kind) {
  const c = view.charts[metric.name];
  const stem = `experiment${view.id}-${metric.name.replace("/", "_")}`;
  if (kind === "csv") {
    const text = curvesCsv(view.curves?.metrics[metric.name] ?? {}, c?.variants ?? [], view.xKey);
    download(`${stem}.csv`, new Blob([text], { type: "text/csv" }));
    return;
  }
  if (!c?.u) return;
  if (kind === "png") {
    c.u.ctx.canvas.toBlob((blob) => download(`${stem}.png`, blob), "image/png");
    return;
  }
  const visible = c.variants.filter((v) => !view.hidden.has(v));
  const data = [c.u.data[0], ...visible.flatMap((v) => {
    const k = c.variants.indexOf(v);
    return [c.u.data[1 + 3 * k], c.u.data[2 + 3 * k], c.u.data[3 + 3 * k]];
  })];
  const svg = chartSvg({ title: metric.title + $(".smooth-note", c.holder).textContent,
                         xLabel: c.u.series[0].label, yLabel: metric.y, data, variants: visible,
                         colors: visible.map((v) => variantColor(view.detail.variants.indexOf(v))) });
  download(`${stem}.svg`, new Blob([svg], { type: "image/svg+xml" }));
}

function renderLegend() {
  const legend = $("#legend");
  legend.replaceChildren(...view.detail.variants.map((v, i) => el("button", {
    class: view.hidden.has(v) ? "off" : "", "data-variant": v, title: "show / hide",
    onclick: () => toggleVariant(v),
  }, el("span", { class: "swatch", style: `background: ${variantColor(i)}` }), v)));
}

function toggleVariant(v) {
  if (view.hidden.has(v)) view.hidden.delete(v); else view.hidden.add(v);
  for (const c of Object.values(view.charts)) {
    const k = c.variants.indexOf(v);
    if (k < 0) continue;
    const show = !view.hidden.has(v);
    if (!c.u) continue;
    for (let j = 0; j < 3; j++) c.u.setSeries(1 + 3 * k + j, { show });
    (c.seeds ?? []).forEach((s, j) => {
      if (s.variant === v) c.u.setSeries(1 + 3 * c.variants.length + j, { show });
    });
  }
  renderLegend();
}

function chartHolders() {
  // All holders exist before any chart is drawn, so each chart is sized to its own cell.
  const box = $("#charts");
  for (const metric of METRICS) {
    if ($(`.chart[data-metric="${metric.name}"]`, box)) continue;
    box.append(el("div", { class: "chart", "data-metric": metric.name },
                  el("div", { class: "chart-head" },
                     el("h3", {}, metric.title, el("span", { class: "smooth-note muted" })),
                     el("span", { class: "exports" },
                        ...["png", "svg", "csv"].map((kind) => el("button", {
                          class: "small", "data-export": kind, title: `download this chart as ${kind.toUpperCase()}`,
                          onclick: () => exportChart(metric, kind) }, kind.toUpperCase())))),
                  el("div", { class: "plot" }),
                  el("div", { class: "readout" })));
  }
  const observer = new ResizeObserver(() => {
    for (const c of Object.values(view?.charts ?? {})) {
      if (!c.u || !c.u.setSize) continue;
      const width = Math.max(300, c.holder.clientWidth - 16);
      if (Math.abs(width - c.u.width) > 2) c.u.setSize({ width, height: 240 });
    }
  });
  box.querySelectorAll(".chart").forEach((h) => observer.observe(h));
}

function updateCharts(curves) {
  const box = $("#charts");
  view.curves = curves;
  for (const metric of METRICS) {
    const { data: raw, variants, n } = uplotData(curves.metrics[metric.name] ?? {}, view.detail.variants, view.xKey);
    regrow.chartData[metric.name] = { data: raw, variants, n };
    const seeds = view.perSeed && view.seeds
      ? seedLines(curves.metrics[metric.name] ?? {}, variants, view.xKey, raw[0], view.seeds[metric.name] ?? {})
      : [];
    const data = [...smoothed(raw, view.smoothing), ...seeds.map((s) => ema(s.values, view.smoothing))];
    const holder = $(`.chart[data-metric="${metric.name}"]`, box);
    const readoutEl = $(".readout", holder);
    $(".smooth-note", holder).textContent = view.smoothing ? ` · smoothed (EMA ${view.smoothing.toFixed(2)})` : "";
    let c = view.charts[metric.name];
    const seedKey = seeds.map((s) => `${s.variant}/${s.seed}`).join("\n");
    const same = c && c.variants.join("\n") === variants.join("\n") && c.xKey === view.xKey &&
      c.seedKey === seedKey;
    if (!same) {
      if (c?.u) c.u.destroy();
      const plot = $(".plot", holder);
      plot.replaceChildren();
      if (!variants.length) {
        plot.append(el("p", { class: "muted" }, metric.empty ?? "No data yet."));
        view.charts[metric.name] = { holder, variants, xKey: view.xKey, u: null, n, readout: readoutEl,
                                     seeds, seedKey };
        continue;
      }
      const width = Math.max(300, holder.clientWidth - 16);
      const u = new uPlot(chartOptions(metric, variants, width, seeds), data, plot);
      view.charts[metric.name] = { holder, u, variants, xKey: view.xKey, n, readout: readoutEl,
                                   seeds, seedKey };
      regrow.charts[metric.name] = u;
      continue;
    }
    if (!c.u) continue;  // still no data for this chart: its "no data yet" stays
    // In place: keep the user's zoom if they zoomed in, else follow the data.
    const x = c.u.data[0];
    const zoomed = x.length && (c.u.scales.x.min > x[0] || c.u.scales.x.max < x[x.length - 1]);
    c.n = n;
    c.u.setData(data, !zoomed);
  }
}

// Region viewer -----------------------------------------------------------------

// A viewer's run picker: its options are ``runs`` (kept when unchanged), the chosen run
// stays chosen while it is offered; returns the chosen run's id (null: none offered).
function pickRun(select, runs, state) {
  const options = runs.map((run) => `${run.id}`);
  if (select.dataset.options !== options.join(",")) {
    select.replaceChildren(...runs.map((run) => el("option", { value: run.id }, `${run.variant} · seed ${run.seed}`)));
    select.dataset.options = options.join(",");
    if (state.runId && options.includes(String(state.runId))) select.value = state.runId;
  }
  return runs.length ? Number(select.value || runs[0].id) : null;
}

// A viewer's slider over ``iterations``: it follows the newest while it is at the end, or
// when the run changed; otherwise it stays where the user put it.
function followSlider(slider, state, iterations) {
  const atEnd = slider.dataset.count === undefined || Number(slider.value) >= Number(slider.max);
  state.iterations = iterations;
  slider.max = Math.max(0, iterations.length - 1);
  slider.dataset.count = iterations.length;
  if (atEnd || state.followRun !== state.runId) slider.value = slider.max;
  state.followRun = state.runId;
}

async function updateRegion(runs) {
  const r = view.region;
  const regionRuns = runs.filter((run) => view.regionVariants.has(run.variant) && run.iteration > 0);
  r.runId = pickRun($("#region-run"), regionRuns, r) ?? r.runId;
  if (!regionRuns.length) { drawRegion(null); $("#region-label").textContent = "No region snapshots yet."; return; }
  followSlider($("#region-slider"), r, (await api(`/runs/${r.runId}/snapshots`)).iterations);
  await showSnapshot();
}

async function showSnapshot() {
  const r = view.region;
  const slider = $("#region-slider");
  const iteration = r.iterations[Number(slider.value)];
  if (iteration === undefined) return;
  const key = `${r.runId}:${iteration}`;
  r.cache ??= new Map();
  let snap = r.cache.get(key);
  if (!snap) { snap = await api(`/runs/${r.runId}/snapshots/${iteration}`); r.cache.set(key, snap); }
  regrow.region = { runId: r.runId, iteration: snap.iteration,
                    points: { x: snap.goals[0], y: snap.goals[1], avgReward: snap.avg_reward } };
  const known = snap.avg_reward.filter((v) => v !== null);
  $("#region-label").textContent = `iteration ${snap.iteration} · ${snap.n} states · mean reward ` +
    (known.length ? (known.reduce((a, b) => a + b, 0) / known.length).toFixed(2) : "-");
  drawRegion(snap);
}

// The task's geometry (bounds, walls, circles) on a canvas, fitted to it and to the points
// (xs, ys) to be drawn; returns the transform, and a function that draws the landmarks last.
function drawScene(canvas, xs, ys) {
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height;
  ctx.clearRect(0, 0, W, H);
  const geo = view.geometry ?? { bounds: null, walls: [], circles: [], points: [] };
  let bounds = geo.bounds;
  for (const c of geo.circles) bounds = boundsOf([c.x - c.r, c.x + c.r], [c.y - c.r, c.y + c.r], bounds, 0);
  bounds = boundsOf(xs, ys, bounds, 0.04);
  const t = fitTransform(bounds, W, H);
  if (geo.bounds) {
    const [x0, x1, y0, y1] = geo.bounds;
    ctx.strokeStyle = "#333"; ctx.lineWidth = 2;
    ctx.strokeRect(t.x(x0), t.y(y1), (x1 - x0) * t.scale, (y1 - y0) * t.scale);
  }
  ctx.fillStyle = "#3a3f47";
  for (const [x0, y0, x1, y1] of geo.walls) ctx.fillRect(t.x(x0), t.y(y1), (x1 - x0) * t.scale, (y1 - y0) * t.scale);
  ctx.strokeStyle = "#9aa3ad"; ctx.setLineDash([4, 4]); ctx.lineWidth = 1;
  for (const c of geo.circles) { ctx.beginPath(); ctx.arc(t.x(c.x), t.y(c.y), c.r * t.scale, 0, 2 * Math.PI); ctx.stroke(); }
  ctx.setLineDash([]);
  const landmarks = () => {
    for (const p of geo.points) {
      ctx.fillStyle = "#111"; ctx.beginPath();
      ctx.moveTo(t.x(p.x), t.y(p.y) - 7); ctx.lineTo(t.x(p.x) + 6, t.y(p.y) + 5); ctx.lineTo(t.x(p.x) - 6, t.y(p.y) + 5);
      ctx.fill();
      // the label on a white box, so the points under it do not hide it
      ctx.font = "12px sans-serif";
      const w = ctx.measureText(p.label).width;
      ctx.fillStyle = "rgba(255,255,255,0.85)";
      ctx.fillRect(t.x(p.x) + 7, t.y(p.y) - 8, w + 4, 15);
      ctx.fillStyle = "#111";
      ctx.fillText(p.label, t.x(p.x) + 9, t.y(p.y) + 4);
    }
  };
  return { ctx, t, landmarks };
}

function drawRegion(snap) {
  const xs = snap ? snap.goals[0] : [], ys = snap ? snap.goals[1] : [];
  const { ctx, t, landmarks } = drawScene($("#region-canvas"), xs, ys);
  if (snap) {
    for (let i = 0; i < xs.length; i++) {
      ctx.beginPath();
      ctx.fillStyle = rewardColor(snap.avg_reward[i]);
      ctx.strokeStyle = "rgba(0,0,0,0.35)";
      ctx.arc(t.x(xs[i]), t.y(ys[i]), 4, 0, 2 * Math.PI);
      ctx.fill(); ctx.stroke();
    }
  }
  landmarks();
}

// Where the policy fails ------------------------------------------------------------
// Each fixed evaluation pair at its start (f_g of the start state) or at its goal, green
// where the policy reached the goal and red where it did not, over the task's geometry:
// for every run (uniform ones too), at any evaluation iteration (/runs/{id}/evaluations).

const REACHED = "#1a9850", FAILED = "#d73027";

async function updateFailures(runs) {
  const f = view.failures;
  f.runId = pickRun($("#fail-run"), runs.filter((run) => run.iteration > 0), f);
  const list = f.runId ? await api(`/runs/${f.runId}/evaluations`) : { iterations: [] };
  followSlider($("#fail-slider"), f, list.iterations);
  if (!list.iterations.length) {
    drawScene($("#fail-canvas"), [], []).landmarks();
    regrow.failures = null;
    $("#fail-label").textContent = "No per-pair evaluation yet: each run evaluates every eval.period iterations.";
    return;
  }
  await showFailures();
}

async function showFailures() {
  const f = view.failures;
  const iteration = f.iterations[Number($("#fail-slider").value)];
  if (iteration === undefined) return;
  const key = `${f.runId}:${iteration}`;
  f.cache ??= new Map();
  let ev = f.cache.get(key);
  if (!ev) { ev = await api(`/runs/${f.runId}/evaluations/${iteration}`); f.cache.set(key, ev); }
  const at = $("#fail-at").value, mean = $("#fail-action").value === "mean";
  const pos = at === "goal" ? ev.goals : ev.starts;
  const reached = mean ? ev.reached_mean_action : ev.reached;
  const { ctx, t, landmarks } = drawScene($("#fail-canvas"), pos[0], pos[1]);
  for (let i = 0; i < ev.n; i++) {
    ctx.beginPath();
    ctx.fillStyle = reached[i] ? REACHED : FAILED;
    ctx.strokeStyle = "rgba(0,0,0,0.45)";
    ctx.arc(t.x(pos[0][i]), t.y(pos[1][i]), 4.5, 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
  }
  landmarks();
  const won = reached.filter(Boolean).length;
  regrow.failures = { runId: f.runId, iteration: ev.iteration, at, action: mean ? "mean" : "sampled",
                      points: { x: pos[0], y: pos[1], reached } };
  $("#fail-label").textContent = `iteration ${ev.iteration} · ${won} of ${ev.n} pairs reached ` +
    `(${percent(won / ev.n)}), ${mean ? "mean action" : "sampled actions"} · drawn at each pair's ${at}`;
}

// Runs table ----------------------------------------------------------------------

// "adaptive R_pref 0.5: curriculum.R_pref=0.5": each variant's settings beyond the
// experiment's (its overrides, core/overrides.py), or "" when no variant has any
function variantSettings(spec) {
  const flat = (o) => Object.entries(o ?? {}).flatMap(([section, values]) =>
    values === null ? [] : typeof values !== "object" ? [`${section}=${values}`]  // learner
      : Object.entries(values).filter(([, x]) => x !== null)
        .map(([k, x]) => `${section}.${k}=${Array.isArray(x) ? `[${x.join(",")}]` : x}`)).join(", ");
  const parts = (spec?.variants ?? []).map((v) => [v.name, flat(v.overrides)]).filter(([, s]) => s);
  return parts.length ? `Variant settings beyond the experiment's: ${parts.map(([n, s]) => `${n}: ${s}`).join(" · ")}` : "";
}

function renderRuns(runs) {
  const rows = runs.map((r) => el("tr", { "data-run": r.id },
    el("td", {}, r.variant), el("td", {}, r.seed), el("td", {}, stateBadge(r.state)),
    el("td", {}, r.attempt),
    el("td", {}, progressBar(r.iterations ? r.iteration / r.iterations : 0), ` ${r.iteration} / ${r.iterations}`),
    el("td", { class: "muted" }, r.state === "running" ? ago(r.heartbeat_at) : ""),
    el("td", {}, r.error ? el("details", {}, el("summary", {}, r.error.trim().split("\n").pop().slice(0, 80)), el("pre", { class: "error" }, r.error)) : ""),
    el("td", {}, r.log_parts > 0 ? el("a", { href: `${API}/runs/${r.id}/log.mcap`, download: `run-${r.id}.mcap`, class: "mcap" }, "MCAP") : ""),
    el("td", {},
       ACTIVE.includes(r.state) ? el("button", { class: "small", onclick: () => write(`/runs/${r.id}/cancel`) }, "cancel") : "",
       RETRYABLE.includes(r.state) ? el("button", { class: "small", onclick: () => write(`/runs/${r.id}/retry`) }, "retry") : "")));
  $("#runs tbody").replaceChildren(...rows);
}

async function showExperiment(id) {
  if (!view || view.id !== id) {
    const detail = await api(`/experiments/${id}`);
    view = { id, detail, xKey: "iteration", hidden: new Set(), charts: {}, region: { runId: null, iterations: [] },
             failures: { runId: null, iterations: [] },
             smoothing: 0, curves: null, perSeed: false, seeds: null, seedCache: new Map(),
             // a row whose spec the server cannot read has spec null and spec_error set
             regionVariants: new Set((detail.spec?.variants ?? []).filter((v) => v.sampler === "region").map((v) => v.name)),
             geometry: await api(`/experiments/${id}/geometry`).catch(() => null) };
    regrow.charts = {}; regrow.chartData = {}; regrow.region = null; regrow.failures = null;
    main.replaceChildren(
      el("p", {}, el("a", { href: "#/" }, "← experiments")),
      el("h1", {}, detail.name),
      detail.spec_error ? el("p", { class: "error" }, detail.spec_error) : "",
      el("p", { class: "muted", id: "summary" }),
      el("p", { class: "muted", id: "variant-settings" }, variantSettings(detail.spec)),
      chartControls({ seeds: true }),
      el("div", { class: "charts", id: "charts" }),
      el("h2", {}, "Reachability region"),
      el("div", { class: "region" },
         el("canvas", { id: "region-canvas", width: 460, height: 460 }),
         el("div", { class: "side" },
            el("label", {}, "run ", el("select", { id: "region-run", onchange: () => { view.region.followRun = null; refresh(); } })),
            el("input", { type: "range", id: "region-slider", min: 0, max: 0, value: 0, step: 1, oninput: () => showSnapshot() }),
            el("div", { id: "region-label", class: "muted" }),
            el("div", {}, el("div", { class: "colorbar" }), el("div", { class: "muted" }, "average reward as a start state: 0 (blue) → 1 (red); grey: no finished episode"))),
         el("div", { class: "side failures" },
            el("h3", {}, "Where the policy fails"),
            el("canvas", { id: "fail-canvas", width: 340, height: 340 }),
            el("label", {}, "run ", el("select", { id: "fail-run", onchange: () => { view.failures.followRun = null; refresh(); } })),
            el("input", { type: "range", id: "fail-slider", min: 0, max: 0, value: 0, step: 1, oninput: () => showFailures() }),
            el("div", {},
               el("label", {}, "at each pair's ", el("select", { id: "fail-at", onchange: () => showFailures() },
                  el("option", { value: "start" }, "start"), el("option", { value: "goal" }, "goal"))),
               " ",
               el("label", {}, el("select", { id: "fail-action", onchange: () => showFailures() },
                  el("option", { value: "sampled" }, "sampled actions"), el("option", { value: "mean" }, "mean action")))),
            el("div", { id: "fail-label", class: "muted" }),
            el("div", { class: "muted" }, el("span", { class: "dot reached" }), " reached ",
               el("span", { class: "dot failed" }), " not reached: the evaluation's fixed uniform pairs")),
         el("div", { class: "video" },
            el("h3", {}, "Evaluation video"),
            el("label", {}, "run ", el("select", { id: "video-run", onchange: () => refresh() })),
            el("img", { id: "eval-video", alt: "evaluation episodes of the selected run", hidden: true }),
            el("div", { id: "video-label", class: "muted" }))),
      el("h2", {}, "Runs"),
      el("table", { id: "runs" },
         el("thead", {}, el("tr", {}, ...["variant", "seed", "state", "attempt", "iteration", "heartbeat", "error", "log", ""].map((h) => el("th", {}, h)))),
         el("tbody", {})));
    renderLegend();
    chartHolders();
    regrow.view = "experiment";
  }
  const [detail, curves, runs] = await Promise.all([
    api(`/experiments/${id}`),
    api(`/experiments/${id}/curves?${METRICS.map((m) => `metric=${encodeURIComponent(m.name)}`).join("&")}&max_points=${MAX_POINTS}`),
    api(`/experiments/${id}/runs`),
  ]);
  view.detail = { ...view.detail, ...detail };
  const c = detail.counts;
  $("#summary").textContent = `${detail.env} · ${detail.goal_mode}-goal · ${(view.detail.spec?.learner ?? "trpo").toUpperCase()} · ${detail.iterations} iterations · ` +
    `${detail.runs} runs (${c.succeeded} done, ${c.running} running, ${c.queued} queued` +
    `${c.failed ? `, ${c.failed} failed` : ""}${c.cancelled ? `, ${c.cancelled} cancelled` : ""}) · ${percent(detail.progress)}`;
  if (view.perSeed) await loadSeeds(runs);
  updateCharts(curves);
  renderRuns(runs);
  await updateRegion(runs);
  await updateFailures(runs);
  await updateVideo();
}

// Evaluation video ----------------------------------------------------------------

// Whether any run of the experiment recorded that its video was due but skipped: the
// task does not render (core/records.py, VIDEO_SKIPPED).
async function videoSkipped() {
  const skipped = "eval/video_skipped";
  const curves = await api(`/experiments/${view.id}/curves?metric=${encodeURIComponent(skipped)}`);
  return Object.values(curves.metrics[skipped] ?? {}).some((c) => c.iteration.length > 0);
}

async function updateVideo() {
  const videos = await api(`/experiments/${view.id}/videos`);
  const select = $("#video-run");
  const img = $("#eval-video");
  const options = videos.map((v) => `${v.run_id}:${v.iteration}`).join(",");
  if (select.dataset.options !== options) {
    const keep = select.value || String(view.region.runId ?? "");
    select.replaceChildren(...videos.map((v) => el("option", { value: v.run_id }, `${v.variant} · seed ${v.seed}`)));
    select.dataset.options = options;
    if (videos.some((v) => String(v.run_id) === keep)) select.value = keep;
  }
  if (!videos.length) {
    img.hidden = true;
    $("#video-label").textContent = (await videoSkipped())
      ? `No evaluation video: ${view.detail.env} does not render, so its runs skip the video (eval/video_skipped).`
      : "No evaluation video yet: each run renders one at its last evaluation.";
    regrow.video = null;
    return;
  }
  const v = videos.find((x) => String(x.run_id) === select.value) ?? videos[0];
  const src = `${API}/runs/${v.run_id}/videos/${v.iteration}`;
  if (img.getAttribute("src") !== src) img.src = src;
  img.hidden = false;
  $("#video-label").textContent = `iteration ${v.iteration} · evaluation episodes side by side, ` +
    "sampled actions; a green border: the goal reached";
  regrow.video = { runId: v.run_id, iteration: v.iteration, src };
}

// ---------------------------------------------------------------- compare view
// #/compare?env=NAME&pick=EXP:VARIANT,EXP:VARIANT: variants of any experiments of one
// environment, drawn together. Their curves come from each experiment's curves endpoint,
// each labelled "#EXP VARIANT"; the charts, legend, smoothing and exports are the
// experiment view's.

const compareLabel = (exp, variant) => `#${exp} ${variant}`;

function parseCompare(hash) {
  const params = new URLSearchParams(hash.split("?")[1] ?? "");
  const picks = (params.get("pick") ?? "").split(",").filter(Boolean).map((p) => {
    const i = p.indexOf(":");
    return { exp: Number(p.slice(0, i)), variant: decodeURIComponent(p.slice(i + 1)) };
  });
  return { env: params.get("env"), picks };
}

function compareHash(env, picks) {
  const pick = picks.map((p) => `${p.exp}:${encodeURIComponent(p.variant)}`).join(",");
  return `#/compare?env=${encodeURIComponent(env ?? "")}&pick=${pick}`;
}

async function showCompare() {
  const { env: wanted, picks } = parseCompare(location.hash);
  const list = (await api("/experiments?limit=200")).items;
  const envs = [...new Set(list.map((e) => e.env))].sort();
  const env = wanted || envs[0] || "";
  const same = list.filter((e) => e.env === env);
  const details = await Promise.all(same.map((e) => api(`/experiments/${e.id}`)));
  const labels = picks.map((p) => compareLabel(p.exp, p.variant));
  const key = `${env}|${labels.join("|")}`;
  if (!view || view.id !== "compare" || view.key !== key) {
    view = { id: "compare", key, detail: { variants: labels }, xKey: "iteration", hidden: new Set(),
             charts: {}, smoothing: 0, curves: null, perSeed: false };
    regrow.charts = {}; regrow.chartData = {}; regrow.region = null; regrow.failures = null;
    const picked = new Set(labels);
    const toggle = (exp, variant, on) => {
      const rest = picks.filter((p) => compareLabel(p.exp, p.variant) !== compareLabel(exp, variant));
      location.hash = compareHash(env, on ? [...rest, { exp, variant }] : rest);
    };
    main.replaceChildren(
      el("p", {}, el("a", { href: "#/" }, "← experiments")),
      el("h1", {}, "Compare variants"),
      el("div", { class: "controls" },
         el("label", {}, "environment ",
            el("select", { id: "compare-env", onchange: (e) => { location.hash = compareHash(e.target.value, []); } },
               ...envs.map((name) => el("option", name === env ? { value: name, selected: "" } : { value: name }, name))))),
      el("div", { class: "picker", id: "compare-picker" },
         ...details.map((d) => el("div", { class: "pick-exp" },
            el("a", { href: `#/experiments/${d.id}` }, `#${d.id} ${d.name}`),
            el("span", { class: "muted" }, ` ${d.goal_mode}-goal, ${d.iterations} iterations: `),
            ...d.variants.map((v) => el("label", { class: "pick" },
               el("input", { type: "checkbox", "data-pick": compareLabel(d.id, v),
                             ...(picked.has(compareLabel(d.id, v)) ? { checked: "" } : {}),
                             onchange: (e) => toggle(d.id, v, e.target.checked) }), ` ${v}`))))),
      chartControls({ seeds: false }),
      picks.length ? "" : el("p", { class: "muted" }, "Pick variants above to draw them together."),
      el("div", { class: "charts", id: "charts" }));
    renderLegend();
    chartHolders();
    regrow.view = "compare";
  }
  const query = METRICS.map((m) => `metric=${encodeURIComponent(m.name)}`).join("&");
  const byExp = [...new Set(picks.map((p) => p.exp))];
  const answers = await Promise.all(byExp.map((id) => api(`/experiments/${id}/curves?${query}&max_points=${MAX_POINTS}`)));
  const merged = { metrics: Object.fromEntries(METRICS.map((m) => [m.name, {}])) };
  byExp.forEach((id, i) => {
    for (const m of METRICS) {
      for (const p of picks.filter((q) => q.exp === id)) {
        const curve = answers[i].metrics[m.name]?.[p.variant];
        if (curve) merged.metrics[m.name][compareLabel(id, p.variant)] = curve;
      }
    }
  });
  updateCharts(merged);
}

// ---------------------------------------------------------------- routing and polling

let refreshing = false;

async function refresh() {
  if (refreshing) return;
  refreshing = true;
  try {
    const m = location.hash.match(/^#\/experiments\/(\d+)/);
    if (m) await showExperiment(Number(m[1]));
    else if (location.hash.startsWith("#/compare")) await showCompare();
    else { view = null; await showList(); }
    $("#status").textContent = `updated ${new Date().toLocaleTimeString()}`;
    regrow.refreshes += 1;
  } catch (e) {
    if (e.status === 404) {
      main.replaceChildren(el("div", { class: "empty" }, el("h1", {}, "Not found"), el("p", {}, e.message), el("a", { href: "#/" }, "← experiments")));
      view = null;
    } else if (!unreachableSince) {
      banner(`Error: ${e.message}`, "error");
    }
  } finally {
    refreshing = false;
  }
}

window.addEventListener("hashchange", () => { view = null; refresh(); });
setInterval(refresh, POLL_MS);
refresh();
