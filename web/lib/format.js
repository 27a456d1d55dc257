// Small display helpers.

export function ago(seconds, now = Date.now() / 1000) {
  if (seconds === null || seconds === undefined) return "-";
  const d = Math.max(0, now - seconds);
  if (d < 60) return `${Math.round(d)} s ago`;
  if (d < 3600) return `${Math.round(d / 60)} min ago`;
  if (d < 86400) return `${Math.round(d / 3600)} h ago`;
  return `${Math.round(d / 86400)} d ago`;
}

export function percent(x) {
  return `${(100 * x).toFixed(x > 0 && x < 0.01 ? 1 : 0)}%`;
}

export function compact(n) {
  if (n === null || n === undefined) return "-";
  if (Math.abs(n) >= 1e6) return `${(n / 1e6).toFixed(1)}M`;
  if (Math.abs(n) >= 1e3) return `${(n / 1e3).toFixed(1)}k`;
  return `${Math.round(n * 1000) / 1000}`;
}

/** World-to-canvas transform that fits bounds [xmin, xmax, ymin, ymax] with equal aspect. */
export function fitTransform(bounds, width, height, pad = 12) {
  const [x0, x1, y0, y1] = bounds;
  const scale = Math.min((width - 2 * pad) / (x1 - x0), (height - 2 * pad) / (y1 - y0));
  const ox = (width - scale * (x1 - x0)) / 2, oy = (height - scale * (y1 - y0)) / 2;
  return {
    scale,
    x: (x) => ox + (x - x0) * scale,
    y: (y) => height - (oy + (y - y0) * scale),   // y up
  };
}

/** Bounds covering points (x[], y[]) and optional base bounds, with a margin. */
export function boundsOf(xs, ys, base = null, margin = 0.05) {
  let [x0, x1, y0, y1] = base ?? [Infinity, -Infinity, Infinity, -Infinity];
  for (let i = 0; i < xs.length; i++) {
    x0 = Math.min(x0, xs[i]); x1 = Math.max(x1, xs[i]);
    y0 = Math.min(y0, ys[i]); y1 = Math.max(y1, ys[i]);
  }
  if (!Number.isFinite(x0)) return [-1, 1, -1, 1];
  const mx = Math.max(x1 - x0, 1e-6) * margin, my = Math.max(y1 - y0, 1e-6) * margin;
  return [x0 - mx, x1 + mx, y0 - my, y1 + my];
}
