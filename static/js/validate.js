// The validation view: a calibration made by an identify or diagnose job (of this campaign or
// any other) applied to this campaign's measurements, optionally with the base frame
// re-registered, as `paracal evaluate [--rebase]` does. The numbers are the evaluate job's.
import { barChart, COLORS } from "./charts.js";
import { runJobInto } from "./views.js";

const f4 = (v) => (v == null || !Number.isFinite(v) ? "–" : v.toFixed(4));

function card(ctx, title, ...children) {
  return ctx.h("div", { class: "card" }, ctx.h("h2", {}, title), ...children);
}

// Finished identify and diagnose jobs of every campaign, newest first.
async function calibrations(ctx) {
  const jobs = await ctx.api("/api/jobs?status=done&limit=200");
  return jobs.filter((j) => j.kind === "identify" || j.kind === "diagnose");
}

function calibrationLabel(j, names) {
  const where = names.get(j.campaign_id) ?? `campaign ${j.campaign_id}`;
  const model = j.result?.model ?? j.params?.model ?? "";
  const effects =
    j.kind === "diagnose" && j.result?.effects?.length ? ` + ${j.result.effects.join(", ")}` : "";
  return `#${j.id} ${j.kind}, ${model}${effects}, arm ${j.params?.arm ?? "?"} of ${where}`;
}

export async function validateView(panel, ctx) {
  const c = ctx.state.campaign;
  panel.append(
    ctx.h(
      "p",
      { class: "note" },
      "Validation on another campaign: a calibration identified elsewhere, applied to these measurements. With the base frame re-registered (6 parameters fitted on this campaign's identification poses, for the calibration and the nominal model alike), a campaign measured with the instrument set up elsewhere shows the robot's error and not the setup's.",
    ),
  );
  if (!ctx.state.arm) {
    panel.append(ctx.h("p", { class: "note" }, "No measurements yet."));
    return;
  }
  const [list, campaigns] = await Promise.all([calibrations(ctx), ctx.api("/api/campaigns")]);
  const names = new Map(campaigns.map((x) => [x.id, x.name]));
  const calSel = ctx.h(
    "select",
    { id: "eval-calibration" },
    list.map((j) => ctx.h("option", { value: j.id }, calibrationLabel(j, names))),
  );
  const rebase = ctx.h("input", { type: "checkbox", id: "eval-rebase", checked: true });
  const out = ctx.h("div", { class: "job-progress" });
  const btn = ctx.h(
    "button",
    {
      type: "button",
      id: "run-evaluate",
      disabled: list.length ? null : true,
      onclick: () => {
        out.innerHTML = "";
        runJobInto(ctx, out, btn, {
          kind: "evaluate",
          arm: ctx.state.arm,
          calibration: Number(calSel.value),
          rebase: rebase.checked,
        });
      },
    },
    "Evaluate on this campaign",
  );
  panel.append(
    card(
      ctx,
      `Evaluate a calibration on ${c.name}, arm ${ctx.state.arm}`,
      list.length
        ? ctx.h(
            "div",
            { class: "form-row" },
            ctx.h("label", {}, "Calibration", calSel),
            ctx.h("label", {}, rebase, " re-register the base frame"),
            btn,
          )
        : ctx.h(
            "p",
            { class: "note" },
            "No finished identify or diagnose job yet, in any campaign: run one first.",
          ),
      out,
    ),
  );

  const jobs = ctx.jobsOf("evaluate", ctx.state.arm).filter((j) => j.status === "done" && j.result);
  if (!jobs.length) return;
  const byId = new Map(list.map((j) => [j.id, j]));
  const rows = jobs.map((j) => {
    const r = j.result;
    const src = byId.get(j.params.calibration);
    return [
      `#${j.id}`,
      src ? calibrationLabel(src, names) : `job #${j.params.calibration}`,
      r.rebase ? `yes (${r.rebase.poses} poses, rms ${f4(r.rebase.rms_mm)} mm)` : "no",
      `${f4(r.nominal.identification.rms_mm)} → ${f4(r.identification.rms_mm)}`,
      `${f4(r.nominal.reference.ap_mean_mm)} → ${f4(r.reference.ap_mean_mm)}`,
    ];
  });
  const t = ctx.h(
    "table",
    { id: "eval-runs" },
    ctx.h(
      "tr",
      {},
      [
        "job",
        "calibration",
        "base frame re-registered",
        "identification RMS, nominal → calibrated (mm)",
        "reference AP mean (mm)",
      ].map((h) => ctx.h("th", { scope: "col" }, h)),
    ),
  );
  rows.forEach((r) =>
    t.append(
      ctx.h(
        "tr",
        {},
        r.map((v) => ctx.h("td", {}, v)),
      ),
    ),
  );
  panel.append(card(ctx, "Evaluations", ctx.h("div", { class: "scroll" }, t)));

  const last = jobs[0].result;
  const bars = ctx.h("div", { id: "chart-evaluate", class: "chart" });
  const body = card(
    ctx,
    `Job #${jobs[0].id}: the calibration against the nominal model on this campaign`,
    bars,
  );
  if (last.rebase) {
    const pt = ctx.h(
      "table",
      { id: "eval-rebase-params" },
      ctx.h(
        "tr",
        {},
        ["base frame parameter", "value", "std", "unit"].map((h) =>
          ctx.h("th", { scope: "col" }, h),
        ),
      ),
    );
    last.rebase.parameters.forEach((p) =>
      pt.append(
        ctx.h(
          "tr",
          {},
          [p.name, f4(p.value), f4(p.std), p.unit].map((v) => ctx.h("td", {}, v)),
        ),
      ),
    );
    body.append(ctx.h("div", { class: "scroll" }, pt));
  }
  for (const w of last.warnings) body.append(ctx.h("p", { class: "note" }, `warning: ${w}`));
  panel.append(body);
  const cats = ["identification mean", "identification RMS", "identification max"];
  const vals = (s) => [s.mean_mm, s.rms_mm, s.max_mm];
  const groups = [
    { label: "nominal model", values: vals(last.nominal.identification), color: COLORS[4] },
    { label: "calibration", values: vals(last.identification), color: COLORS[2] },
  ];
  if (last.reference.points.length) {
    cats.push("reference AP mean", "reference AP max");
    groups[0].values.push(last.nominal.reference.ap_mean_mm, last.nominal.reference.ap_max_mm);
    groups[1].values.push(last.reference.ap_mean_mm, last.reference.ap_max_mm);
  }
  barChart(bars, {
    title: "position error on this campaign (log scale)",
    categories: cats,
    yLabel: "mm",
    log: true,
    groups,
  });
}
