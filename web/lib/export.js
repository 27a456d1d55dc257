// A chart's data as files: CSV of the curves, and an SVG drawn from the same data.

/**
 * CSV of one metric's curves as the server gives them: a row per variant and point with
 * x (iteration or env steps), mean, std and n. Empty cells where std is unknown.
 * @param {Object<string, {iteration:number[], env_steps:(number|null)[], mean:number[], std:(number|null)[], n:number[]}>} curves
 */
export function curvesCsv(curves, variants, xKey = "iteration") {
  const rows = [["variant", xKey, "mean", "std", "n"].join(",")];
  for (const v of variants) {
    const c = curves[v];
    if (!c) continue;
    const x = xKey === "env_steps" ? c.env_steps : c.iteration;
    for (let i = 0; i < c.mean.length; i++) {
      if (x[i] === null || x[i] === undefined) continue;
      rows.push([csvField(v), x[i], c.mean[i], c.std[i] ?? "", c.n[i]].join(","));
    }
  }
  return rows.join("\n") + "\n";
}

function csvField(s) {
  return /[",\n]/.test(s) ? `"${s.replaceAll('"', '""')}"` : s;
}

const esc = (s) => String(s).replace(/[<>&"]/g, (c) => ({ "<": "&lt;", ">": "&gt;", "&": "&amp;", '"': "&quot;" })[c]);

/**
 * A standalone SVG of a chart: per variant the mean as a line and mean +/- std as a band,
 * axes with their range, a title and a legend. ``data`` is the chart's uPlot data
 * ([x, (mean, lower, upper) per variant]); nulls break lines and bands.
 */
export function chartSvg({ title, xLabel, yLabel, data, variants, colors, width = 720, height = 360 }) {
  const m = { left: 56, right: 16, top: 28, bottom: 44 };
  const x = data[0];
  const finite = (a) => a.filter((v) => v !== null && v !== undefined && Number.isFinite(v));
  const xs = finite(x);
  const ys = finite(data.slice(1).flat());
  const [x0, x1] = xs.length ? [Math.min(...xs), Math.max(...xs)] : [0, 1];
  const [y0, y1] = ys.length ? [Math.min(0, ...ys), Math.max(...ys)] : [0, 1];
  const sx = (v) => m.left + ((v - x0) / (x1 - x0 || 1)) * (width - m.left - m.right);
  const sy = (v) => height - m.bottom - ((v - y0) / (y1 - y0 || 1)) * (height - m.top - m.bottom);
  const parts = [];
  variants.forEach((v, k) => {
    const [mean, lower, upper] = [data[1 + 3 * k], data[2 + 3 * k], data[3 + 3 * k]];
    for (const run of runsOf(x, mean)) {
      const top = run.map((i) => `${sx(x[i]).toFixed(1)},${sy(upper[i]).toFixed(1)}`);
      const bottom = run.slice().reverse().map((i) => `${sx(x[i]).toFixed(1)},${sy(lower[i]).toFixed(1)}`);
      parts.push(`<polygon class="band" data-variant="${esc(v)}" points="${[...top, ...bottom].join(" ")}" fill="${colors[k]}" fill-opacity="0.18" stroke="none"/>`);
      parts.push(`<polyline class="mean" data-variant="${esc(v)}" points="${run.map((i) => `${sx(x[i]).toFixed(1)},${sy(mean[i]).toFixed(1)}`).join(" ")}" fill="none" stroke="${colors[k]}" stroke-width="2"/>`);
    }
    parts.push(`<text x="${width - m.right - 4}" y="${m.top + 14 * (k + 1)}" text-anchor="end" font-size="11" fill="${colors[k]}">${esc(v)}</text>`);
  });
  const axis = `<line x1="${m.left}" y1="${height - m.bottom}" x2="${width - m.right}" y2="${height - m.bottom}" stroke="#888"/>` +
    `<line x1="${m.left}" y1="${m.top}" x2="${m.left}" y2="${height - m.bottom}" stroke="#888"/>` +
    `<text x="${m.left}" y="${height - m.bottom + 14}" font-size="10">${esc(fmt(x0))}</text>` +
    `<text x="${width - m.right}" y="${height - m.bottom + 14}" font-size="10" text-anchor="end">${esc(fmt(x1))}</text>` +
    `<text x="${m.left - 4}" y="${height - m.bottom}" font-size="10" text-anchor="end">${esc(fmt(y0))}</text>` +
    `<text x="${m.left - 4}" y="${m.top + 8}" font-size="10" text-anchor="end">${esc(fmt(y1))}</text>` +
    `<text x="${(m.left + width - m.right) / 2}" y="${height - 8}" font-size="11" text-anchor="middle">${esc(xLabel)}</text>` +
    `<text transform="translate(14 ${(m.top + height - m.bottom) / 2}) rotate(-90)" font-size="11" text-anchor="middle">${esc(yLabel)}</text>` +
    `<text x="${m.left}" y="16" font-size="12" font-weight="bold">${esc(title)}</text>`;
  return `<svg xmlns="http://www.w3.org/2000/svg" width="${width}" height="${height}" viewBox="0 0 ${width} ${height}">` +
    `<rect width="100%" height="100%" fill="white"/>${axis}${parts.join("")}</svg>\n`;
}

function fmt(v) {
  return Math.abs(v) >= 1e4 ? v.toExponential(1) : String(Math.round(v * 1000) / 1000);
}

/** Index runs where both x and y are present (a null ends a run). */
function runsOf(x, y) {
  const runs = [];
  let cur = [];
  for (let i = 0; i < x.length; i++) {
    if (x[i] === null || y[i] === null || y[i] === undefined) {
      if (cur.length) runs.push(cur);
      cur = [];
    } else cur.push(i);
  }
  if (cur.length) runs.push(cur);
  return runs;
}
