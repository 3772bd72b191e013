// The dashboard's views, one function per tab. Each gets the panel element and a context
// (state, api, wasm, helpers) from app.js, fetches what it needs and draws pictures first,
// tables second. Numbers are the server's results or the wasm module's; nothing kinematic is
// computed here.
import { barChart, boxChart, lineChart, scatterChart, COLORS } from "./charts.js";
import { armView } from "./arm3d.js";

const f3 = (v) => (v == null || !Number.isFinite(v) ? "–" : v.toFixed(3));
const f4 = (v) =>
  v == null || !Number.isFinite(v)
    ? "–"
    : Math.abs(v) < 1e-3 && v !== 0
      ? v.toExponential(2)
      : v.toFixed(4);
const norm = (v) => Math.hypot(v[0], v[1], v[2]);

// As the CLI and the HTML report say an exchange (`Exchange::label` in the kinematics crate).
function exchangeLabel(x) {
  const what = x.orders_removed
    ? `order ${x.orders_removed.join(", ")} of ${x.removed}`
    : x.removed;
  const bic = `${x.delta_bic >= 0 ? "+" : ""}${x.delta_bic.toFixed(1)}`;
  return `${what} taken out${x.added ? ` for ${x.added}` : ""} (BIC ${bic}, held-out ${f4(x.heldout_rms_before_mm)} -> ${f4(x.heldout_rms_after_mm)} mm)`;
}

// As the CLI and the HTML report say a change of orders after the selection
// (`Reorder::label` in the kinematics crate).
function reorderedLabel(r) {
  const what = r.from.length === 1 ? "order" : "orders";
  const bic = `${r.delta_bic >= 0 ? "+" : ""}${r.delta_bic.toFixed(1)}`;
  const validation = r.validation_rms_mm
    ? `, validation ${f4(r.validation_rms_mm[0])} -> ${f4(r.validation_rms_mm[1])} mm`
    : "";
  return r.decided_by === "validation"
    ? `${what} ${r.from.join("+")} at first; changed after the selection by the validation campaign, the BIC being within its margin (${bic})${validation}`
    : `${what} ${r.from.join("+")} at first; changed after the selection by the BIC (${bic})${validation}`;
}

function card(ctx, title, ...children) {
  return ctx.h("div", { class: "card" }, ctx.h("h2", {}, title), ...children);
}

function chartBox(ctx, id) {
  return ctx.h("div", { id, class: "chart" });
}

function table(ctx, head, rows, rowAttrs) {
  const t = ctx.h(
    "table",
    {},
    ctx.h(
      "tr",
      {},
      head.map((c) => ctx.h("th", { scope: "col" }, c)),
    ),
  );
  rows.forEach((r, i) =>
    t.append(
      ctx.h(
        "tr",
        rowAttrs ? rowAttrs(i) : {},
        r.map((c) => ctx.h("td", {}, c)),
      ),
    ),
  );
  return ctx.h("div", { class: "scroll" }, t);
}

function doneJobs(ctx, kind) {
  return ctx.jobsOf(kind, ctx.state.arm).filter((j) => j.status === "done" && j.result);
}

function kindInfo(ctx, name) {
  return ctx.state.kinds.find((k) => k.name === name);
}

// A button that runs a job of `kind` with `body` and re-renders the view when it ends,
// showing progress and errors in place.
function runButton(ctx, label, body) {
  const out = ctx.h("div", { class: "job-progress" });
  const btn = ctx.h(
    "button",
    {
      type: "button",
      id: body.verification ? `run-${body.kind}-verification` : `run-${body.kind}`,
      onclick: async () => {
        out.innerHTML = "";
        await runJobInto(ctx, out, btn, body);
      },
    },
    label,
  );
  return ctx.h("div", { class: "form-row" }, btn, out);
}

// Runs a job from a button: its progress in `out`, the view drawn again when it is done, an
// error shown in place (also used by measure.js).
export async function runJobInto(ctx, out, btn, body) {
  btn.disabled = true;
  const bar = progressBar(ctx);
  out.append(bar.el);
  try {
    const job = await ctx.runJob(body, bar.update);
    if (job?.status === "done") await ctx.refresh();
    else if (job) out.append(ctx.errorBox(new Error(job.error || `job ${job.status}`)));
  } catch (e) {
    out.append(ctx.errorBox(e));
  } finally {
    btn.disabled = false;
  }
}

// A job's progress bar and message, updated from its events.
function progressBar(ctx) {
  const fill = ctx.h("div", { style: "width: 0%" });
  const bar = ctx.h(
    "div",
    {
      class: "progress",
      role: "progressbar",
      "aria-valuemin": "0",
      "aria-valuemax": "100",
      "aria-valuenow": "0",
    },
    fill,
  );
  const label = ctx.h("span", { class: "note job-message" }, "queued");
  const el = ctx.h("div", { class: "form-row job-live" }, bar, label);
  return {
    el,
    update(job) {
      const pct = Math.round((job.progress ?? 0) * 100);
      fill.style.width = `${pct}%`;
      bar.setAttribute("aria-valuenow", String(pct));
      label.textContent = `${job.status}: ${job.message || ""}`;
      label.className = `note job-message status-${job.status}`;
      el.dataset.status = job.status;
    },
  };
}

// Poses of one role, averaged over cycles: labels, joints (flat, deg), measured TCP (flat, mm).
function posesOf(rows, model, role) {
  const joints = model.joints.map((j) => `${j}_deg`);
  const groups = new Map();
  for (const r of rows) {
    if (role && r.role !== role) continue;
    const key = `${r.role}:${r.pose}`;
    if (!groups.has(key))
      groups.set(key, { pose: r.pose, role: r.role, n: 0, q: joints.map(() => 0), x: [0, 0, 0] });
    const g = groups.get(key);
    g.n++;
    joints.forEach((c, k) => {
      g.q[k] += r[c] ?? NaN;
    });
    g.x[0] += r.x_mm;
    g.x[1] += r.y_mm;
    g.x[2] += r.z_mm;
  }
  const list = [...groups.values()].map((g) => ({
    ...g,
    q: g.q.map((v) => v / g.n),
    x: g.x.map((v) => v / g.n),
  }));
  return { list, joints: list.flatMap((g) => g.q), measured: list.flatMap((g) => g.x) };
}

const chunks3 = (a) =>
  Array.from({ length: a.length / 3 }, (_, i) => [a[3 * i], a[3 * i + 1], a[3 * i + 2]]);

function armModelName(ctx) {
  const runs = doneJobs(ctx, "identify");
  if (runs.length) return runs[0].result.model;
  const arm = ctx.state.campaign.arms.find((a) => a.label === ctx.state.arm);
  if (arm?.model) return arm.model;
  return arm && arm.layout !== "paragrip" ? "ur5" : "hybrid";
}

// ------------------------------------------------------------------------------------
// Data & jobs
// ------------------------------------------------------------------------------------

export async function dataView(panel, ctx) {
  const c = ctx.state.campaign;
  const setMessage = ctx.h("div", { id: "set-message" });
  // Deleting archives (issue 18): new jobs no longer read the set, the jobs that used it keep
  // their results, and "Archived sets" below brings it back.
  const archiveSet = (s) =>
    ctx.h(
      "button",
      {
        class: "secondary",
        "data-archive-set": String(s.id),
        onclick: async () => {
          if (
            !confirm(
              `Archive ${s.filename || `set ${s.id}`}? New jobs will not read it; it can be restored.`,
            )
          )
            return;
          try {
            await ctx.api(`/api/measurement_sets/${s.id}`, { method: "DELETE" });
            await ctx.refresh();
          } catch (e) {
            setMessage.append(ctx.errorBox(e));
          }
        },
      },
      "Archive",
    );
  const sets = table(
    ctx,
    ["file", "layout", "rows", "arms", "uploaded", ""],
    c.measurement_sets.map((s) => [
      s.filename || `set ${s.id}`,
      s.layout,
      s.rows,
      s.arms.join(", "),
      `${s.created_at.replace("T", " ").slice(0, 16)} by ${s.uploaded_by}`,
      archiveSet(s),
    ]),
  );
  const archivedBox = ctx.h("div", { id: "archived-sets" });
  const showArchived = ctx.h(
    "button",
    {
      class: "secondary",
      id: "show-archived-sets",
      onclick: async () => {
        archivedBox.innerHTML = "";
        try {
          const all = await ctx.api(`/api/campaigns/${c.id}?archived=true`);
          const gone = all.measurement_sets.filter((s) => s.archived);
          if (!gone.length) {
            archivedBox.append(ctx.h("p", { class: "note" }, "No archived sets."));
            return;
          }
          archivedBox.append(
            table(
              ctx,
              ["file", "rows", "archived", ""],
              gone.map((s) => [
                s.filename || `set ${s.id}`,
                s.rows,
                `${s.archived.archived_at.replace("T", " ").slice(0, 16)} by ${s.archived.archived_by}`,
                ctx.h(
                  "button",
                  {
                    "data-restore-set": String(s.id),
                    onclick: async () => {
                      try {
                        await ctx.api(`/api/measurement_sets/${s.id}/restore`, { method: "POST" });
                        await ctx.refresh();
                      } catch (e) {
                        archivedBox.append(ctx.errorBox(e));
                      }
                    },
                  },
                  "Restore",
                ),
              ]),
            ),
          );
        } catch (e) {
          archivedBox.append(ctx.errorBox(e));
        }
      },
    },
    "Archived sets",
  );
  panel.append(
    card(
      ctx,
      "Measurement sets",
      c.measurement_sets.length ? sets : ctx.h("p", { class: "note" }, "None yet."),
      ctx.h("div", { class: "form-row" }, showArchived),
      archivedBox,
      setMessage,
    ),
  );

  // Upload: validate first (nothing stored), show the preview or every error, then store.
  const preview = ctx.h("div", { id: "upload-preview" });
  const fileInput = ctx.h("input", {
    type: "file",
    id: "upload-file",
    multiple: true,
    accept: ".csv,text/csv",
    "aria-label": "choose CSV files",
  });
  const drop = ctx.h(
    "div",
    { class: "drop", id: "drop-zone", tabindex: "0" },
    "Drop a measurement CSV here (spec/DATA.md columns; Landgraf: several files, one instrument setup each), or ",
    ctx.h("label", { for: "upload-file" }, "choose files"),
    " ",
    fileInput,
  );
  // The layouts labs have (GET ...?format=...), converted on the server as `paracal import` does.
  const formats = [
    ["campaign", "campaign CSV (DATA.md)"],
    ["jacobi&robot=ur5", "Jacobi grid.csv, UR5"],
    ["jacobi&robot=wam", "Jacobi grid.csv, WAM"],
    ["landgraf&robot=ur10", "Landgraf measurements, UR10"],
  ];
  const formatSel = ctx.h(
    "select",
    { id: "upload-format" },
    formats.map(([v, label]) => ctx.h("option", { value: v }, label)),
  );
  const query = () => (formatSel.value === "campaign" ? "" : `?format=${formatSel.value}`);
  // One file goes as the body; several as one form (the server merges Landgraf files).
  const bodyOf = (files, texts) => {
    if (files.length === 1) return { body: texts[0], contentType: "text/csv" };
    const form = new FormData();
    files.forEach((f, i) =>
      form.append("file", new File([texts[i]], f.name, { type: "text/csv" })),
    );
    return { body: form };
  };
  const handle = async (list) => {
    const files = [...list];
    if (!files.length) return;
    preview.innerHTML = "";
    const texts = await Promise.all(files.map((f) => f.text()));
    const names = files.map((f) => f.name).join(" + ");
    let v;
    try {
      v = await ctx.api(`/api/validate${query()}`, { method: "POST", ...bodyOf(files, texts) });
    } catch (e) {
      preview.append(ctx.h("p", {}, ctx.h("b", {}, names), ": not stored."), ctx.errorBox(e));
      preview.dataset.result = "invalid";
      return;
    }
    const cols = v.columns;
    const rows = v.preview
      .slice(0, 12)
      .map((r) => cols.map((k) => (typeof r[k] === "number" ? +r[k].toFixed(4) : (r[k] ?? ""))));
    const storeBtn = ctx.h(
      "button",
      {
        type: "button",
        id: "store-upload",
        onclick: async () => {
          storeBtn.disabled = true;
          try {
            const form = new FormData();
            files.forEach((f, i) =>
              form.append("file", new File([texts[i]], f.name, { type: "text/csv" })),
            );
            await ctx.api(`/api/campaigns/${c.id}/measurements${query()}`, {
              method: "POST",
              body: form,
            });
            await ctx.refresh();
          } catch (e) {
            preview.append(ctx.errorBox(e));
            storeBtn.disabled = false;
          }
        },
      },
      `Store ${v.rows} rows`,
    );
    preview.dataset.result = "valid";
    preview.append(
      ctx.h(
        "p",
        {},
        ctx.h("b", {}, names),
        `: ${v.rows} rows, layout ${v.layout}, arms ${v.arms.join(", ")}; `,
        v.arm_counts
          .map(
            (a) =>
              `arm ${a.label}: ${a.identification_rows} identification, ${a.reference_rows} reference rows, ${a.poses} poses`,
          )
          .join("; "),
      ),
      table(ctx, cols, rows),
      ctx.h("p", { class: "note" }, `first ${rows.length} of ${v.rows} rows`),
      storeBtn,
    );
  };
  // The choice is read at once and cleared: the next choice replaces it (also the same file).
  fileInput.addEventListener("change", () => {
    const files = [...fileInput.files];
    fileInput.value = "";
    handle(files);
  });
  drop.addEventListener("dragover", (e) => {
    e.preventDefault();
    drop.classList.add("over");
  });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    handle(e.dataTransfer.files);
  });
  drop.addEventListener("keydown", (e) => {
    if (e.key === "Enter" || e.key === " ") {
      e.preventDefault();
      fileInput.click();
    }
  });
  panel.append(
    card(
      ctx,
      "Add measurements",
      ctx.h("div", { class: "form-row" }, ctx.h("label", {}, "File layout ", formatSel)),
      drop,
      preview,
    ),
  );

  // Run a job.
  // Every kind the server lists is one it runs (GET /api/job_kinds).
  const available = ctx.state.kinds;
  const kindSel = ctx.h(
    "select",
    { id: "job-kind" },
    available.map((k) => ctx.h("option", { value: k.name }, k.name)),
  );
  const modelSel = ctx.h(
    "select",
    { id: "job-model" },
    ctx.h("option", { value: "" }, "default"),
    ctx.state.models.map((m) => ctx.h("option", { value: m.name }, m.name)),
  );
  // Robots of one's own stored on the server (POST /api/robots) are models too.
  ctx
    .api("/api/robots")
    .then((robots) =>
      robots.forEach((r) =>
        modelSel.append(ctx.h("option", { value: r.name }, `${r.name} (robot file)`)),
      ),
    )
    .catch(() => {});
  const levelSel = ctx.h(
    "select",
    { id: "job-level" },
    ctx.h("option", { value: "2" }, "2 (kinematic)"),
    ctx.h("option", { value: "3" }, "3 (+ gravity sag)"),
  );
  const extra = ctx.h("input", {
    id: "job-extra",
    size: "40",
    placeholder: '{"residual": "linf"}',
  });
  const desc = ctx.h("p", { class: "note", id: "job-kind-description" });
  const showDesc = () => {
    const k = available.find((x) => x.name === kindSel.value);
    desc.textContent = k
      ? `${k.description}. Parameters: ${k.parameters.map(([n]) => n).join(", ")}`
      : "";
  };
  kindSel.addEventListener("change", showDesc);
  showDesc();
  const live = ctx.h("div", { id: "job-live" });
  const submit = async (e) => {
    e.preventDefault();
    live.innerHTML = "";
    let body;
    try {
      body = extra.value.trim() ? JSON.parse(extra.value) : {};
      if (typeof body !== "object" || Array.isArray(body)) throw new Error("must be a JSON object");
    } catch (err) {
      live.append(ctx.errorBox(new Error(`extra parameters: ${err.message}`)));
      return;
    }
    body.kind = kindSel.value;
    // Only what the kind takes (the stiffness, self-calibration and preprocessing kinds have
    // no arm or model).
    const takes = new Set(
      (available.find((k) => k.name === kindSel.value)?.parameters || []).map(([n]) => n),
    );
    if (ctx.state.arm && takes.has("arm") && body.arm == null) body.arm = ctx.state.arm;
    if (modelSel.value && takes.has("model")) body.model = modelSel.value;
    if (kindSel.value === "identify") body.level = Number(levelSel.value);
    const bar = progressBar(ctx);
    live.append(bar.el);
    try {
      const job = await ctx.runJob(body, bar.update);
      if (job?.status === "failed")
        live.append(ctx.errorBox(new Error(job.error || "the job failed")));
      else await ctx.refresh();
    } catch (err) {
      live.append(ctx.errorBox(err));
    }
  };
  const form = ctx.h(
    "form",
    { id: "job-form", onsubmit: submit },
    ctx.h(
      "div",
      { class: "form-row" },
      ctx.h("label", {}, "Job", kindSel),
      ctx.h("label", {}, "Model", modelSel),
      ctx.h("label", {}, "Level (identify)", levelSel),
      ctx.h("label", {}, "Extra parameters (JSON)", extra),
      ctx.h("button", { type: "submit", id: "run-job" }, "Run"),
    ),
    desc,
    live,
  );
  panel.append(card(ctx, "Run a job", form));

  // Job history.
  const jobs = ctx.state.jobs;
  const rows = jobs.map((j) => {
    const pct = Math.round((j.progress ?? 0) * 100);
    const bar = ctx.h(
      "div",
      {
        class: "progress",
        role: "progressbar",
        "aria-valuenow": String(pct),
        "aria-valuemin": "0",
        "aria-valuemax": "100",
        "aria-label": `job ${j.id} progress`,
      },
      ctx.h("div", { style: `width: ${pct}%` }),
    );
    let summary = "";
    if (j.status === "failed") summary = j.error || "";
    else if (j.result?.reference?.ap_mean_mm != null)
      summary = `AP mean ${f3(j.result.reference.ap_mean_mm)} mm, residual RMS ${f3(j.result.identification.rms_mm)} mm`;
    else if (j.result?.effects && j.kind === "diagnose")
      summary = j.result.effects.length ? `added ${j.result.effects.join(", ")}` : "nothing added";
    else if (j.result?.current?.indices)
      summary = `O1 ${f4(j.result.current.indices.o1)} → proposed ${f4(j.result.proposed.indices.o1)}`;
    return [
      `#${j.id}`,
      j.kind,
      j.params?.arm ?? "",
      j.params?.model ?? "",
      ctx.h("span", { class: `status-${j.status}` }, j.status),
      bar,
      j.created_at.replace("T", " ").slice(0, 19),
      summary,
    ];
  });
  panel.append(
    card(
      ctx,
      "Jobs",
      jobs.length
        ? table(
            ctx,
            ["job", "kind", "arm", "model", "status", "progress", "submitted", "result"],
            rows,
          )
        : ctx.h("p", { class: "note" }, "No jobs yet."),
    ),
  );
}

// ------------------------------------------------------------------------------------
// 3D deviations (thesis Figures 4-10, 4-24)
// ------------------------------------------------------------------------------------

export async function deviationsView(panel, ctx) {
  if (!ctx.state.arm) {
    panel.append(ctx.h("p", { class: "note" }, "No measurements yet."));
    return;
  }
  const runs = doneJobs(ctx, "identify");
  const modelName = runs[0]?.result.model ?? armModelName(ctx);
  const info = ctx.wasm.modelInfo(modelName);
  const runSel = ctx.h(
    "select",
    { id: "dev-run" },
    runs.map((j) =>
      ctx.h("option", { value: j.id }, `#${j.id} ${j.result.model}, level ${j.result.level}`),
    ),
  );
  const roleSel = ctx.h(
    "select",
    { id: "dev-role" },
    ["identification", "reference"].map((r) => ctx.h("option", { value: r }, r)),
  );
  const magnify = ctx.h("input", {
    id: "dev-magnify",
    type: "number",
    value: "100",
    min: "1",
    step: "10",
    style: "width: 6em",
  });
  const view = ctx.h("div", { id: "arm3d", class: "view3d" });
  const legend = ctx.h("div", { class: "legend3d" });
  const bars = chartBox(ctx, "dev-bars");
  const tableBox = ctx.h("div");
  if (!runs.length) {
    panel.append(
      card(
        ctx,
        "No identification yet",
        ctx.h(
          "p",
          { class: "note" },
          "The view compares the measured poses with the nominal and the identified model.",
        ),
        runButton(ctx, "Run identification", { kind: "identify", arm: ctx.state.arm }),
      ),
    );
  }
  panel.append(
    card(
      ctx,
      "The arm and its poses, deviations magnified",
      ctx.h(
        "div",
        { class: "form-row" },
        runs.length ? ctx.h("label", {}, "Identification", runSel) : null,
        ctx.h("label", {}, "Poses", roleSel),
        ctx.h("label", {}, "Magnification ×", magnify),
      ),
      legend,
      view,
      ctx.h(
        "p",
        { class: "note" },
        "Drag to rotate, wheel to zoom, right-drag to pan; with the view focused, arrow keys rotate and +/− zoom. Grid squares 100 mm; axes x red, y green, z blue (arm base frame 0A).",
      ),
    ),
  );
  panel.append(
    card(ctx, "Deviation of each pose", ctx.h("div", { id: "dev-bars-wrap" }, bars), tableBox),
  );
  const rows = await ctx.measurementsOf(ctx.state.campaign, ctx.state.arm);

  const draw = () => {
    const run = runs.find((j) => String(j.id) === runSel.value) || runs[0];
    const model = run ? run.result.model : modelName;
    const minfo = ctx.wasm.modelInfo(model) || info;
    const poses = posesOf(rows, minfo, roleSel.value);
    if (!poses.list.length) {
      view.innerHTML = "";
      view.append(
        ctx.h("p", { class: "note" }, `No ${roleSel.value} poses for arm ${ctx.state.arm}.`),
      );
      return;
    }
    const nominal = ctx.wasm.arm(model, []);
    const ident = run ? ctx.wasm.arm(model, run.result.parameters) : null;
    const nomTcp = chunks3(nominal.tcp(poses.joints));
    const devNom = chunks3(nominal.deviations(poses.joints, poses.measured));
    const idTcp = ident ? chunks3(ident.tcp(poses.joints)) : [];
    const devId = ident ? chunks3(ident.deviations(poses.joints, poses.measured)) : [];
    const k = (ident || nominal).linkage_points;
    const link = chunks3((ident || nominal).linkage(poses.joints));
    const segments = minfo.workspace
      ? [
          [0, 1],
          [1, 3],
          [0, 4],
          [4, 2],
        ] // A0-A, A-C-TCP, A0-B, B-C (the parallelogram)
      : Array.from({ length: k - 1 }, (_, i) => [i, i + 1]);
    const figures = poses.list.map((_, p) => ({
      points: link.slice(p * k, (p + 1) * k),
      segments,
      color: 0x44556a,
      opacity: poses.list.length > 1 ? 0.35 : 1,
    }));
    const mag = Math.max(1, Number(magnify.value) || 100);
    const deviations = [
      { label: "measured − nominal", color: 0xc62828, from: nomTcp, vec: devNom },
    ];
    if (ident)
      deviations.push({ label: "measured − identified", color: 0x2e7d32, from: idTcp, vec: devId });
    const v = armView(view, {
      figures,
      markers: [{ points: chunks3(poses.measured), color: 0x111111, size: 6 }],
      deviations,
      magnify: mag,
    });
    window.paracalArmView = v;
    legend.innerHTML = "";
    legend.append(
      ctx.h(
        "span",
        {},
        ctx.h("span", { class: "swatch", style: "background:#44556a" }),
        `arm (${model} model${ident ? ", identified" : ""})`,
      ),
      ctx.h(
        "span",
        {},
        ctx.h("span", { class: "swatch", style: "background:#111" }),
        "measured TCP",
      ),
      ...deviations.map((d, i) =>
        ctx.h(
          "label",
          {},
          ctx.h("input", {
            type: "checkbox",
            checked: true,
            onchange: (e) => v?.setVisible(i, e.target.checked),
          }),
          ctx.h("span", {
            class: "swatch",
            style: `background:#${d.color.toString(16).padStart(6, "0")}`,
          }),
          `${d.label} × ${mag}`,
        ),
      ),
    );
    const labels = poses.list.map((p) => p.pose);
    const groups = [
      { label: "measured − nominal (mm)", values: devNom.map(norm), color: COLORS[4] },
    ];
    if (ident)
      groups.push({
        label: "measured − identified (mm)",
        values: devId.map(norm),
        color: COLORS[2],
      });
    barChart(bars, {
      title: `|deviation| per ${roleSel.value} pose`,
      categories: labels,
      groups,
      yLabel: "mm",
      log: true,
      rotate: labels.length > 12,
    });
    tableBox.innerHTML = "";
    tableBox.append(
      table(
        ctx,
        [
          "pose",
          ...minfo.joints.map((j) => `${j} (deg)`),
          "measured x, y, z (mm)",
          "|nominal| (mm)",
          "|identified| (mm)",
        ],
        poses.list.map((p, i) => [
          p.pose,
          ...p.q.map((q) => q.toFixed(3)),
          p.x.map((x) => x.toFixed(3)).join(", "),
          f3(norm(devNom[i])),
          ident ? f4(norm(devId[i])) : "–",
        ]),
      ),
    );
  };
  runSel.addEventListener("change", draw);
  roleSel.addEventListener("change", draw);
  magnify.addEventListener("change", draw);
  draw();
}

// ------------------------------------------------------------------------------------
// Accuracy: residual versus absolute accuracy over runs (Figure 4-17), ISO 9283 per pose
// ------------------------------------------------------------------------------------

export async function accuracyView(panel, ctx) {
  const runs = doneJobs(ctx, "identify").slice().reverse(); // oldest first
  if (!runs.length) {
    panel.append(
      card(
        ctx,
        "No identification yet",
        runButton(ctx, "Run identification", { kind: "identify", arm: ctx.state.arm }),
      ),
    );
    return;
  }
  const x = runs.map((_, i) => i + 1);
  const label = (v) => {
    const j = runs[Math.round(v) - 1];
    return j && Math.abs(v - Math.round(v)) < 1e-6
      ? `#${j.id} ${j.result.model} L${j.result.level}`
      : "";
  };
  const fig = chartBox(ctx, "chart-residual-accuracy");
  panel.append(
    card(
      ctx,
      "Identification residual versus absolute accuracy, per run (thesis Figure 4-17)",
      fig,
      ctx.h(
        "p",
        { class: "note" },
        "Residual: RMS distance of the identification poses after identification. Accuracy: EN ISO 9283 AP mean over the reference poses, which the identification did not see.",
      ),
    ),
  );
  lineChart(fig, {
    x,
    xLabel: "identification run",
    xValues: label,
    xSplits: x,
    yLabel: "mm",
    log: true,
    series: [
      {
        label: "identification residual RMS",
        y: runs.map((j) => j.result.identification.rms_mm),
        points: true,
        color: COLORS[0],
      },
      {
        label: "reference AP mean",
        y: runs.map((j) => j.result.reference.ap_mean_mm),
        points: true,
        color: COLORS[1],
      },
      {
        label: "reference AP mean, nominal model",
        y: runs.map((j) => j.result.nominal.reference.ap_mean_mm),
        points: true,
        color: COLORS[4],
        dash: [6, 4],
      },
    ],
  });
  const runSel = ctx.h(
    "select",
    { id: "iso-run" },
    runs
      .slice()
      .reverse()
      .map((j) =>
        ctx.h("option", { value: j.id }, `#${j.id} ${j.result.model}, level ${j.result.level}`),
      ),
  );
  const iso = chartBox(ctx, "chart-iso");
  const rp = chartBox(ctx, "chart-rp");
  const isoTable = ctx.h("div");
  panel.append(
    card(
      ctx,
      "EN ISO 9283 accuracy per reference pose, before and after",
      ctx.h("label", {}, "Run ", runSel),
      ctx.h("div", { class: "grid2" }, iso, rp),
      isoTable,
    ),
  );
  const draw = () => {
    const j = runs.find((r) => String(r.id) === runSel.value);
    const pts = j.result.reference.points;
    const nom = new Map(j.result.nominal.reference.points.map((p) => [p.pose, p]));
    const cats = pts.map((p) => p.pose);
    barChart(iso, {
      title: "positioning accuracy AP (log scale)",
      categories: cats,
      yLabel: "mm",
      log: true,
      groups: [
        {
          label: "before: nominal model",
          values: pts.map((p) => nom.get(p.pose)?.ap_mm),
          color: COLORS[4],
        },
        { label: "after: identified", values: pts.map((p) => p.ap_mm), color: COLORS[2] },
      ],
    });
    barChart(rp, {
      title: "repeatability RP (the same before and after)",
      categories: cats,
      yLabel: "mm",
      groups: [{ label: "RP", values: pts.map((p) => p.rp_mm), color: COLORS[0] }],
    });
    isoTable.innerHTML = "";
    isoTable.append(
      table(
        ctx,
        ["pose", "cycles", "AP before (mm)", "AP after (mm)", "RP (mm)", "AP after x, y, z (mm)"],
        pts.map((p) => [
          p.pose,
          p.cycles,
          f3(nom.get(p.pose)?.ap_mm),
          f4(p.ap_mm),
          f4(p.rp_mm),
          p.deviation_mm.map(f4).join(", "),
        ]),
      ),
      ctx.h(
        "p",
        { class: "note" },
        `AP mean ${f3(j.result.nominal.reference.ap_mean_mm)} → ${f4(j.result.reference.ap_mean_mm)} mm; AP max ${f3(j.result.nominal.reference.ap_max_mm)} → ${f4(j.result.reference.ap_max_mm)} mm.`,
      ),
    );
  };
  runSel.addEventListener("change", draw);
  draw();
}

// ------------------------------------------------------------------------------------
// Parameters with their uncertainty, per run (Figures 4-20, 4-22)
// ------------------------------------------------------------------------------------

export async function parametersView(panel, ctx) {
  const all = doneJobs(ctx, "identify");
  if (!all.length) {
    panel.append(
      card(
        ctx,
        "No identification yet",
        runButton(ctx, "Run identification", { kind: "identify", arm: ctx.state.arm }),
      ),
    );
    return;
  }
  const model = all[0].result.model;
  const runs = all
    .filter((j) => j.result.model === model)
    .slice(0, 4)
    .reverse();
  const units = [...new Set(runs[0].result.parameters.map((p) => p.unit))];
  panel.append(
    ctx.h(
      "p",
      { class: "note" },
      `Identified deviations from nominal of the ${model} model, the last ${runs.length} run(s) side by side; whiskers ±1 standard deviation (sandwich covariance with CMM and encoder noise). Fixed parameters show as 0 without whisker.`,
    ),
  );
  const box = ctx.h("div", { class: "grid2" });
  panel.append(box);
  units.forEach((unit, u) => {
    const names = runs[0].result.parameters.filter((p) => p.unit === unit).map((p) => p.name);
    const el = chartBox(ctx, `chart-params-${u}`);
    box.append(ctx.h("div", { class: "card" }, el));
    barChart(el, {
      title: `parameters in ${unit}`,
      categories: names,
      yLabel: unit,
      rotate: names.length > 6,
      groups: runs.map((j, k) => {
        const by = new Map(j.result.parameters.map((p) => [p.name, p]));
        return {
          label: `#${j.id} level ${j.result.level}`,
          values: names.map((n) => by.get(n)?.value ?? null),
          errors: names.map((n) => by.get(n)?.std ?? null),
          color: COLORS[k % COLORS.length],
        };
      }),
    });
  });
  const last = runs[runs.length - 1].result;
  panel.append(
    card(
      ctx,
      `Run #${runs[runs.length - 1].id}`,
      table(
        ctx,
        ["parameter", "unit", "value", "std", "free"],
        last.parameters.map((p) => [
          p.name,
          p.unit,
          f4(p.value),
          f4(p.std),
          p.free ? "free" : "fixed",
        ]),
      ),
      last.redundant?.length
        ? ctx.h(
            "p",
            { class: "note" },
            `Fixed as redundant: ${last.redundant.map((r) => r.parameter || JSON.stringify(r)).join(", ")}`,
          )
        : null,
      exportLinks(ctx, runs[runs.length - 1].id, last.parameters),
    ),
  );
}

// The formats of GET /api/jobs/{id}/export/{format} that fit the calibration: a URDF for a
// serial (modified DH) robot, Universal Robots' kinematics file for a 6-joint one, the
// parameter table for every model.
function exportLinks(ctx, jobId, parameters) {
  const names = new Set(parameters.map((p) => p.name));
  const joints = [...names].filter((n) => /^j\d+\.a$/.test(n)).length;
  const formats = [];
  if (names.has("base.x") && joints > 0) formats.push(["urdf", "URDF"]);
  if (names.has("base.x") && joints === 6) formats.push(["ur-kinematics", "UR kinematics YAML"]);
  formats.push(["table-csv", "parameter table (CSV)"], ["table-json", "parameter table (JSON)"]);
  return ctx.h(
    "p",
    { class: "exports" },
    "Export: ",
    ...formats.flatMap(([f, label], k) => [
      k ? " · " : "",
      ctx.h(
        "a",
        {
          href: `/api/jobs/${jobId}/export/${f}`,
          download: "",
          class: "export-link",
          "data-format": f,
        },
        label,
      ),
    ]),
    " — ",
    reportLinks(ctx, jobId),
  );
}

// The run's report (GET /api/jobs/{id}/report): a self-contained page a lab files.
function reportLinks(ctx, jobId) {
  return ctx.h(
    "span",
    { class: "report-links" },
    "Report: ",
    ctx.h(
      "a",
      {
        href: `/api/jobs/${jobId}/report`,
        target: "_blank",
        rel: "noopener",
        class: "report-link",
        "data-format": "html",
      },
      "HTML",
    ),
    " · ",
    ctx.h(
      "a",
      {
        href: `/api/jobs/${jobId}/report?format=pdf`,
        download: "",
        class: "report-link",
        "data-format": "pdf",
      },
      "PDF",
    ),
  );
}

// ------------------------------------------------------------------------------------
// Observability: singular values and O1..O5, live pose editing in wasm (thesis 4.6)
// ------------------------------------------------------------------------------------

export async function observabilityView(panel, ctx) {
  const obsJobs = ctx
    .jobsOf("observability", ctx.state.arm)
    .concat(ctx.jobsOf("select_poses", ctx.state.arm))
    .filter((j) => j.status === "done" && j.result)
    .sort((a, b) => b.id - a.id);
  const job = obsJobs[0];
  const runs = doneJobs(ctx, "identify");
  const model = job?.result.model ?? armModelName(ctx);
  const info = ctx.wasm.modelInfo(model);
  const params = runs.find((j) => j.result.model === model)?.result.parameters ?? [];
  const arm = ctx.wasm.arm(model, params);
  let poses = [];
  if (ctx.state.arm) {
    const rows = await ctx.measurementsOf(ctx.state.campaign, ctx.state.arm);
    const p = posesOf(rows, info, "identification");
    poses = p.list.map((g) => ({ label: g.pose, q: g.q }));
  }
  if (!poses.length && job)
    poses = job.result.current.poses_deg.map((q, i) => ({ label: `P${i + 1}`, q }));
  const kpi = ctx.h("div", { id: "obs-kpi" });
  const sv = chartBox(ctx, "chart-singular-values");
  const editor = ctx.h("div", { class: "poses" });
  const err = ctx.h("div");
  panel.append(
    card(
      ctx,
      `Observability of the ${model} model's ${arm.free_parameters.split(",").length} free parameters`,
      kpi,
      sv,
      ctx.h(
        "p",
        { class: "note" },
        `Computed in the browser by the wasm module at ${params.length ? "the latest identified" : "the nominal"} parameters. O1 (Born-Menq, eq. 4.57) is what the pose selection maximises.`,
      ),
    ),
    ctx.h(
      "div",
      { class: "grid2" },
      card(ctx, "Poses (edit, add, remove: the indices update at once)", editor, err),
      card(
        ctx,
        "Proposed optimal set",
        job ? proposedBox(ctx, job) : ctx.h("p", { class: "note" }, "No proposal yet."),
        runButton(ctx, "Propose a set from the workspace (job)", {
          kind: "select_poses",
          arm: ctx.state.arm ?? undefined,
          model,
          count: Math.max(poses.length, arm.free_parameters.split(",").length),
        }),
      ),
    ),
  );

  const compute = () => {
    err.innerHTML = "";
    const flat = poses.flatMap((p) => p.q);
    let o = null;
    try {
      if (poses.length) o = JSON.parse(arm.observability(new Float64Array(flat)));
    } catch (e) {
      err.append(ctx.errorBox(e));
    }
    const inside = poses.length ? arm.workspace_check(new Float64Array(flat)) : [];
    editor
      .querySelectorAll("tr[data-row]")
      .forEach((tr) => tr.classList.toggle("outside", inside[Number(tr.dataset.row)] === 0));
    kpi.innerHTML = "";
    const col = (name, r) =>
      r
        ? [
            name,
            r.poses ?? "",
            f4(r.indices.o1),
            f4(r.indices.o2),
            f4(r.indices.o3),
            f4(r.indices.o4),
            f4(r.indices.o5),
            `${r.rank ?? ""} / ${r.singular_values.length}`,
          ]
        : [name, "–", "–", "–", "–", "–", "–", "–"];
    const rowsT = [col("edited set", o)];
    if (job) rowsT.push(col("proposed", job.result.proposed));
    if (job?.result.boundary) rowsT.push(col("manual boundary set", job.result.boundary));
    kpi.append(table(ctx, ["set", "poses", "O1", "O2", "O3", "O4", "O5", "rank"], rowsT));
    kpi.dataset.o1 = o ? String(o.indices.o1) : "";
    const L = Math.max(
      o?.singular_values.length ?? 0,
      job?.result.proposed.singular_values.length ?? 0,
    );
    const x = Array.from({ length: L }, (_, i) => i + 1);
    const pad = (a) => x.map((_, i) => (a && a[i] > 0 ? a[i] : null));
    const series = [
      { label: "edited set", y: pad(o?.singular_values), points: true, color: COLORS[0] },
    ];
    if (job)
      series.push({
        label: "proposed",
        y: pad(job.result.proposed.singular_values),
        points: true,
        color: COLORS[2],
      });
    if (job?.result.boundary)
      series.push({
        label: "manual boundary set",
        y: pad(job.result.boundary.singular_values),
        points: true,
        color: COLORS[1],
        dash: [5, 4],
      });
    lineChart(sv, {
      title: "singular values of the error propagation matrix (eq. 4.56)",
      x,
      xLabel: "index",
      yLabel: "singular value (m per rad or m)",
      log: true,
      series,
    });
  };

  const renderEditor = () => {
    editor.innerHTML = "";
    const t = ctx.h(
      "table",
      { id: "pose-editor" },
      ctx.h(
        "tr",
        {},
        ctx.h("th", {}, "pose"),
        info.joints.map((j) => ctx.h("th", {}, `${j} (deg)`)),
        ctx.h("th", {}, ""),
      ),
    );
    poses.forEach((p, i) => {
      const tr = ctx.h("tr", { "data-row": String(i) }, ctx.h("td", {}, p.label));
      p.q.forEach((v, k) => {
        tr.append(
          ctx.h(
            "td",
            {},
            ctx.h("input", {
              type: "number",
              step: "1",
              value: v.toFixed(2),
              "aria-label": `${p.label} ${info.joints[k]} in degrees`,
              oninput: (e) => {
                const n = Number(e.target.value);
                if (Number.isFinite(n)) {
                  p.q[k] = n;
                  compute();
                }
              },
            }),
          ),
        );
      });
      tr.append(
        ctx.h(
          "td",
          {},
          ctx.h(
            "button",
            {
              type: "button",
              class: "secondary",
              "aria-label": `remove ${p.label}`,
              onclick: () => {
                poses.splice(i, 1);
                renderEditor();
                compute();
              },
            },
            "remove",
          ),
        ),
      );
      t.append(tr);
    });
    editor.append(
      ctx.h("div", { class: "scroll" }, t),
      ctx.h(
        "div",
        { class: "form-row" },
        ctx.h(
          "button",
          {
            type: "button",
            id: "add-pose",
            onclick: () => {
              poses.push(randomPose(arm, info, poses.length + 1));
              renderEditor();
              compute();
            },
          },
          "Add a pose",
        ),
        ctx.h(
          "span",
          { class: "note" },
          "New poses are drawn at random inside the workspace; poses outside it show in red.",
        ),
      ),
    );
  };
  renderEditor();
  compute();
}

function randomPose(arm, info, n) {
  const w = info.workspace;
  for (let tries = 0; tries < 1000; tries++) {
    const q = w
      ? [w.phi0_deg, w.phi1_deg, w.phi4_deg].map(([a, b]) => a + Math.random() * (b - a))
      : info.joints.map(() => -170 + Math.random() * 340);
    if (arm.workspace_check(new Float64Array(q))[0] === 1) return { label: `N${n}`, q };
  }
  return { label: `N${n}`, q: info.joints.map(() => 0) };
}

function proposedBox(ctx, job) {
  const r = job.result;
  return ctx.h(
    "div",
    {},
    ctx.h(
      "p",
      { class: "note" },
      `Job #${job.id}: ${r.proposed.poses_deg.length} poses chosen from ${r.candidates} ${r.boundary ? "workspace grid candidates" : "of the campaign's own poses (a serial robot has no workspace model here)"} (exchange algorithm, ${r.proposed_exchanges} exchanges, at least ${r.min_distance_mm} mm apart).`,
    ),
    table(
      ctx,
      ["#", "joints (deg)"],
      r.proposed.poses_deg.map((q, i) => [i + 1, q.map((v) => v.toFixed(1)).join(", ")]),
    ),
  );
}

// ------------------------------------------------------------------------------------
// Diagnosis: what the model still misses
// ------------------------------------------------------------------------------------

export async function diagnosisView(panel, ctx) {
  const jobs = doneJobs(ctx, "diagnose");
  // Another campaign an effect must also improve (its base frame re-registered).
  const others = (ctx.state.campaigns || []).filter(
    (c) => c.id !== ctx.state.campaign.id && c.row_count > 0,
  );
  const validateSel = ctx.h(
    "select",
    { id: "diag-validate" },
    ctx.h("option", { value: "" }, "none"),
    others.map((c) => ctx.h("option", { value: c.id }, c.name)),
  );
  const body = { kind: "diagnose", arm: ctx.state.arm ?? undefined };
  const sameSetup = ctx.h("input", { type: "checkbox", id: "diag-validate-same-setup" });
  // Empty: the model's encoder noise, tested on the cycles; else one value per joint or one
  // for all, 0 for exact readings (the server names a wrong value).
  const encoder = ctx.h("input", {
    type: "text",
    id: "diag-encoder-noise",
    placeholder: "the model's",
    size: 14,
  });
  const sync = () => {
    body.validate = validateSel.value ? Number(validateSel.value) : undefined;
    sameSetup.disabled = !validateSel.value;
    body.validate_same_setup = validateSel.value && sameSetup.checked ? true : undefined;
    const e = encoder.value.trim();
    body.encoder_noise_deg = e ? e.split(",").map((x) => Number(x.trim())) : undefined;
  };
  sync();
  validateSel.addEventListener("change", sync);
  sameSetup.addEventListener("change", sync);
  encoder.addEventListener("input", sync);
  panel.append(
    card(
      ctx,
      "Diagnosis",
      ctx.h(
        "p",
        { class: "note" },
        "Finds structure in the residual, traces it to an effect the model lacks (gravity, transmission error, backlash, drift, …), adds it only when it predicts held-out poses better, and reports the error before and after. With a validation campaign (the robot measured elsewhere, its base frame re-registered; or in the same setup, another region of the workspace), an effect is kept only when it also lowers the error there.",
      ),
      ctx.h(
        "div",
        { class: "form-row" },
        ctx.h("label", {}, "Validate on ", validateSel),
        ctx.h("label", {}, sameSetup, " measured in this campaign's setup (no re-registration)"),
        ctx.h("label", {}, "Encoder noise (deg) ", encoder),
      ),
      runButton(ctx, jobs.length ? "Run the diagnosis again" : "Run the diagnosis", body),
    ),
  );
  if (!jobs.length) return;
  const j = jobs[0];
  const r = j.result;
  const kpi = ctx.h(
    "div",
    { class: "kpi", id: "diag-kpi" },
    ctx.h(
      "div",
      {},
      "effects added",
      ctx.h("b", {}, r.effects.length ? r.effects.join(", ") : "none"),
    ),
    ctx.h(
      "div",
      {},
      "reference AP mean",
      ctx.h(
        "b",
        {},
        `${f4(r.before.reference.ap_mean_mm)} → ${f4(r.after.reference.ap_mean_mm)} mm`,
      ),
      r.expected_ap_mm == null
        ? ""
        : `a right model gives about ${f4(r.expected_ap_mm)} mm here (its parameters' uncertainty and the noise)`,
    ),
    ctx.h(
      "div",
      {},
      "CMM noise",
      ctx.h("b", {}, `${f4(r.cmm_noise_mm)} mm`),
      `${r.noise_source} [${r.noise_floor_source ?? "cycles"}]`,
    ),
    ctx.h(
      "div",
      { id: "diag-encoder" },
      "encoder noise",
      ctx.h("b", {}, `${(r.encoder_noise_deg ?? []).map((v) => v.toFixed(4)).join(", ")} deg`),
      {
        model: "the model's",
        option: "given",
        cycles: "the model's, scaled down to what the repeated cycles support",
      }[r.encoder_noise_source ?? "model"],
    ),
    ctx.h(
      "div",
      {},
      "unexplained structure",
      ctx.h(
        "b",
        { class: r.unexplained ? "status-failed" : "ok" },
        r.unexplained ? `yes (${r.unexplained_poses.length} poses)` : "none",
      ),
      `residual p = ${f4(r.residual_p_value)}`,
      r.cycle_trend_p_value == null
        ? ""
        : `, cycles' creep in time p = ${f4(r.cycle_trend_p_value)}`,
      r.reference_p_value == null ? "" : `, reference poses p = ${f4(r.reference_p_value)}`,
    ),
  );
  const bars = chartBox(ctx, "chart-diag-bars");
  const v = r.validation;
  const validation = v
    ? ctx.h(
        "p",
        { class: "note", id: "diag-validation" },
        `Validation on ${v.file} (${v.poses} poses, ${v.rebased === false ? "same setup, base frame as fitted" : "base frame re-registered"}): mean ${f4(v.before.mean_mm)} → ${f4(v.after.mean_mm)} mm, RMS ${f4(v.before.rms_mm)} → ${f4(v.after.rms_mm)} mm; an effect was kept only when it lowered it.`,
      )
    : null;
  panel.append(
    card(
      ctx,
      `Job #${j.id}: error before and after`,
      kpi,
      validation,
      bars,
      exportLinks(ctx, j.id, r.parameters),
    ),
  );
  const cats = [
    "identification RMS",
    "held-out RMS (CV by pose)",
    "reference AP mean",
    "reference AP max",
  ];
  const vals = (b) => [
    b.identification.rms_mm,
    b.heldout?.rms_mm,
    b.reference.ap_mean_mm,
    b.reference.ap_max_mm,
  ];
  barChart(bars, {
    title: "error of the model without and with the added effects",
    categories: cats,
    yLabel: "mm",
    groups: [
      { label: "before: identified, no effects", values: vals(r.before), color: COLORS[4] },
      {
        label: `after: + ${r.effects.join(", ") || "nothing"}`,
        values: vals(r.after),
        color: COLORS[2],
      },
    ],
  });
  if (r.steps.length) {
    const rivals = (s) =>
      s.ambiguous
        ? `ambiguous: ${s.rivals.map((v) => `${v.effect}${v.alongside ? " beside it" : ""} (${f4(v.heldout_rms_mm)} mm${v.passes ? "" : ", fails a test"})`).join(", ")}`
        : "–";
    const ambiguous = r.steps.filter((s) => s.ambiguous).length;
    const closing = r.steps.filter((s) => s.closes).length;
    panel.append(
      card(
        ctx,
        "Effects added, in order",
        table(
          ctx,
          [
            "effect",
            "params",
            "ΔBIC",
            "F-test p",
            "sign-test p",
            "held-out gain",
            "improved poses",
            "held-out RMS (mm)",
            ...(r.validation ? ["validation RMS (mm)"] : []),
            "rivals within the CV scatter",
          ],
          r.steps.map((s) => [
            s.together_with
              ? `${s.effect} (together with ${s.together_with})`
              : s.closes
                ? `${s.effect} (closes the model)`
                : s.replaces
                  ? `${s.effect} (in place of ${s.replaces})`
                  : s.reordered
                    ? `${s.effect} (order${s.orders && s.orders.length > 1 ? "s" : ""} ${(s.orders || []).join("+")}, changed after the selection)`
                    : s.effect,
            s.params,
            s.evidence.delta_bic.toFixed(1),
            s.replaces ? "–" : s.evidence.p_value.toExponential(2),
            s.evidence.sign_p_value.toExponential(2),
            `${(100 * s.evidence.heldout_gain).toFixed(1)} %`,
            `${s.evidence.improved_poses} / ${s.evidence.active_poses}`,
            f4(s.heldout_rms_mm),
            ...(r.validation ? [f4(s.validation_rms_mm)] : []),
            rivals(s),
          ]),
        ),
        ambiguous
          ? ctx.h(
              "p",
              { class: "note", id: "diag-ambiguous" },
              `${ambiguous} step(s) ambiguous: another effect predicts the held-out poses as well, within the cross-validation's scatter; the data cannot tell them apart, and among those that pass every test (in a step that closes the model: among those that close it) the one with the lowest BIC was kept.`,
            )
          : null,
        r.steps.some((s) => s.reordered)
          ? ctx.h(
              "div",
              { class: "note", id: "diag-reordered" },
              ctx.h(
                "p",
                {},
                "The harmonic orders of each transmission error kept were chosen again once the selection was done:",
              ),
              ctx.h(
                "ul",
                {},
                ...r.steps
                  .filter((s) => s.reordered)
                  .map((s) => ctx.h("li", {}, `${s.effect}: ${reorderedLabel(s.reordered)}`)),
              ),
            )
          : null,
        (r.exchanges || []).length
          ? ctx.h(
              "div",
              { class: "note", id: "diag-exchanges" },
              ctx.h(
                "p",
                {},
                "After the selection, a model with no more parameters that fits better by the BIC and predicts the held-out poses better took the place of the one kept:",
              ),
              ctx.h("ul", {}, ...r.exchanges.map((x) => ctx.h("li", {}, exchangeLabel(x)))),
            )
          : null,
        closing
          ? ctx.h(
              "p",
              { class: "note", id: "diag-closing" },
              `${closing} effect(s) kept because the model then leaves nothing unexplained (against the noise floor the selection started from), although alone they fail a test of a step (breadth, sign, or, for two added together, any): once the residual is down to the noise there is no local distortion left for them to fit.`,
            )
          : null,
      ),
    );
  }
  // Residual against each candidate's regressor, before and after.
  const unexplained = new Set((r.unexplained_poses || []).map((p) => p.pose ?? p));
  const grid = ctx.h("div", { class: "grid2", id: "diag-evidence" });
  panel.append(
    card(
      ctx,
      "Residual against each candidate regressor",
      ctx.h(
        "p",
        { class: "note" },
        "Each point is an identification pose: the residual projected on the direction the effect would move the TCP, before (red) and after (green) the added effects. Structure that the after-points lose was explained; unexplained poses are listed below.",
      ),
      grid,
    ),
  );
  r.evidence.forEach((e, i) => {
    const el = chartBox(ctx, `chart-evidence-${i}`);
    const added = r.effects.includes(e.effect);
    grid.append(ctx.h("div", {}, el));
    scatterChart(el, {
      title: `${e.effect}${added ? " (added)" : ""}`,
      xLabel: e.regressor,
      yLabel: "residual (mm)",
      height: 220,
      series: [
        {
          label: "before",
          x: e.points.map((p) => p.x),
          y: e.points.map((p) => p.before_mm),
          color: COLORS[4],
          size: 5,
        },
        {
          label: "after",
          x: e.points.map((p) => p.x),
          y: e.points.map((p) => p.after_mm),
          color: COLORS[2],
          size: 5,
        },
        ...(unexplained.size
          ? [
              {
                label: "unexplained poses (after)",
                x: e.points.filter((p) => unexplained.has(p.pose)).map((p) => p.x),
                y: e.points.filter((p) => unexplained.has(p.pose)).map((p) => p.after_mm),
                color: "#ff9800",
                size: 10,
              },
            ]
          : []),
      ],
    });
  });
  const cands = r.candidates.map((c) => [
    c.effect,
    c.applicable ? "yes" : `no: ${c.reason}`,
    c.best_delta_bic != null ? c.best_delta_bic.toFixed(1) : "–",
    c.added ? "added" : "",
  ]);
  panel.append(
    card(ctx, "All candidates", table(ctx, ["effect", "applicable", "best ΔBIC", ""], cands)),
  );
  if (r.unexplained_poses?.length) {
    panel.append(
      card(
        ctx,
        "Unexplained poses",
        table(
          ctx,
          Object.keys(r.unexplained_poses[0]),
          r.unexplained_poses.map((p) =>
            Object.values(p).map((v) => (typeof v === "number" ? f4(v) : String(v))),
          ),
        ),
        null,
      ),
    );
  }
}

// ------------------------------------------------------------------------------------
// Stiffness (thesis Figures 5-23, 5-24) and self-calibration (Figures 6-16, 6-17)
// ------------------------------------------------------------------------------------

export async function stiffnessView(panel, ctx) {
  panel.append(
    ctx.h(
      "p",
      { class: "note" },
      "The PARAGRIP arm's stiffness model (extended Matrix Structure Analysis, thesis section 5 and Table 9-4): the sag under self-weight over the workspace, the modelled load cases beside the thesis' measured ones, and which components make the arm compliant.",
    ),
  );
  const titles = {
    gravity_map: "Gravity sag over the workspace (thesis Figure 5-24, section 5.5)",
    loadcases: "Load cases of Table 9-6: measured, modelled here and in the thesis",
    influence: "Stiffness contributions of the components (thesis Figure 5-23, eq. 5.57)",
    stiffness_identify: "Stiffness values identified from the load tests (thesis 5.4.1, eq. 5.56)",
    verification:
      "Verification cases of Table 9-7 (section 5.4.2): the displacement to measure at each position and load",
  };
  // The verification cases are `loadcases` jobs with `verification: true`.
  const cards = [
    ["gravity_map", "gravity_map", {}],
    ["loadcases", "loadcases", {}],
    ["verification", "loadcases", { verification: true }],
    ["influence", "influence", {}],
    ["stiffness_identify", "stiffness_identify", { cross_validate: true }],
  ];
  for (const [key, kind, extra] of cards) {
    const info = kindInfo(ctx, kind);
    const jobs = doneJobs(ctx, kind).filter(
      (j) =>
        kind !== "loadcases" || Boolean(j.params?.verification) === Boolean(extra.verification),
    );
    const body = card(
      ctx,
      titles[key],
      runButton(ctx, jobs.length ? "Run again" : "Run", { kind, ...extra }),
    );
    if (key === "verification") body.append(measuredInput(ctx));
    if (key === "stiffness_identify") body.append(loadTestsInput(ctx));
    if (!info) body.append(notRunHere(ctx, kind));
    panel.append(body);
    if (jobs.length) {
      try {
        drawStiffness(ctx, body, key, jobs[0]);
      } catch (e) {
        body.append(ctx.errorBox(e));
      }
    }
  }
}

// Leave-one-out of the stiffness identification: each test beside its in-sample fit and its
// prediction from the values identified on the other tests.
function crossValidationTable(ctx, r, cv) {
  const mm3 = (v) => (v == null ? "-" : v.toFixed(3));
  const summary =
    cv.predicted > 0
      ? `Out of sample, ${cv.predicted} of ${cv.cases.length} tests: R (eq. 5.56) ${cv.residual.toFixed(4)} against ${r.residual_after.toFixed(4)} in sample; |deviation| mean ${mm3(cv.mean_deviation_mm)} mm, largest ${mm3(cv.max_deviation_mm)} mm.`
      : "No test could be predicted from the others.";
  return [
    ctx.h("h4", {}, "Each test predicted from the values identified on the others"),
    table(
      ctx,
      ["test", "measured mm", "fitted mm", "predicted mm", "deviation mm", "note"],
      cv.cases.map((h, i) => [
        String(h.case),
        mm3(h.measured_mm),
        mm3(r.cases[i].after_mm),
        mm3(h.predicted_mm),
        h.predicted_mm == null ? "-" : mm3(h.predicted_mm - h.measured_mm),
        h.not_predicted ?? "",
      ]),
    ),
    ctx.h("p", { class: "note", id: "stiffness-cross-validation" }, summary),
  ];
}

// A file input that runs a job on the chosen file: `body(file, text)` gives the job's body,
// or throws to show why the file cannot be sent.
function fileJobInput(ctx, { id, accept, label, body }) {
  const out = ctx.h("div", { class: "job-progress" });
  const input = ctx.h("input", { type: "file", id, accept });
  const btn = ctx.h("button", { type: "button", class: "secondary", hidden: true }, "");
  input.addEventListener("change", async () => {
    const file = input.files[0];
    if (!file) return;
    out.innerHTML = "";
    const text = await file.text();
    input.value = "";
    let job;
    try {
      job = body(file, text);
    } catch (e) {
      out.append(ctx.errorBox(e));
      return;
    }
    await runJobInto(ctx, out, btn, job);
  });
  return ctx.h("div", { class: "form-row" }, ctx.h("label", { for: id }, label), input, out);
}

// A lab's own load tests (the JSON list of paracal stiffness identify --cases): the
// stiffness_identify job fits the default values to them, with its leave-one-out. The server
// checks every field and names the one that is wrong.
function loadTestsInput(ctx) {
  return fileJobInput(ctx, {
    id: "identify-load-tests",
    accept: ".json,application/json",
    label: "Identify from your load tests (JSON, as paracal stiffness identify --cases) ",
    body: (file, text) => {
      let cases;
      try {
        cases = JSON.parse(text);
      } catch (e) {
        throw new Error(`${file.name}: not JSON (${e.message})`);
      }
      return { kind: "stiffness_identify", cases, cross_validate: true };
    },
  });
}

// A lab's own measurements of the verification cases (CSV: case, dx_mm, dy_mm, dz_mm): the
// loadcases job compares them with the model by the statistics of Table 5-2.
function measuredInput(ctx) {
  return fileJobInput(ctx, {
    id: "verification-measured",
    accept: ".csv,text/csv",
    label: "Compare with your measurements (CSV: case, dx_mm, dy_mm, dz_mm) ",
    body: (_file, measured) => ({ kind: "loadcases", verification: true, measured }),
  });
}

// Points coloured by a value on a blue-to-red scale, drawn in uPlot's hook on its axes.
function heatScatter(ctx, el, spec) {
  const pts = spec.x
    .map((x, i) => ({ x, y: spec.y[i], v: spec.v[i] }))
    .filter((p) => [p.x, p.y, p.v].every(Number.isFinite));
  pts.sort((a, b) => a.x - b.x);
  const lo = Math.min(...pts.map((p) => p.v)),
    hi = Math.max(...pts.map((p) => p.v));
  const color = (v) => {
    const t = hi > lo ? (v - lo) / (hi - lo) : 0.5;
    return `hsl(${Math.round(240 * (1 - t))}, 80%, 45%)`;
  };
  let last = -Infinity;
  const xs = pts.map((p) => {
    const x = p.x <= last ? last + 1e-9 : p.x;
    last = x;
    return x;
  });
  return lineChart(el, {
    title: spec.title,
    x: xs,
    xLabel: spec.xLabel,
    yLabel: spec.yLabel,
    height: spec.height || 320,
    series: [
      {
        label: `${spec.vLabel}: blue ${lo.toFixed(3)} … red ${hi.toFixed(3)}`,
        y: pts.map((p) => p.y),
        line: false,
        points: false,
        color: "#888",
      },
    ],
    after: (u) => {
      const c = u.ctx;
      c.save();
      pts.forEach((p, i) => {
        c.fillStyle = color(p.v);
        c.beginPath();
        c.arc(
          u.valToPos(xs[i], "x", true),
          u.valToPos(p.y, "y", true),
          3.5 * devicePixelRatio,
          0,
          7,
        );
        c.fill();
      });
      c.restore();
      el.dataset.drawn = String(pts.length);
    },
  });
}

// The note of a view whose job kind this server does not list (GET /api/job_kinds).
function notRunHere(ctx, kind) {
  return ctx.h("p", { class: "note" }, `This server does not run ${kind} jobs.`);
}

// A row of key figures, each [label, value, note]: the label above, the value in bold, the
// note (optional) below.
function kpis(ctx, items) {
  return ctx.h(
    "div",
    { class: "kpi" },
    items.map(([label, value, note]) => ctx.h("div", {}, label, ctx.h("b", {}, value), note)),
  );
}

function drawStiffness(ctx, box, kind, job) {
  const r = job.result;
  if (kind === "gravity_map") {
    const poses = r.poses.filter((p) => p.valid);
    const stat = (s) => (s ? `${f3(s.min)} … ${f3(s.max)}` : "–");
    box.append(
      kpis(ctx, [
        [
          "vertical sag",
          `${stat(r.vertical_mm)} mm`,
          `mean ${f3(r.vertical_mm?.mean)} (thesis 0.15 … 1.28, mean 0.63)`,
        ],
        [
          "horizontal sag",
          `${stat(r.horizontal_mm)} mm`,
          `mean ${f3(r.horizontal_mm?.mean)} (thesis 0.01 … 1.20, mean 0.25)`,
        ],
        ["poses", String(r.valid_poses), `${r.invalid_poses} invalid, grid ${r.grid} per joint`],
      ]),
    );
    const map = chartBox(ctx, "chart-gravity-map");
    const el1 = chartBox(ctx, "chart-gravity-vertical");
    const el2 = chartBox(ctx, "chart-gravity-horizontal");
    box.append(map, ctx.h("div", { class: "grid2" }, el1, el2));
    const reach = poses.map((p) => Math.hypot(p.tcp_mm[0], p.tcp_mm[1]));
    heatScatter(ctx, map, {
      title: "vertical sag over the arm plane (all phi0)",
      x: reach,
      y: poses.map((p) => p.tcp_mm[2]),
      v: poses.map((p) => p.vertical_mm),
      xLabel: "TCP distance from the main axis (mm)",
      yLabel: "TCP z (mm)",
      vLabel: "vertical sag (mm)",
    });
    scatterChart(el1, {
      title: "vertical sag against reach",
      xLabel: "TCP distance from the main axis (mm)",
      yLabel: "mm",
      series: [
        {
          label: "vertical sag",
          x: reach,
          y: poses.map((p) => p.vertical_mm),
          color: COLORS[0],
          size: 4,
        },
      ],
    });
    scatterChart(el2, {
      title: "horizontal sag against phi0",
      xLabel: "phi0 (deg)",
      yLabel: "mm",
      series: [
        {
          label: "horizontal sag",
          x: poses.map((p) => p.joints_deg[0]),
          y: poses.map((p) => p.horizontal_mm),
          color: COLORS[1],
          size: 4,
        },
      ],
    });
    const bad = r.poses.filter((p) => !p.valid).slice(0, 10);
    if (bad.length)
      box.append(
        ctx.h(
          "p",
          { class: "note" },
          `Invalid poses (first ${bad.length}): ${bad.map((p) => `${p.joints_deg.map((v) => v.toFixed(0)).join("/")}: ${p.reason}`).join("; ")}`,
        ),
      );
  } else if (kind === "loadcases") {
    const el = chartBox(ctx, "chart-loadcases");
    box.append(el);
    const cats = r.cases.map((c) => `case ${c.case}`);
    barChart(el, {
      title: "TCP displacement along the load (mm)",
      categories: cats,
      yLabel: "mm",
      groups: [
        { label: "measured (thesis)", values: r.cases.map((c) => c.measured_mm), color: COLORS[6] },
        { label: "modelled here", values: r.cases.map((c) => c.modelled_mm), color: COLORS[0] },
        {
          label: "modelled in the thesis",
          values: r.cases.map((c) => c.thesis_modelled_mm),
          color: COLORS[1],
        },
      ],
    });
    box.append(
      table(
        ctx,
        [
          "case",
          "joints (deg)",
          "load (N)",
          "axis",
          "measured (mm)",
          "modelled (mm)",
          "thesis model (mm)",
        ],
        r.cases.map((c) => [
          c.case,
          c.joints_deg.map((v) => v.toFixed(0)).join(", "),
          c.force_n.map((v) => v.toFixed(0)).join(", "),
          c.axis,
          f3(c.measured_mm),
          f3(c.modelled_mm),
          f3(c.thesis_modelled_mm),
        ]),
      ),
      ctx.h(
        "p",
        { class: "note" },
        `Residual ${f4(r.residual)} here, ${f4(r.thesis_residual)} for the thesis' model.`,
      ),
    );
  } else if (kind === "verification") {
    const el = chartBox(ctx, "chart-verification");
    box.append(el);
    const m = r.measured;
    const measuredAlong = (c) => {
      const x = m?.cases.find((d) => d.case === c.case);
      return x ? x.measured_mm["xyz".indexOf(c.axis)] : null;
    };
    barChart(el, {
      title: "TCP displacement along the load (mm)",
      categories: r.cases.map((c) => `${c.position}${c.axis}`),
      yLabel: "mm",
      groups: [
        { label: "modelled here", values: r.cases.map((c) => c.along_load_mm), color: COLORS[0] },
        ...(m
          ? [{ label: "measured by the lab", values: r.cases.map(measuredAlong), color: COLORS[6] }]
          : []),
      ],
    });
    if (m) {
      const f3s = (a) => a.map((v) => v.toFixed(3));
      box.append(
        ctx.h("h3", {}, `Measured against modelled: ${m.cases.length} cases (thesis Table 5-2)`),
        table(
          ctx,
          ["", "|Δx| (mm)", "|Δy| (mm)", "|Δz| (mm)", "|Δr| (mm)"],
          [
            ["minimum, this lab", ...f3s(m.stats.min_mm)],
            ["minimum, thesis", ...f3s(m.thesis.min_mm)],
            ["mean, this lab", ...f3s(m.stats.mean_mm)],
            ["mean, thesis", ...f3s(m.thesis.mean_mm)],
            ["maximum, this lab", ...f3s(m.stats.max_mm)],
            ["maximum, thesis", ...f3s(m.thesis.max_mm)],
          ],
        ),
        ctx.h(
          "p",
          { class: "note", id: "verification-share" },
          `Mean deviation ${m.stats.mean_mm[3].toFixed(3)} mm, ${(100 * m.mean_deviation_share).toFixed(0)} % of the mean measured displacement ${m.mean_measured_mm.toFixed(3)} mm (thesis: 0.13 mm, 10 %).`,
        ),
        table(
          ctx,
          ["case", "load", "measured x, y, z (mm)", "deviation x, y, z (mm)", "|Δr| (mm)"],
          m.cases.map((c) => [
            c.case,
            `${c.position}${c.axis}`,
            c.measured_mm.map(f3).join(", "),
            c.deviation_mm.map(f3).join(", "),
            f3(c.deviation_norm_mm),
          ]),
        ),
      );
    }
    box.append(
      table(
        ctx,
        [
          "case",
          "position",
          "joints (deg)",
          "load",
          "displacement x, y, z (mm)",
          "along the load (mm)",
        ],
        r.cases.map((c) => [
          c.case,
          c.position,
          c.joints_deg.map((v) => v.toFixed(2)).join(", "),
          `${c.axis} ${c.force_n.reduce((a, b) => a + b, 0).toFixed(2)} N`,
          c.modelled_mm.map((v) => f3(v)).join(", "),
          f3(c.along_load_mm),
        ]),
      ),
      ...r.notes.map((n) => ctx.h("p", { class: "note" }, n)),
    );
  } else if (kind === "stiffness_identify") {
    const cv = r.cross_validation;
    const el = chartBox(ctx, "chart-stiffness-identify");
    box.append(el);
    barChart(el, {
      title: "displacement along the load, before and after the identification (mm)",
      categories: r.cases.map((c) => `test ${c.case}`),
      yLabel: "mm",
      groups: [
        { label: "measured", values: r.cases.map((c) => c.measured_mm), color: COLORS[6] },
        { label: "model before", values: r.cases.map((c) => c.before_mm), color: COLORS[1] },
        { label: "model after", values: r.cases.map((c) => c.after_mm), color: COLORS[0] },
        ...(cv
          ? [
              {
                label: "predicted from the other tests",
                values: cv.cases.map((h) => h.predicted_mm),
                color: COLORS[3],
              },
            ]
          : []),
      ],
    });
    box.append(
      table(
        ctx,
        ["value", "before", "identified", "change", "unit"],
        r.values.map((p) => [
          p.name,
          p.start.toExponential(4),
          p.identified.toExponential(4),
          `${(100 * (p.identified / p.start - 1)).toFixed(1)} %`,
          p.unit,
        ]),
      ),
      ctx.h(
        "p",
        { class: "note" },
        `Residual R (eq. 5.56) ${f4(r.residual_before)} before, ${f4(r.residual_after)} after, ${r.iterations} Nelder-Mead iterations, on ${r.source === "given" ? "the load tests sent with the job" : "the eight load cases of Table 9-6"}. Load tests of another arm: the job's "cases" parameter or paracal stiffness identify --cases FILE.`,
      ),
    );
    if (r.warnings?.length)
      box.append(
        ctx.h("p", { class: "note", id: "stiffness-identify-warnings" }, r.warnings.join("; ")),
      );
    if (cv) box.append(...crossValidationTable(ctx, r, cv));
  } else {
    const grid = ctx.h("div", { class: "grid2" });
    box.append(
      ctx.h(
        "p",
        { class: "note" },
        `${r.samples} random poses and loads of ${r.force_n} N per variant; each component alone compliant, its share of the TCP (or object) displacement.`,
      ),
      grid,
    );
    r.variants.forEach((v, i) => {
      const g = chartBox(ctx, `chart-influence-${i}`);
      const c = chartBox(ctx, `chart-influence-components-${i}`);
      grid.append(ctx.h("div", {}, g, c));
      const thesis = v.groups.some((s) => s.thesis_share != null);
      barChart(g, {
        title: `${v.variant.replace(/_/g, " ")}: share per group`,
        categories: v.groups.map((s) => s.name),
        yLabel: "%",
        groups: [
          { label: "Paracal model", values: v.groups.map((s) => 100 * s.share), color: COLORS[0] },
          ...(thesis
            ? [
                {
                  label: "thesis (section 5.4.3)",
                  values: v.groups.map((s) =>
                    s.thesis_share == null ? null : 100 * s.thesis_share,
                  ),
                  color: COLORS[1],
                },
              ]
            : []),
        ],
      });
      barChart(c, {
        title: `${v.variant.replace(/_/g, " ")}: share per component`,
        categories: v.components.map((s) => s.name),
        yLabel: "%",
        rotate: true,
        height: 300,
        groups: [
          {
            label: "share of the displacement",
            values: v.components.map((s) => 100 * s.share),
            color: COLORS[5],
          },
        ],
      });
    });
  }
}

export async function selfcalView(panel, ctx) {
  panel.append(
    ctx.h(
      "p",
      { class: "note" },
      "Three PARAGRIP arms hold one object at three contact planes; their redundant sensors reveal where they really grasp it (thesis section 6). The identification needs the campaign's self-calibration measurement set (DATA.md, second table); the verification study simulates the thesis' Monte Carlo study on the built-in system.",
    ),
  );
  for (const kind of ["selfcal_identify", "selfcal_simulate"]) {
    const info = kindInfo(ctx, kind);
    const jobs = doneJobs(ctx, kind);
    const title =
      kind === "selfcal_simulate"
        ? "Verification study: Monte Carlo (thesis Figures 6-16, 6-17, Table 6-3)"
        : "Identified grasp points and wrist-joint offsets";
    const body = card(
      ctx,
      title,
      runButton(
        ctx,
        jobs.length ? "Run again" : "Run",
        kind === "selfcal_simulate" ? { kind, trials: 200 } : { kind },
      ),
    );
    if (!info) body.append(notRunHere(ctx, kind));
    panel.append(body);
    if (jobs.length) {
      try {
        drawSelfcal(ctx, body, kind, jobs[0]);
      } catch (e) {
        body.append(ctx.errorBox(e));
      }
    }
  }
}

function accuracyTriple(ctx, el, acc, title) {
  const cats = ["AP mean (mm)", "AP max (mm)", "AO mean (deg)", "AO max (deg)"];
  const val = (a) =>
    a ? [a.ap_mean_mm, a.ap_max_mm, a.ao_mean_deg, a.ao_max_deg] : [null, null, null, null];
  barChart(el, {
    title,
    categories: cats,
    yLabel: "mm or deg (log scale)",
    log: true,
    groups: [
      { label: "nominal arms and grasp points", values: val(acc.nominal), color: COLORS[4] },
      {
        label: "before: calibrated arms, nominal grasp points",
        values: val(acc.before),
        color: COLORS[1],
      },
      { label: "after: self-calibrated", values: val(acc.after), color: COLORS[2] },
    ],
  });
}

// The object with its contact planes and the grasp points, in 3D (object frame, mm); the
// shift from nominal to identified magnified.
function objectScene(ctx, el, object, grasps, magnify) {
  const [sx, sy, sz] = object.size_mm.map((v) => v / 2);
  const corners = [];
  for (const x of [-sx, sx])
    for (const y of [-sy, sy]) for (const z of [-sz, sz]) corners.push([x, y, z]);
  const edges = [
    [0, 1],
    [2, 3],
    [4, 5],
    [6, 7],
    [0, 2],
    [1, 3],
    [4, 6],
    [5, 7],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
  ];
  const figures = [{ points: corners, segments: edges, color: 0x667788, opacity: 0.8 }];
  const half = Math.max(20, Math.min(sx, sy, sz) * 0.6);
  object.planes.forEach((p) => {
    const c = p.point_mm,
      u = p.u,
      v = p.v;
    const at = (a, b) => [0, 1, 2].map((k) => c[k] + a * u[k] + b * v[k]);
    const n = [0, 1, 2].map((k) => c[k] + 40 * p.normal[k]);
    figures.push({
      points: [at(-half, -half), at(half, -half), at(half, half), at(-half, half), c, n],
      segments: [
        [0, 1],
        [1, 2],
        [2, 3],
        [3, 0],
        [4, 5],
      ],
      color: 0x1f6feb,
    });
  });
  return armView(el, {
    label: "the object, its contact planes and the grasp points",
    figures,
    markers: [
      { points: grasps.map((g) => g.nominal), color: 0x888888, size: 9 },
      ...(grasps[0]?.identified
        ? [{ points: grasps.map((g) => g.identified), color: 0x2e7d32, size: 9 }]
        : []),
    ],
    deviations: grasps[0]?.identified
      ? [
          {
            label: "identified − nominal",
            color: 0xc62828,
            from: grasps.map((g) => g.nominal),
            vec: grasps.map((g) => [0, 1, 2].map((k) => g.identified[k] - g.nominal[k])),
          },
        ]
      : [],
    magnify,
  });
}

function drawSelfcal(ctx, box, kind, job) {
  const r = job.result;
  const scene = ctx.h("div", { id: `selfcal-object-${kind}`, class: "view3d" });
  if (kind === "selfcal_identify") {
    box.append(
      kpis(ctx, [
        ["R_sc (eq. 6.34)", r.residual.r_sc.toExponential(3), `${r.poses} poses, ${r.solver}`],
        ["TCP distance RMS", `${f4(r.residual.rms_distance_mm)} mm`],
        ["wrist angle RMS", `${f4(r.residual.rms_alpha_deg)} deg`],
      ]),
    );
    box.append(
      ctx.h(
        "h3",
        {},
        "The object and the grasp points (grey nominal, green identified, red shift × 10)",
      ),
      scene,
    );
    objectScene(
      ctx,
      scene,
      r.object,
      r.arms.map((a) => ({ nominal: a.grasp_nominal_mm, identified: a.grasp_mm })),
      10,
    );
    const dev = chartBox(ctx, "chart-selfcal-grasp");
    const wrist = chartBox(ctx, "chart-selfcal-wrist");
    box.append(ctx.h("div", { class: "grid2" }, dev, wrist));
    const arms = r.arms.map((a) => `arm ${a.arm} (${a.plane})`);
    barChart(dev, {
      title: "grasp point: identified − nominal on the contact plane",
      categories: arms,
      yLabel: "mm",
      groups: [
        {
          label: "u",
          values: r.arms.map((a) => a.surface_mm[0] - a.surface_nominal_mm[0]),
          errors: r.arms.map((a) => a.surface_sd_mm[0]),
          color: COLORS[0],
        },
        {
          label: "v",
          values: r.arms.map((a) => a.surface_mm[1] - a.surface_nominal_mm[1]),
          errors: r.arms.map((a) => a.surface_sd_mm[1]),
          color: COLORS[5],
        },
      ],
    });
    barChart(wrist, {
      title: "wrist-joint offset",
      categories: arms,
      yLabel: "deg",
      groups: [
        {
          label: "offset ± 1 std",
          values: r.arms.map((a) => a.wrist_offset_deg),
          errors: r.arms.map((a) => a.wrist_offset_sd_deg),
          color: COLORS[3],
        },
      ],
    });
    const acc = chartBox(ctx, "chart-selfcal_identify-accuracy");
    box.append(acc);
    accuracyTriple(ctx, acc, r.accuracy, "object accuracy at the reference poses (predicted)");
    box.append(
      table(
        ctx,
        [
          "arm",
          "plane",
          "grasp nominal (mm)",
          "grasp identified (mm)",
          "std (mm)",
          "wrist offset (deg)",
          "min alpha_S (deg)",
        ],
        r.arms.map((a) => [
          a.arm,
          a.plane,
          a.grasp_nominal_mm.map(f3).join(", "),
          a.grasp_mm.map(f3).join(", "),
          a.grasp_sd_mm.map(f4).join(", "),
          `${f4(a.wrist_offset_deg)} ± ${f4(a.wrist_offset_sd_deg)}`,
          f3(a.min_alpha_s_deg),
        ]),
      ),
    );
    if (r.warnings?.length) box.append(ctx.h("p", { class: "note" }, r.warnings.join("; ")));
    return;
  }
  // The verification study.
  const imp = r.improvement;
  box.append(
    kpis(ctx, [
      ["trials", String(r.trials), `${r.failed_trials} failed, ${r.arms} arms, ${r.solver}`],
      [
        "AP mean before → after",
        `${f3(r.accuracy.before.ap_mean_mm)} → ${f3(r.accuracy.after.ap_mean_mm)} mm`,
        `factor ${imp.ap_mean.toFixed(1)}`,
      ],
      [
        "AO mean before → after",
        `${f3(r.accuracy.before.ao_mean_deg)} → ${f3(r.accuracy.after.ao_mean_deg)} deg`,
        `factor ${imp.ao_mean.toFixed(1)}`,
      ],
      ["grasp point deviation left", `${f3(r.grasp_deviation_mm.median)} mm`, "median over trials"],
    ]),
  );
  const acc = chartBox(ctx, "chart-selfcal_simulate-accuracy");
  box.append(acc);
  accuracyTriple(
    ctx,
    acc,
    r.accuracy,
    "object accuracy at the reference poses, mean over trials (Table 6-3)",
  );
  const s = r.samples;
  const clean = (a) => (a || []).filter((v) => v != null && Number.isFinite(v));
  const ap = chartBox(ctx, "chart-selfcal-box-ap");
  const ao = chartBox(ctx, "chart-selfcal-box-ao");
  const gd = chartBox(ctx, "chart-selfcal-box-grasp");
  box.append(ctx.h("div", { class: "grid2" }, ap, ao), gd);
  const cases = ["nominal", "before", "after"];
  const colors = [COLORS[4], COLORS[1], COLORS[2]];
  boxChart(ap, {
    title: "position accuracy AP mean per trial (Figure 6-16)",
    categories: cases,
    samples: [clean(s.nominal_ap_mean_mm), clean(s.before_ap_mean_mm), clean(s.after_ap_mean_mm)],
    yLabel: "mm",
    colors,
  });
  boxChart(ao, {
    title: "orientation accuracy AO mean per trial (Figure 6-17)",
    categories: cases,
    samples: [
      clean(s.nominal_ao_mean_deg),
      clean(s.before_ao_mean_deg),
      clean(s.after_ao_mean_deg),
    ],
    yLabel: "deg",
    colors,
  });
  boxChart(gd, {
    title: "remaining deviation after self-calibration",
    categories: ["grasp point (mm)", "wrist offset (deg)"],
    samples: [clean(s.grasp_deviation_mm), clean(s.wrist_deviation_deg)],
    yLabel: "mm or deg",
    colors: [COLORS[0], COLORS[3]],
    height: 240,
  });
  box.append(ctx.h("h3", {}, "The simulated system's object and nominal grasp points"), scene);
  objectScene(
    ctx,
    scene,
    r.object,
    r.nominal_grasp_mm.map((g) => ({ nominal: g })),
    10,
  );
}
