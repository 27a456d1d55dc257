// Turning the curves endpoint's answer into uPlot data: one shared x axis, and per
// variant a mean line with a mean +/- std band.

/**
 * Mean and band of one variant's curve, on its own x values.
 * std is null where fewer than two seeds contributed: the band then collapses onto
 * the mean (no spread is known), rather than leaving a hole.
 * @param {{iteration:number[], env_steps:(number|null)[], mean:number[], std:(number|null)[], n:number[]}} curve
 * @param {"iteration"|"env_steps"} xKey
 */
export function band(curve, xKey = "iteration") {
  const x = xKey === "env_steps" ? curve.env_steps : curve.iteration;
  const lower = [], upper = [];
  for (let i = 0; i < curve.mean.length; i++) {
    const s = curve.std[i] ?? 0;
    lower.push(curve.mean[i] - s);
    upper.push(curve.mean[i] + s);
  }
  return { x, mean: curve.mean.slice(), lower, upper, n: curve.n.slice() };
}

/**
 * Align several variants' bands on the union of their x values (uPlot needs one x array).
 * Returns {x, series: {variant: {mean, lower, upper, n}}} with null where a variant has
 * no point at that x; points whose x is null (no env steps known) are dropped.
 */
export function align(bands) {
  const xs = new Set();
  for (const b of Object.values(bands)) for (const v of b.x) if (v !== null) xs.add(v);
  const x = [...xs].sort((a, b) => a - b);
  const index = new Map(x.map((v, i) => [v, i]));
  const series = {};
  for (const [name, b] of Object.entries(bands)) {
    const out = { mean: new Array(x.length).fill(null), lower: new Array(x.length).fill(null),
                  upper: new Array(x.length).fill(null), n: new Array(x.length).fill(null) };
    b.x.forEach((v, i) => {
      if (v === null) return;
      const k = index.get(v);
      out.mean[k] = b.mean[i]; out.lower[k] = b.lower[i]; out.upper[k] = b.upper[i];
      out.n[k] = b.n[i];
    });
    series[name] = out;
  }
  return { x, series };
}

/**
 * uPlot's data array and the series order for one metric: [x, (mean, lower, upper) per
 * variant], variants in the given order.
 */
export function uplotData(metricCurves, variants, xKey = "iteration") {
  const bands = {};
  for (const v of variants) if (metricCurves[v]) bands[v] = band(metricCurves[v], xKey);
  const { x, series } = align(bands);
  const data = [x];
  const present = [];
  for (const v of variants) {
    if (!series[v]) continue;
    present.push(v);
    data.push(series[v].mean, series[v].lower, series[v].upper);
  }
  return { data, variants: present, n: Object.fromEntries(present.map((v) => [v, series[v].n])) };
}

/**
 * Exponential moving average, skipping nulls (a null stays null and does not reset the
 * average): s_i = alpha * s_(i-1) + (1 - alpha) * v_i, so alpha = 0 is no smoothing.
 */
export function ema(values, alpha) {
  if (!alpha) return values.slice();
  let s = null;
  return values.map((v) => {
    if (v === null || v === undefined) return null;
    s = s === null ? v : alpha * s + (1 - alpha) * v;
    return s;
  });
}

/** uPlot data with every series but x smoothed by ``ema`` (the mean and its band alike). */
export function smoothed(data, alpha) {
  if (!alpha) return data;
  return [data[0], ...data.slice(1).map((s) => ema(s, alpha))];
}

/**
 * Each seed of each variant as a line on the chart's x (``x``, from ``uplotData``): the
 * value the run stored at the iteration of each point of its variant's curve.
 * @param {Object<string, {iteration:number[], env_steps:(number|null)[]}>} metricCurves
 * @param {Object<string, {seed:number, values:Map<number, number>}[]>} seedsByVariant
 * @returns {{variant:string, seed:number, values:(number|null)[]}[]}
 */
export function seedLines(metricCurves, variants, xKey, x, seedsByVariant) {
  const index = new Map(x.map((v, i) => [v, i]));
  const lines = [];
  for (const v of variants) {
    const curve = metricCurves[v];
    if (!curve) continue;
    const xs = xKey === "env_steps" ? curve.env_steps : curve.iteration;
    for (const { seed, values } of seedsByVariant[v] ?? []) {
      const line = new Array(x.length).fill(null);
      curve.iteration.forEach((it, i) => {
        const k = index.get(xs[i]);
        if (k !== undefined && values.has(it)) line[k] = values.get(it);
      });
      lines.push({ variant: v, seed, values: line });
    }
  }
  return lines;
}
