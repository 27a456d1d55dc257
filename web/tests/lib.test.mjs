// Unit tests of the page's client-side logic: node --test web/tests/
import assert from "node:assert/strict";
import { test } from "node:test";

import { align, band, uplotData } from "../lib/series.js";
import { rewardColor, variantColor, withAlpha } from "../lib/colors.js";
import { ago, boundsOf, fitTransform } from "../lib/format.js";

const curve = { iteration: [1, 2, 3], env_steps: [100, 200, null], mean: [0.5, 0.6, 0.7],
                std: [0.1, null, 0.2], n: [3, 1, 2], min: [], max: [] };

test("band is mean +/- std, collapsing where std is unknown", () => {
  const b = band(curve);
  assert.deepEqual(b.x, [1, 2, 3]);
  assert.deepEqual(b.lower.map((v) => +v.toFixed(6)), [0.4, 0.6, 0.5]);
  assert.deepEqual(b.upper.map((v) => +v.toFixed(6)), [0.6, 0.6, 0.9]);
  assert.deepEqual(b.n, [3, 1, 2]);
});

test("band on env steps uses env_steps as x", () => {
  assert.deepEqual(band(curve, "env_steps").x, [100, 200, null]);
});

test("align puts variants on the union of x with nulls, dropping null x", () => {
  const a = band(curve, "env_steps");
  const b = band({ iteration: [1], env_steps: [150], mean: [0.1], std: [0.0], n: [2] },
                 "env_steps");
  const { x, series } = align({ a, b });
  assert.deepEqual(x, [100, 150, 200]);
  assert.deepEqual(series.a.mean, [0.5, null, 0.6]);
  assert.deepEqual(series.b.mean, [null, 0.1, null]);
  assert.deepEqual(series.b.n, [null, 2, null]);
});

test("uplotData orders series as mean, lower, upper per variant", () => {
  const out = uplotData({ v1: curve, v2: curve }, ["v2", "v1", "missing"]);
  assert.deepEqual(out.variants, ["v2", "v1"]);
  assert.equal(out.data.length, 1 + 3 * 2);
  assert.deepEqual(out.data[1], [0.5, 0.6, 0.7]);
});

test("reward colours: red high, blue low, grey unknown", () => {
  assert.equal(rewardColor(1), "rgb(180, 4, 38)");
  assert.equal(rewardColor(0), "rgb(59, 76, 192)");
  assert.equal(rewardColor(0.5), "rgb(221, 221, 221)");
  assert.equal(rewardColor(null), "rgb(150, 150, 150)");
  assert.equal(rewardColor(7), rewardColor(1));
  const [r1, , b1] = rewardColor(0.75).match(/\d+/g).map(Number);
  assert.ok(r1 > b1);
});

test("variant palette: one colour per variant up to 16, then cycles; alpha colours", () => {
  assert.equal(new Set(Array.from({ length: 16 }, (_, i) => variantColor(i))).size, 16);
  assert.equal(variantColor(0), variantColor(16));
  assert.equal(withAlpha("#ff0000", 0.5), "rgba(255, 0, 0, 0.5)");
});

test("fitTransform keeps aspect and puts y up", () => {
  const t = fitTransform([-1, 1, -1, 1], 220, 120, 10);
  assert.equal(t.scale, 50);
  assert.equal(t.x(0), 110);
  assert.ok(t.y(1) < t.y(-1));
});

test("boundsOf covers the points with a margin", () => {
  const b = boundsOf([0, 2], [1, 3]);
  assert.ok(b[0] < 0 && b[1] > 2 && b[2] < 1 && b[3] > 3);
  assert.deepEqual(boundsOf([], []), [-1, 1, -1, 1]);
});

test("ago reads naturally", () => {
  assert.equal(ago(95, 100), "5 s ago");
  assert.equal(ago(null), "-");
  assert.equal(ago(0, 7200), "2 h ago");
});

import { ema, smoothed } from "../lib/series.js";
import { chartSvg, curvesCsv } from "../lib/export.js";

test("ema by hand, nulls skipped, alpha 0 is no smoothing", () => {
  assert.deepEqual(ema([1, null, 3, 5], 0.5), [1, null, 2, 3.5]);
  assert.deepEqual(ema([1, 2, 3], 0), [1, 2, 3]);
  const d = [[1, 2, 3], [0, 1, 1], [0, 0, 0], [0, 2, 2]];
  const s = smoothed(d, 0.5);
  assert.deepEqual(s[0], [1, 2, 3]);            // x untouched
  assert.deepEqual(s[1], [0, 0.5, 0.75]);       // mean and band alike
  assert.deepEqual(s[3], [0, 1, 1.5]);
});

test("curves CSV: a row per variant and point, empty std where unknown, quoted names", () => {
  const csv = curvesCsv({ "a,b": curve }, ["a,b"], "iteration");
  assert.equal(csv, 'variant,iteration,mean,std,n\n"a,b",1,0.5,0.1,3\n"a,b",2,0.6,,1\n"a,b",3,0.7,0.2,2\n');
  const bySteps = curvesCsv({ v: curve }, ["v"], "env_steps");
  assert.equal(bySteps.trim().split("\n").length, 3);   // the point without env steps is left out
});

test("chart SVG: a band and a mean line per variant, nulls break them", () => {
  const data = [[1, 2, 3, 4], [0.1, 0.2, null, 0.4], [0, 0.1, null, 0.3], [0.2, 0.3, null, 0.5]];
  const svg = chartSvg({ title: "t <x>", xLabel: "iteration", yLabel: "success rate", data,
                         variants: ["v"], colors: ["#123456"] });
  assert.ok(svg.startsWith("<svg") && svg.includes("t &lt;x&gt;"));
  assert.equal((svg.match(/class="mean"/g) || []).length, 2);
  assert.equal((svg.match(/class="band"/g) || []).length, 2);
});

import { seedLines } from "../lib/series.js";

test("seed lines: each seed's value at the iterations of its variant's points", () => {
  const curves = { a: { iteration: [1, 3], env_steps: [10, 30] }, b: { iteration: [2], env_steps: [20] } };
  const seeds = { a: [{ seed: 0, values: new Map([[1, 0.1], [3, 0.3]]) }, { seed: 1, values: new Map([[3, 0.9]]) }],
                  b: [{ seed: 0, values: new Map([[2, 0.5]]) }] };
  const lines = seedLines(curves, ["a", "b"], "iteration", [1, 2, 3], seeds);
  assert.deepEqual(lines.map((l) => [l.variant, l.seed, l.values]),
                   [["a", 0, [0.1, null, 0.3]], ["a", 1, [null, null, 0.9]], ["b", 0, [null, 0.5, null]]]);
  const bySteps = seedLines(curves, ["a"], "env_steps", [10, 30], seeds);
  assert.deepEqual(bySteps[0].values, [0.1, 0.3]);
});
