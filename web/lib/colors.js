// Colours: a fixed palette for variants, and the region viewer's reward scale
// (the paper's Fig. 2: red is high reward, blue is low).

// 16 colours, one per variant an experiment may hold (a sweep makes a dozen): the ten of
// matplotlib's tab10, then six of tab20's lighter ones. regrow/report.py uses the same.
export const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
                        "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
                        "#aec7e8", "#ff9896", "#98df8a", "#c5b0d5", "#ffbb78", "#9edae5"];

export function variantColor(i) {
  return PALETTE[((i % PALETTE.length) + PALETTE.length) % PALETTE.length];
}

const BLUE = [59, 76, 192], WHITE = [221, 221, 221], RED = [180, 4, 38];

function mix(a, b, t) {
  return a.map((v, i) => Math.round(v + (b[i] - v) * t));
}

/** Diverging blue-grey-red colour of an average reward in [0, 1]; grey for null (no data). */
export function rewardColor(r) {
  if (r === null || r === undefined || Number.isNaN(r)) return "rgb(150, 150, 150)";
  const t = Math.min(1, Math.max(0, r));
  const c = t < 0.5 ? mix(BLUE, WHITE, t / 0.5) : mix(WHITE, RED, (t - 0.5) / 0.5);
  return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
}

/** A colour with transparency, for bands. */
export function withAlpha(hex, alpha) {
  const v = parseInt(hex.slice(1), 16);
  return `rgba(${(v >> 16) & 255}, ${(v >> 8) & 255}, ${v & 255}, ${alpha})`;
}
