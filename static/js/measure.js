// CMM preprocessing (issue 9, thesis 4.3): the campaign's raw measurement files, the jobs
// that turn them into TCP positions (sphere_fit, register, reduce, drift; their results are
// `paracal measure ... --json`), and their pictures. Every number shown is a job's result.
import { barChart, lineChart, COLORS } from "./charts.js";
import { runJobInto } from "./views.js";

const RAW_KINDS = [
  ["leds", "LED paths (sphere fit)"],
  ["marks", "probed marks (registration)"],
  ["frame", "nominal frame JSON (registration)"],
  ["raw", "50 Hz bursts (reduction)"],
  ["reference", "reference LED log (drift)"],
];
const AXES = ["x", "y", "z"];

const f3 = (v) => (v == null || !Number.isFinite(v) ? "–" : v.toFixed(3));
const f4 = (v) => (v == null || !Number.isFinite(v) ? "–" : v.toFixed(4));
const v3 = (v, f = f4) => (v ? v.map(f).join(", ") : "–");

function card(ctx, title, id, ...children) {
  return ctx.h("div", { class: "card", id }, ctx.h("h2", {}, title), ...children);
}

function table(ctx, head, rows, id) {
  const t = ctx.h(
    "table",
    { id },
    ctx.h(
      "tr",
      {},
      head.map((c) => ctx.h("th", { scope: "col" }, c)),
    ),
  );
  rows.forEach((r) =>
    t.append(
      ctx.h(
        "tr",
        {},
        r.map((c) => ctx.h("td", {}, c)),
      ),
    ),
  );
  return ctx.h("div", { class: "scroll" }, t);
}

// The newest finished job of a kind, if any (state.jobs is newest first).
function latest(ctx, kind) {
  return ctx.state.jobs.find((j) => j.kind === kind && j.status === "done" && j.result) || null;
}

// A select of the campaign's raw files of one kind, newest first.
function fileSelect(ctx, files, kind, id) {
  const mine = files.filter((f) => f.kind === kind).reverse();
  return ctx.h(
    "select",
    { id, "aria-label": `${kind} file`, disabled: mine.length ? null : true },
    mine.length
      ? mine.map((f) => ctx.h("option", { value: String(f.id) }, `#${f.id} ${f.filename || kind}`))
      : ctx.h("option", { value: "" }, `no ${kind} file yet`),
  );
}

// One job row: inputs, a Run button, progress and errors in place; the view is drawn again
// when the job is done.
function jobRow(ctx, kind, label, inputs, body) {
  const out = ctx.h("div", { class: "job-progress", id: `job-out-${kind}` });
  const btn = ctx.h(
    "button",
    {
      type: "button",
      id: `run-${kind}`,
      onclick: async () => {
        out.innerHTML = "";
        let b;
        try {
          b = body();
        } catch (e) {
          out.append(ctx.errorBox(e));
          return;
        }
        await runJobInto(ctx, out, btn, { kind, ...b });
      },
    },
    label,
  );
  return ctx.h("div", { class: "form-row" }, ...inputs, btn, out);
}

function fileId(sel, what) {
  const id = Number(sel.value);
  if (!sel.value || !Number.isInteger(id)) throw new Error(`upload a ${what} file first`);
  return id;
}

function number(input, what) {
  const v = Number(input.value);
  if (input.value.trim() === "" || !Number.isFinite(v)) throw new Error(`${what}: a number`);
  return v;
}

export async function measureView(panel, ctx) {
  const c = ctx.state.campaign;
  const files = await ctx.api(`/api/campaigns/${c.id}/raw_files`);

  // ---- Raw files and upload -------------------------------------------------------
  const kindSel = ctx.h(
    "select",
    { id: "raw-kind", "aria-label": "kind of file" },
    RAW_KINDS.map(([k, l]) => ctx.h("option", { value: k }, `${k}: ${l}`)),
  );
  const fileInput = ctx.h("input", {
    type: "file",
    id: "raw-file",
    accept: ".csv,.json,text/csv,application/json",
    "aria-label": "choose a raw file",
  });
  const result = ctx.h("div", { id: "raw-upload-result" });
  fileInput.addEventListener("change", async () => {
    const file = fileInput.files[0];
    if (!file) return;
    result.innerHTML = "";
    delete result.dataset.result;
    const form = new FormData();
    form.append("file", file, file.name);
    try {
      await ctx.api(`/api/campaigns/${c.id}/raw_files?kind=${encodeURIComponent(kindSel.value)}`, {
        method: "POST",
        body: form,
      });
      result.dataset.result = "stored";
      await ctx.refresh();
    } catch (e) {
      result.dataset.result = "invalid";
      result.append(
        ctx.h("p", {}, ctx.h("b", {}, file.name), ` (${kindSel.value}): not stored.`),
        ctx.errorBox(e),
      );
    } finally {
      fileInput.value = "";
    }
  });
  const rows = files.map((f) => [
    `#${f.id}`,
    f.kind,
    f.filename || "",
    String(f.records),
    `${(f.size_bytes / 1024).toFixed(1)} KiB`,
    `${f.created_at.replace("T", " ").slice(0, 16)} by ${f.uploaded_by}`,
    ctx.h(
      "button",
      {
        type: "button",
        class: "small",
        "aria-label": `delete raw file ${f.id}`,
        onclick: async (e) => {
          try {
            await ctx.api(`/api/raw_files/${f.id}`, { method: "DELETE" });
            await ctx.refresh();
          } catch (err) {
            e.target.replaceWith(ctx.errorBox(err));
          }
        },
      },
      "delete",
    ),
  ]);
  panel.append(
    card(
      ctx,
      "Raw measurement files",
      "raw-files-card",
      files.length
        ? table(ctx, ["file", "kind", "name", "records", "size", "uploaded", ""], rows, "raw-files")
        : ctx.h("p", { class: "note" }, "None yet. Columns of each kind: docs/measurement.md."),
      ctx.h(
        "div",
        { class: "form-row" },
        ctx.h("label", {}, "Kind", kindSel),
        ctx.h("label", {}, "File (checked, stored when it reads)", fileInput),
      ),
      result,
    ),
  );

  // ---- Jobs ------------------------------------------------------------------------
  const reg = latest(ctx, "register");
  const useReg = (id) =>
    ctx.h(
      "label",
      {},
      "Registration",
      ctx.h(
        "select",
        { id, "aria-label": "registration" },
        ctx.h("option", { value: "" }, "none (camera frame)"),
        reg
          ? ctx.h(
              "option",
              { value: "latest", selected: true },
              `job #${reg.id} (rms ${f3(reg.result.rms_mm)} mm)`,
            )
          : null,
      ),
    );
  const transform = (sel) => (sel.value === "latest" && reg ? { transform: reg.result } : {});

  const ledsSel = fileSelect(ctx, files, "leds", "sphere-file");
  const arcIn = ctx.h("input", {
    id: "sphere-min-arc",
    type: "number",
    value: "60",
    min: "0",
    max: "180",
    size: "5",
  });
  const marksSel = fileSelect(ctx, files, "marks", "register-marks");
  const frameSel = fileSelect(ctx, files, "frame", "register-nominal");
  const rawSel = fileSelect(ctx, files, "raw", "reduce-file");
  const madIn = ctx.h("input", {
    id: "reduce-mad-k",
    type: "number",
    value: "3.5",
    step: "0.5",
    min: "0",
    size: "5",
  });
  const reduceReg = useReg("reduce-transform");
  const refSel = fileSelect(ctx, files, "reference", "drift-file");
  const driftReg = useReg("drift-transform");
  panel.append(
    card(
      ctx,
      "Run the preprocessing",
      "measure-jobs",
      jobRow(
        ctx,
        "sphere_fit",
        "Sphere fit",
        [ctx.h("label", {}, "LED paths", ledsSel), ctx.h("label", {}, "Min arc (deg)", arcIn)],
        () => ({ file: fileId(ledsSel, "leds"), min_arc_deg: number(arcIn, "min arc") }),
      ),
      jobRow(
        ctx,
        "register",
        "Register",
        [
          ctx.h("label", {}, "Probed marks", marksSel),
          ctx.h("label", {}, "Nominal frame", frameSel),
        ],
        () => ({ marks: fileId(marksSel, "marks"), nominal: fileId(frameSel, "frame") }),
      ),
      jobRow(
        ctx,
        "reduce",
        "Reduce bursts",
        [ctx.h("label", {}, "Raw bursts", rawSel), ctx.h("label", {}, "MAD k", madIn), reduceReg],
        () => ({
          file: fileId(rawSel, "raw"),
          mad_k: number(madIn, "MAD k"),
          ...transform(reduceReg.querySelector("select")),
        }),
      ),
      jobRow(
        ctx,
        "drift",
        "Drift",
        [ctx.h("label", {}, "Reference LED", refSel), driftReg],
        () => ({
          file: fileId(refSel, "reference"),
          ...transform(driftReg.querySelector("select")),
        }),
      ),
      ctx.h(
        "p",
        { class: "note" },
        "Reduce and drift apply the newest registration when chosen (camera → robot frame). The results are those of `paracal measure … --json` on the same files.",
      ),
    ),
  );

  // ---- Pictures --------------------------------------------------------------------
  const sphere = latest(ctx, "sphere_fit");
  if (sphere) drawSphere(panel, ctx, sphere);
  if (reg) drawRegister(panel, ctx, reg);
  const red = latest(ctx, "reduce");
  if (red) drawReduce(panel, ctx, red);
  const drift = latest(ctx, "drift");
  if (drift) drawDrift(panel, ctx, drift);
  if (!sphere && !reg && !red && !drift)
    panel.append(ctx.h("p", { class: "note" }, "Run a job to see its pictures."));
}

function warnings(ctx, list) {
  return list?.length
    ? ctx.h(
        "ul",
        { class: "warnings" },
        list.map((w) => ctx.h("li", { class: "warning" }, `warning: ${w}`)),
      )
    : null;
}

function drawSphere(panel, ctx, job) {
  const r = job.result;
  const resid = ctx.h("div", {
    id: "chart-sphere-residuals",
    class: "chart",
    style: "min-width: 0",
  });
  const centres = ctx.h("div", {
    id: "chart-sphere-centres",
    class: "chart",
    style: "min-width: 0",
  });
  const t = table(
    ctx,
    ["LED", "points", "centre (mm)", "radius (mm)", "rms (mm)", "arc (deg)"],
    [
      ...r.leds.map((l) => [
        l.led,
        l.points,
        v3(l.center_mm),
        f4(l.radius_mm),
        f4(l.rms_mm),
        l.arc_deg.toFixed(1),
      ]),
      ["TCP (joint fit)", r.points, v3(r.tcp_mm), "", f4(r.rms_mm), ""],
    ],
    "sphere-table",
  );
  panel.append(
    card(
      ctx,
      `Sphere fit (job #${job.id}): TCP ${v3(r.tcp_mm, f3)} mm ± ${v3(r.tcp_std_mm)} mm`,
      "sphere-card",
      ctx.h("div", { class: "grid2" }, resid, centres),
      t,
      warnings(ctx, r.warnings),
    ),
  );
  // Distance of every path point to its LED's sphere, along the path.
  const n = Math.max(...r.leds.map((l) => l.residuals_mm.length));
  lineChart(resid, {
    title: "Distance of the LED paths to their spheres",
    x: Array.from({ length: n }, (_, i) => i + 1),
    xLabel: "point along the path",
    yLabel: "|p − c| − r (mm)",
    series: r.leds.map((l) => ({
      label: `LED ${l.led} (rms ${f4(l.rms_mm)})`,
      y: Array.from({ length: n }, (_, i) => l.residuals_mm[i] ?? null),
      line: false,
      size: 5,
    })),
  });
  // Each LED's own centre relative to the common centre, with its std; the TCP's std.
  const cats = [...r.leds.map((l) => `LED ${l.led}`), "TCP"];
  barChart(centres, {
    title: "Sphere centres − TCP, with 1 std",
    categories: cats,
    xLabel: "centre",
    yLabel: "offset (mm)",
    groups: AXES.map((a, k) => ({
      label: a,
      values: [...r.leds.map((l) => l.center_mm[k] - r.tcp_mm[k]), 0],
      errors: [...r.leds.map((l) => l.center_std_mm[k]), r.tcp_std_mm[k]],
    })),
  });
}

function drawRegister(panel, ctx, job) {
  const r = job.result;
  const el = ctx.h("div", {
    id: "chart-register-residuals",
    class: "chart",
    style: "min-width: 0",
  });
  const t = table(
    ctx,
    ["mark", "line", "residual (mm)", "dx, dy, dz (mm)"],
    r.marks.map((m) => [m.mark, m.line, f4(m.residual_mm), v3(m.residual_xyz_mm)]),
    "register-table",
  );
  const rot = r.rotation.map((row) => row.map((v) => v.toFixed(6)).join("  ")).join(" | ");
  panel.append(
    card(
      ctx,
      `Registration (job #${job.id}): rms ${f4(r.rms_mm)} mm`,
      "register-card",
      el,
      ctx.h(
        "p",
        { class: "note" },
        `p_robot = R p_camera + t; R = [${rot}], t = [${v3(r.translation_mm)}] mm`,
        r.sigma_mm != null ? `; noise per coordinate ${f4(r.sigma_mm)} mm` : "",
        r.unmeasured?.length ? `; not probed: ${r.unmeasured.join(", ")}` : "",
      ),
      t,
      warnings(ctx, r.warnings),
    ),
  );
  barChart(el, {
    title: "Registration residual per mark (robot frame)",
    categories: r.marks.map((m) => m.mark),
    xLabel: "mark",
    yLabel: "residual (mm)",
    groups: [
      { label: "|d|", values: r.marks.map((m) => m.residual_mm), color: "#333" },
      ...AXES.map((a, k) => ({
        label: `d${a}`,
        values: r.marks.map((m) => m.residual_xyz_mm[k]),
        color: COLORS[k],
      })),
    ],
  });
}

function drawReduce(panel, ctx, job) {
  const r = job.result;
  const el = ctx.h("div", { id: "chart-reduce-std", class: "chart", style: "min-width: 0" });
  const out = ctx.h("div", { id: "store-reduced-result" });
  const store = ctx.h(
    "button",
    {
      type: "button",
      id: "store-reduced",
      onclick: async () => {
        store.disabled = true;
        out.innerHTML = "";
        try {
          const form = new FormData();
          form.append(
            "file",
            new File([r.campaign_csv], `reduced-job-${job.id}.csv`, { type: "text/csv" }),
          );
          await ctx.api(`/api/campaigns/${ctx.state.campaign.id}/measurements`, {
            method: "POST",
            body: form,
          });
          await ctx.refresh();
        } catch (e) {
          out.append(ctx.errorBox(e));
          store.disabled = false;
        }
      },
    },
    `Store the ${r.poses.length} poses as a measurement set`,
  );
  const t = table(
    ctx,
    ["arm", "pose", "cycle", "samples", "outliers", "mean (mm)", "std x, y, z (mm)"],
    r.poses.map((p) => [
      p.arm,
      p.pose,
      p.cycle,
      p.samples,
      p.outlier_lines.length,
      v3(p.mean_mm, f3),
      v3(p.std_mm),
    ]),
    "reduce-table",
  );
  panel.append(
    card(
      ctx,
      `Burst reduction (job #${job.id}): ${r.poses.length} poses from ${r.samples} samples, ${r.outliers} outliers left out`,
      "reduce-card",
      el,
      ctx.h(
        "p",
        { class: "note" },
        `pooled std ${v3(r.pooled_std_mm)} mm (thesis Table 4-3: 0.014, 0.002, 0.004)`,
      ),
      ctx.h("div", { class: "form-row" }, store, out),
      t,
      warnings(ctx, r.warnings),
    ),
  );
  barChart(el, {
    title: "Standard deviation of each burst",
    categories: r.poses.map((p) => `${p.pose}/${p.cycle}`),
    xLabel: "pose/cycle",
    yLabel: "std (mm)",
    rotate: r.poses.length > 8,
    groups: AXES.map((a, k) => ({ label: a, values: r.poses.map((p) => p.std_mm[k]) })),
  });
}

function drawDrift(panel, ctx, job) {
  const r = job.result;
  const el = ctx.h("div", { id: "chart-drift", class: "chart", style: "min-width: 0" });
  const t = table(
    ctx,
    [
      "axis",
      "rate (mm/h)",
      "drift over the log (mm)",
      "max deviation (mm)",
      "std (mm)",
      "std about the line (mm)",
    ],
    AXES.map((a, k) => [
      a,
      `${f4(r.rate_mm_per_h[k])} ± ${f4(r.rate_std_mm_per_h[k])}`,
      f4(r.drift_mm[k]),
      f4(r.max_deviation_mm[k]),
      f4(r.std_mm[k]),
      f4(r.residual_std_mm[k]),
    ]),
    "drift-table",
  );
  panel.append(
    card(
      ctx,
      `Drift of the reference LED (job #${job.id}): ${r.samples} readings over ${r.duration_h.toFixed(2)} h`,
      "drift-card",
      el,
      t,
      warnings(ctx, r.warnings),
    ),
  );
  const x = r.series.map((p) => p.t_h - r.start_t_h);
  lineChart(el, {
    title: "Deviation from the fitted start position, with the fitted rate",
    x,
    xLabel: "time since the first reading (h)",
    yLabel: "deviation (mm)",
    series: [
      ...AXES.map((a, k) => ({
        label: a,
        y: r.series.map((p) => p.deviation_mm[k]),
        line: false,
        size: 4,
        color: `${COLORS[k]}59`,
      })),
      ...AXES.map((a, k) => ({
        label: `${a} fit ${f4(r.rate_mm_per_h[k])} mm/h`,
        y: x.map((t) => r.rate_mm_per_h[k] * t),
        dash: [6, 4],
        color: COLORS[k],
      })),
    ],
  });
}
