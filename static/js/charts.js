// Charts on uPlot (static/vendor/uplot): uPlot draws the axes, scales, grid, legend and the
// cursor read-out; the bar, whisker and box shapes that uPlot has no series type for are
// drawn in its `draw` hook with its own value-to-pixel conversion, so they stay on the axes.
//
// Every chart element gets `data-drawn` = the number of marks drawn, which the browser tests
// check together with the canvas pixels.

const uPlot = window.uPlot;

export const COLORS = [
  "#1f6feb",
  "#e8590c",
  "#2e7d32",
  "#8e24aa",
  "#c62828",
  "#00838f",
  "#6d4c41",
  "#ad1457",
];

function sizeOf(el, height) {
  const w = Math.max(280, Math.floor(el.clientWidth || el.parentElement?.clientWidth || 600) - 4);
  return { width: w, height };
}

function mount(el, opts, data, height) {
  el.innerHTML = "";
  el.classList.add("chart");
  const plot = new uPlot({ ...sizeOf(el, height), ...opts }, data, el);
  // The resize waits for the next frame: resizing inside the observer's callback would
  // trigger it again in the same frame ("ResizeObserver loop completed ...").
  let pending = false;
  const ro = new ResizeObserver(() => {
    if (!el.isConnected) {
      ro.disconnect();
      plot.destroy();
      return;
    }
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      const s = sizeOf(el, height);
      if (el.isConnected && Math.abs(s.width - plot.width) > 4) plot.setSize(s);
    });
  });
  ro.observe(el);
  return plot;
}

// Axis ticks: no trailing zeros, exponents only for the very small or very large.
const tick = (v) =>
  v == null || !Number.isFinite(v)
    ? ""
    : v !== 0 && (Math.abs(v) < 1e-3 || Math.abs(v) >= 1e6)
      ? v.toExponential(1)
      : String(+v.toPrecision(6));
const fmt = (v, digits = 3) =>
  v == null || !Number.isFinite(v)
    ? "–"
    : Math.abs(v) >= 1000 || (Math.abs(v) < 1e-3 && v !== 0)
      ? v.toExponential(2)
      : v.toFixed(digits);

// Grouped bars with optional symmetric error whiskers.
// spec: {title, categories: [str], groups: [{label, values: [num|null], errors?: [num|null]}], yLabel, height, log}
export function barChart(el, spec) {
  const n = spec.categories.length;
  const xs = spec.categories.map((_, i) => i);
  const groups = spec.groups;
  const width = 0.8 / Math.max(1, groups.length);
  let drawn = 0;
  const all = groups
    .flatMap((g) => g.values.map((v, i) => [v, g.errors?.[i] ?? 0]))
    .filter(([v]) => v != null && Number.isFinite(v));
  let lo = Math.min(0, ...all.map(([v, e]) => v - Math.abs(e)));
  let hi = Math.max(0, ...all.map(([v, e]) => v + Math.abs(e)));
  if (spec.log) {
    const pos = all.map(([v]) => v).filter((v) => v > 0);
    lo = Math.min(...pos) / 2;
    hi = Math.max(...pos) * 2;
  }
  if (!(hi > lo)) {
    lo -= 1;
    hi += 1;
  }
  const pad = spec.log ? 0 : (hi - lo) * 0.08;
  const opts = {
    title: spec.title,
    legend: { live: true },
    cursor: { points: { show: false }, drag: { x: false, y: false } },
    scales: {
      x: { time: false, range: () => [-0.6, n - 0.4] },
      y: spec.log
        ? { distr: 3, range: () => [lo, hi] }
        : { range: () => [lo - (lo < 0 ? pad : 0), hi + pad] },
    },
    axes: [
      // With many categories only every k-th is labelled, so the labels stay readable.
      {
        values: (u, splits) =>
          splits.map((s) => (Number.isInteger(s) && s >= 0 && s < n ? spec.categories[s] : "")),
        splits: () => {
          const k = Math.max(1, Math.ceil(n / 40));
          return xs.filter((i) => i % k === 0);
        },
        gap: 4,
        size: spec.rotate ? 60 : 40,
        rotate: spec.rotate ? -40 : 0,
      },
      { label: spec.yLabel, size: 64, values: (u, splits) => splits.map(tick) },
    ],
    series: [
      { label: spec.xLabel || "", value: (u, v) => (v == null ? "" : (spec.categories[v] ?? "")) },
      ...groups.map((g, k) => ({
        label: g.label,
        stroke: g.color || COLORS[k % COLORS.length],
        fill: g.color || COLORS[k % COLORS.length],
        paths: () => null,
        points: { show: false },
        value: (u, v, si, i) =>
          i == null ? "" : fmt(v) + (g.errors?.[i] != null ? " ± " + fmt(g.errors[i]) : ""),
      })),
    ],
    hooks: {
      draw: [
        (u) => {
          const ctx = u.ctx;
          drawn = 0;
          ctx.save();
          const y0 = u.valToPos(spec.log ? lo : Math.max(lo, Math.min(0, hi)), "y", true);
          groups.forEach((g, k) => {
            if (!u.series[k + 1].show) return;
            const color = g.color || COLORS[k % COLORS.length];
            g.values.forEach((v, i) => {
              if (v == null || !Number.isFinite(v)) return;
              const xl = u.valToPos(i - 0.4 + k * width, "x", true);
              const xr = u.valToPos(i - 0.4 + (k + 1) * width, "x", true);
              const yv = u.valToPos(v, "y", true);
              ctx.fillStyle = color;
              ctx.globalAlpha = g.highlight && !g.highlight[i] ? 0.35 : 0.85;
              ctx.fillRect(
                xl + 1,
                Math.min(y0, yv),
                Math.max(1, xr - xl - 2),
                Math.max(1, Math.abs(yv - y0)),
              );
              ctx.globalAlpha = 1;
              drawn++;
              const e = g.errors?.[i];
              if (e != null && Number.isFinite(e) && e > 0) {
                const xm = (xl + xr) / 2;
                const ya = u.valToPos(v - e, "y", true),
                  yb = u.valToPos(v + e, "y", true);
                ctx.strokeStyle = "#222";
                ctx.lineWidth = 1.5 * devicePixelRatio;
                ctx.beginPath();
                ctx.moveTo(xm, ya);
                ctx.lineTo(xm, yb);
                ctx.moveTo(xm - 4, ya);
                ctx.lineTo(xm + 4, ya);
                ctx.moveTo(xm - 4, yb);
                ctx.lineTo(xm + 4, yb);
                ctx.stroke();
              }
            });
          });
          ctx.restore();
          el.dataset.drawn = String(drawn);
        },
      ],
    },
  };
  const data = [
    xs,
    ...groups.map((g) => g.values.map((v) => (v == null || !Number.isFinite(v) ? null : v))),
  ];
  return mount(el, opts, data, spec.height || 280);
}

// Lines and/or points over a shared numeric x. spec: {title, x: [num], xLabel, yLabel,
// series: [{label, y: [num|null], points?: bool, line?: bool, color?, dash?}], log, xValues}
export function lineChart(el, spec) {
  let drawn = 0;
  const opts = {
    title: spec.title,
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false }, y: spec.log ? { distr: 3 } : {} },
    axes: [
      {
        label: spec.xLabel,
        values: spec.xValues ? (u, s) => s.map(spec.xValues) : undefined,
        splits: spec.xSplits ? () => spec.xSplits : undefined,
      },
      { label: spec.yLabel, size: 64, values: (u, s) => s.map(tick) },
    ],
    series: [
      { label: spec.xLabel, value: (u, v) => (spec.xValues ? spec.xValues(v) : fmt(v)) },
      ...spec.series.map((s, k) => ({
        label: s.label,
        stroke: s.color || COLORS[k % COLORS.length],
        width: s.line === false ? 0 : 2,
        dash: s.dash,
        paths: s.line === false ? () => null : undefined,
        points: {
          show: s.points ?? s.line === false,
          size: s.size || 7,
          fill: s.color || COLORS[k % COLORS.length],
        },
        value: (u, v) => fmt(v, 4),
      })),
    ],
    hooks: {
      draw: [
        (u) => {
          drawn = 0;
          u.data.slice(1).forEach((ys, k) => {
            if (u.series[k + 1].show) drawn += ys.filter((v) => v != null).length;
          });
          if (spec.after) spec.after(u);
          el.dataset.drawn = String(drawn);
        },
      ],
    },
  };
  return mount(el, opts, [spec.x, ...spec.series.map((s) => s.y)], spec.height || 280);
}

// Scatter of several (x, y) series: every point gets its own column on one sorted x axis
// (uPlot's aligned data, null in the other series). Points at the same x (a direction flag
// of +-1, say) are spread by a small jitter so that each is seen.
export function scatterChart(el, spec) {
  const pts = spec.series
    .flatMap((s, k) => s.x.map((x, i) => ({ x, y: s.y[i], k })))
    .filter((p) => Number.isFinite(p.x) && p.y != null && Number.isFinite(p.y));
  pts.sort((a, b) => a.x - b.x);
  const span = pts.length ? pts[pts.length - 1].x - pts[0].x || 1 : 1;
  const discrete = new Set(pts.map((p) => p.x)).size <= 3;
  // Within a group of equal x, spread the points evenly over 15 % of the span.
  const groupSize = new Map(),
    rank = [];
  pts.forEach((p) => {
    const c = groupSize.get(p.x) || 0;
    rank.push(c);
    groupSize.set(p.x, c + 1);
  });
  const x = [],
    ys = spec.series.map(() => []);
  let last = -Infinity;
  pts.forEach((p, i) => {
    const c = groupSize.get(p.x);
    let xv = discrete && c > 1 ? p.x + (rank[i] / (c - 1) - 0.5) * span * 0.15 : p.x;
    if (xv <= last) xv = last + span * 1e-9;
    last = xv;
    x.push(xv);
    ys.forEach((arr, k) => arr.push(k === p.k ? p.y : null));
  });
  return lineChart(el, {
    ...spec,
    x,
    series: spec.series.map((s, k) => ({ ...s, y: ys[k], line: false })),
  });
}

function quantile(sorted, q) {
  if (!sorted.length) return NaN;
  const pos = (sorted.length - 1) * q,
    lo = Math.floor(pos),
    hi = Math.ceil(pos);
  return sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo);
}

// Box plots (median, quartiles, whiskers at 1.5 IQR, outliers as points) of several samples.
// spec: {title, categories: [str], samples: [[num]], yLabel, colors?}
export function boxChart(el, spec) {
  const stats = spec.samples.map((s) => {
    const v = s.filter(Number.isFinite).sort((a, b) => a - b);
    const q1 = quantile(v, 0.25),
      med = quantile(v, 0.5),
      q3 = quantile(v, 0.75);
    const iqr = q3 - q1;
    const lo = v.find((x) => x >= q1 - 1.5 * iqr) ?? q1;
    const hi = [...v].reverse().find((x) => x <= q3 + 1.5 * iqr) ?? q3;
    return {
      q1,
      med,
      q3,
      lo,
      hi,
      out: v.filter((x) => x < lo || x > hi),
      mean: v.reduce((a, b) => a + b, 0) / (v.length || 1),
      n: v.length,
    };
  });
  const n = spec.categories.length;
  const ymax = Math.max(...stats.flatMap((s) => [s.hi, ...s.out]).filter(Number.isFinite), 1e-9);
  const ymin = Math.min(0, ...stats.flatMap((s) => [s.lo, ...s.out]).filter(Number.isFinite));
  let drawn = 0;
  const opts = {
    title: spec.title,
    cursor: { points: { show: false }, drag: { x: false, y: false } },
    scales: {
      x: { time: false, range: () => [-0.6, n - 0.4] },
      y: { range: () => [ymin, ymax * 1.08] },
    },
    axes: [
      {
        values: (u, s) =>
          s.map((v) => (Number.isInteger(v) && v >= 0 && v < n ? spec.categories[v] : "")),
        splits: () => spec.categories.map((_, i) => i),
      },
      { label: spec.yLabel, size: 64, values: (u, s) => s.map(tick) },
    ],
    series: [
      { label: "", value: (u, v) => (v == null ? "" : (spec.categories[v] ?? "")) },
      {
        label: "median",
        stroke: "#222",
        paths: () => null,
        points: { show: false },
        value: (u, v) => fmt(v),
      },
      {
        label: "mean",
        stroke: COLORS[1],
        paths: () => null,
        points: { show: false },
        value: (u, v) => fmt(v),
      },
    ],
    hooks: {
      draw: [
        (u) => {
          const ctx = u.ctx;
          drawn = 0;
          ctx.save();
          stats.forEach((s, i) => {
            if (!Number.isFinite(s.med)) return;
            const color = spec.colors?.[i] || COLORS[0];
            const xl = u.valToPos(i - 0.25, "x", true),
              xr = u.valToPos(i + 0.25, "x", true),
              xm = (xl + xr) / 2;
            const Y = (v) => u.valToPos(v, "y", true);
            ctx.fillStyle = color;
            ctx.globalAlpha = 0.25;
            ctx.fillRect(xl, Y(s.q3), xr - xl, Y(s.q1) - Y(s.q3));
            ctx.globalAlpha = 1;
            ctx.strokeStyle = color;
            ctx.lineWidth = 2 * devicePixelRatio;
            ctx.strokeRect(xl, Y(s.q3), xr - xl, Y(s.q1) - Y(s.q3));
            ctx.beginPath();
            ctx.moveTo(xm, Y(s.q3));
            ctx.lineTo(xm, Y(s.hi));
            ctx.moveTo(xm, Y(s.q1));
            ctx.lineTo(xm, Y(s.lo));
            ctx.moveTo(xm - 8, Y(s.hi));
            ctx.lineTo(xm + 8, Y(s.hi));
            ctx.moveTo(xm - 8, Y(s.lo));
            ctx.lineTo(xm + 8, Y(s.lo));
            ctx.stroke();
            ctx.strokeStyle = "#222";
            ctx.beginPath();
            ctx.moveTo(xl, Y(s.med));
            ctx.lineTo(xr, Y(s.med));
            ctx.stroke();
            ctx.fillStyle = COLORS[1];
            ctx.beginPath();
            ctx.arc(xm, Y(s.mean), 4 * devicePixelRatio, 0, 7);
            ctx.fill();
            ctx.fillStyle = "#555";
            s.out.forEach((o) => {
              ctx.beginPath();
              ctx.arc(xm, Y(o), 2 * devicePixelRatio, 0, 7);
              ctx.fill();
            });
            drawn++;
          });
          ctx.restore();
          el.dataset.drawn = String(drawn);
        },
      ],
    },
  };
  const xs = spec.categories.map((_, i) => i);
  return mount(
    el,
    opts,
    [xs, stats.map((s) => s.med), stats.map((s) => s.mean)],
    spec.height || 280,
  );
}

// Count of canvas pixels that differ from the background, for tests and sanity checks.
export function ink(el) {
  let count = 0;
  el.querySelectorAll("canvas").forEach((c) => {
    try {
      const ctx = c.getContext("2d");
      if (!ctx) return;
      const d = ctx.getImageData(0, 0, c.width, c.height).data;
      for (let i = 0; i < d.length; i += 4)
        if (d[i + 3] > 0 && (d[i] < 235 || d[i + 1] < 235 || d[i + 2] < 235)) count++;
    } catch (_) {
      /* a WebGL canvas has no 2d context */
    }
  });
  return count;
}
window.paracalInk = (selector) => {
  const el = document.querySelector(selector);
  return el ? ink(el) : -1;
};
