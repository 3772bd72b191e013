//! The report of a run that a lab files: one self-contained HTML page (no script, no
//! network: styles inline, figures as inline SVG, a Content-Security-Policy that forbids
//! every fetch), for `paracal report` and `GET /api/jobs/{id}/report`; printed to PDF by
//! headless Chromium ([`pdf`]).
//!
//! - [`Run`]: what the page shows, read from a job (`GET /api/jobs/{id}`) or from the JSON
//!   of `identify`, `diagnose` or `evaluate` (a calibration file has its parameters only).
//! - [`html`]: the page. Every number it shows carries its full value in `data-value`
//!   and a `data-field` naming where in the result it comes from, so a test compares the
//!   page with the job's JSON.
//! - `svg.rs`: the figures (bars with whiskers, deviation vectors, residual against
//!   regressor); each drawn mark has `data-mark`.

mod fonts;
mod svg;

use serde_json::Value;

use kinematics::accuracy::{ErrorStats, ReferenceAccuracy};
use kinematics::diagnose::DiagnoseReport;
use kinematics::report::{CalibrationFile, EvaluateReport, IdentifyReport, ParameterReport};

/// Who ran what, when, on which campaign: the job's record, when the report comes from one.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Provenance {
    pub job_id: Option<i64>,
    pub campaign: Option<String>,
    pub created_by: Option<String>,
    pub created_at: Option<String>,
    pub finished_at: Option<String>,
    /// The job's parameters (its request), shown as the options.
    pub options: Option<Value>,
    /// Where the report was read from (a file name), when not a job.
    pub source: Option<String>,
    /// The latest observability job of the same campaign and arm (its id and result):
    /// O1..O5 of the campaign's poses, when one was run.
    pub observability: Option<(i64, kinematics::workflow::ObservabilityReport)>,
}

/// The result the report shows.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Identify(Box<IdentifyReport>),
    Diagnose(Box<DiagnoseReport>),
    Evaluate(Box<EvaluateReport>),
    Calibration(Box<CalibrationFile>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    pub provenance: Provenance,
    pub outcome: Outcome,
}

impl Run {
    /// A job as `GET /api/jobs/{id}` gives it (`id`, `kind`, `params`, `result`, ...), or
    /// the bare JSON of a result or a calibration file.
    pub fn from_json(v: &Value, source: &str) -> Result<Run, String> {
        if let (Some(kind), Some(result)) = (v.get("kind").and_then(Value::as_str), v.get("result"))
        {
            if result.is_null() {
                let status = v
                    .get("status")
                    .and_then(Value::as_str)
                    .unwrap_or("unfinished");
                return Err(format!(
                    "{source}: the job is {status}; it has no result to report"
                ));
            }
            let outcome = outcome_of(Some(kind), result).map_err(|e| format!("{source}: {e}"))?;
            let text = |k: &str| v.get(k).and_then(Value::as_str).map(str::to_string);
            return Ok(Run {
                provenance: Provenance {
                    job_id: v.get("id").and_then(Value::as_i64),
                    campaign: text("campaign"),
                    created_by: text("created_by"),
                    created_at: text("created_at"),
                    finished_at: text("finished_at"),
                    options: v.get("params").cloned(),
                    source: None,
                    observability: None,
                },
                outcome,
            });
        }
        Ok(Run {
            provenance: Provenance {
                source: Some(source.to_string()),
                ..Default::default()
            },
            outcome: outcome_of(None, v).map_err(|e| format!("{source}: {e}"))?,
        })
    }
}

/// The result by the job's kind, or by its fields for a bare file.
fn outcome_of(kind: Option<&str>, v: &Value) -> Result<Outcome, String> {
    let kind = match kind {
        Some(k) => k.to_string(),
        None if v.get("steps").is_some() => "diagnose".into(),
        None if v.get("solver").is_some() => "identify".into(),
        None if v.get("nominal").is_some() => "evaluate".into(),
        None => "calibration".into(),
    };
    let bad = |what: &str, e: serde_json::Error| format!("not {what} result: {e}");
    Ok(match kind.as_str() {
        "identify" => Outcome::Identify(Box::new(
            serde_json::from_value(v.clone()).map_err(|e| bad("an identify", e))?,
        )),
        "diagnose" => Outcome::Diagnose(Box::new(
            serde_json::from_value(v.clone()).map_err(|e| bad("a diagnose", e))?,
        )),
        "evaluate" => Outcome::Evaluate(Box::new(
            serde_json::from_value(v.clone()).map_err(|e| bad("an evaluate", e))?,
        )),
        "calibration" => Outcome::Calibration(Box::new(
            serde_json::from_value(v.clone()).map_err(|e| {
                format!("neither a job, a result of identify, diagnose or evaluate, nor a calibration file: {e}")
            })?,
        )),
        other => {
            return Err(format!(
                "a job of kind {other} has no run report (identify, diagnose, evaluate)"
            ))
        }
    })
}

/// Text safe in HTML.
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A number cell: shown to 4 decimals, its full value and its origin in attributes.
fn num(field: &str, v: f64) -> String {
    format!(
        "<td class=\"num\" data-field=\"{}\" data-value=\"{v}\">{v:.4}</td>",
        esc(field)
    )
}

fn opt_num(field: &str, v: Option<f64>) -> String {
    match v {
        Some(v) => num(field, v),
        None => "<td class=\"num\">–</td>".into(),
    }
}

/// `prefix.key`, or `key` alone at the top of the result.
fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Two accuracy blocks side by side: identification poses and ISO 9283 reference figures.
struct Accuracy<'a> {
    before_label: &'a str,
    after_label: &'a str,
    before_path: &'a str,
    after_path: &'a str,
    ident_before: &'a ErrorStats,
    ident_after: &'a ErrorStats,
    ref_before: &'a ReferenceAccuracy,
    ref_after: &'a ReferenceAccuracy,
}

impl<'a> Accuracy<'a> {
    /// A calibrated model against the nominal one (the `identify` and `evaluate` results:
    /// `nominal` beside the top-level identification and reference figures).
    fn against_nominal(
        after_label: &'a str,
        nominal: &'a kinematics::report::AccuracyBlock,
        identification: &'a ErrorStats,
        reference: &'a ReferenceAccuracy,
    ) -> Self {
        Accuracy {
            before_label: "nominal",
            after_label,
            before_path: "nominal",
            after_path: "",
            ident_before: &nominal.identification,
            ident_after: identification,
            ref_before: &nominal.reference,
            ref_after: reference,
        }
    }
}

fn summary_table(a: &Accuracy) -> String {
    let mut t = format!(
        "<table class=\"summary\"><tr><th></th><th>{}</th><th>{}</th></tr>",
        esc(a.before_label),
        esc(a.after_label)
    );
    let rows: [(&str, &str, f64, f64); 6] = [
        (
            "identification mean, mm",
            "identification.mean_mm",
            a.ident_before.mean_mm,
            a.ident_after.mean_mm,
        ),
        (
            "identification RMS, mm",
            "identification.rms_mm",
            a.ident_before.rms_mm,
            a.ident_after.rms_mm,
        ),
        (
            "identification max, mm",
            "identification.max_mm",
            a.ident_before.max_mm,
            a.ident_after.max_mm,
        ),
        (
            "ISO 9283 AP mean, mm",
            "reference.ap_mean_mm",
            a.ref_before.ap_mean_mm,
            a.ref_after.ap_mean_mm,
        ),
        (
            "ISO 9283 AP max, mm",
            "reference.ap_max_mm",
            a.ref_before.ap_max_mm,
            a.ref_after.ap_max_mm,
        ),
        (
            "ISO 9283 RP mean, mm",
            "reference.rp_mean_mm",
            a.ref_before.rp_mean_mm,
            a.ref_after.rp_mean_mm,
        ),
    ];
    for (label, key, b, af) in rows {
        t.push_str(&format!(
            "<tr><th>{label}</th>{}{}</tr>",
            num(&join(a.before_path, key), b),
            num(&join(a.after_path, key), af)
        ));
    }
    t.push_str("</table>");
    t
}

fn reference_section(a: &Accuracy) -> String {
    if a.ref_after.points.is_empty() {
        return "<p class=\"note\">No reference poses in the campaign: no ISO 9283 accuracy.</p>"
            .into();
    }
    let mut t = format!(
        "<table><tr><th>pose</th><th>cycles</th><th>AP {b}, mm</th><th>AP {a}, mm</th><th>RP {b}, mm</th><th>RP {a}, mm</th></tr>",
        b = esc(a.before_label),
        a = esc(a.after_label)
    );
    for (k, p) in a.ref_after.points.iter().enumerate() {
        let bi = a.ref_before.points.iter().position(|q| q.pose == p.pose);
        let before = bi.map(|i| &a.ref_before.points[i]);
        let bi = bi.unwrap_or(k);
        t.push_str(&format!(
            "<tr><td>{}</td><td class=\"num\">{}</td>{}{}{}{}</tr>",
            esc(&p.pose),
            p.cycles,
            opt_num(
                &join(a.before_path, &format!("reference.points[{bi}].ap_mm")),
                before.map(|q| q.ap_mm)
            ),
            num(
                &join(a.after_path, &format!("reference.points[{k}].ap_mm")),
                p.ap_mm
            ),
            opt_num(
                &join(a.before_path, &format!("reference.points[{bi}].rp_mm")),
                before.map(|q| q.rp_mm)
            ),
            num(
                &join(a.after_path, &format!("reference.points[{k}].rp_mm")),
                p.rp_mm
            ),
        ));
    }
    t.push_str("</table>");
    let labels: Vec<String> = a.ref_after.points.iter().map(|p| p.pose.clone()).collect();
    let before: Vec<Option<f64>> = a
        .ref_after
        .points
        .iter()
        .map(|p| {
            a.ref_before
                .points
                .iter()
                .find(|q| q.pose == p.pose)
                .map(|q| q.ap_mm)
        })
        .collect();
    let after: Vec<Option<f64>> = a.ref_after.points.iter().map(|p| Some(p.ap_mm)).collect();
    let bars = svg::bars(
        "fig-ap",
        "AP per reference pose, mm",
        &labels,
        &[
            svg::Series {
                label: a.before_label,
                values: &before,
                errors: None,
            },
            svg::Series {
                label: a.after_label,
                values: &after,
                errors: None,
            },
        ],
    );
    let vectors = svg::deviations(
        "fig-deviations",
        "deviation of the measured mean from the model, x-y (to scale)",
        &a.ref_after
            .points
            .iter()
            .map(|p| {
                let b = a
                    .ref_before
                    .points
                    .iter()
                    .find(|q| q.pose == p.pose)
                    .map(|q| q.deviation_mm);
                (p.pose.clone(), b, p.deviation_mm)
            })
            .collect::<Vec<_>>(),
        (a.before_label, a.after_label),
    );
    format!("{t}<div class=\"figs\">{bars}{vectors}</div>")
}

fn parameter_section(params: &[ParameterReport], path: &str) -> String {
    let mut t = String::from(
        "<table><tr><th>parameter</th><th>unit</th><th>value</th><th>std</th><th>identified</th></tr>",
    );
    for (k, p) in params.iter().enumerate() {
        t.push_str(&format!(
            "<tr><td>{}</td><td>{}</td>{}{}<td>{}</td></tr>",
            esc(&p.name),
            p.unit.symbol(),
            num(&format!("{path}[{k}].value"), p.value),
            opt_num(&format!("{path}[{k}].std"), p.std),
            if p.free { "free" } else { "fixed" }
        ));
    }
    t.push_str("</table>");
    let mut units: Vec<&str> = Vec::new();
    for p in params {
        if !units.contains(&p.unit.symbol()) {
            units.push(p.unit.symbol());
        }
    }
    let mut figs = String::new();
    for (u, unit) in units.iter().enumerate() {
        let of: Vec<&ParameterReport> =
            params.iter().filter(|p| p.unit.symbol() == *unit).collect();
        let labels: Vec<String> = of.iter().map(|p| p.name.clone()).collect();
        let values: Vec<Option<f64>> = of.iter().map(|p| Some(p.value)).collect();
        let errors: Vec<Option<f64>> = of.iter().map(|p| p.std).collect();
        figs.push_str(&svg::bars(
            &format!("fig-params-{u}"),
            &format!("parameters in {unit}, whiskers ±1 standard deviation"),
            &labels,
            &[svg::Series {
                label: "identified",
                values: &values,
                errors: Some(&errors),
            }],
        ));
    }
    format!("{t}<div class=\"figs\">{figs}</div>")
}

fn list(items: &[String]) -> String {
    if items.is_empty() {
        return "<p class=\"note\">None.</p>".into();
    }
    let mut s = String::from("<ul>");
    for w in items {
        s.push_str(&format!("<li>{}</li>", esc(w)));
    }
    s.push_str("</ul>");
    s
}

fn diagnosis_section(d: &DiagnoseReport) -> String {
    let mut s = format!(
        "<p>Noise floor {} mm ({}); CMM noise {} mm per axis; encoder noise {}; held-out errors by {} ({} folds). \
         Effects kept: <b>{}</b>. Structure left unexplained: <b data-field=\"unexplained\" data-value=\"{}\">{}</b>.</p>",
        d.noise_floor_mm.map_or("unknown".into(), |v| format!("{v:.4}")),
        esc(&d.noise_source),
        d.cmm_noise_mm.map_or("unknown".into(), |v| format!("{v:.4}")),
        esc(&d.encoder_noise_label()),
        esc(&d.folds_by),
        d.folds,
        if d.effects.is_empty() { "none".into() } else { esc(&d.effects.join(", ")) },
        d.unexplained,
        if d.unexplained { "yes" } else { "no" }
    );
    if let (Some(e), Some(p)) = (d.expected_ap_mm, d.reference_p_value) {
        s.push_str(&format!(
            "<p>A right model's ISO 9283 AP mean at these reference poses, from its parameters' \
             uncertainty and the noise: about <span data-field=\"expected_ap_mm\" \
             data-value=\"{e}\">{e:.4}</span> mm; the reference poses against it: p = \
             <span data-field=\"reference_p_value\" data-value=\"{p}\">{p:.1e}</span>.</p>"
        ));
    }
    s.push_str("<table><tr><th>step</th><th>effect</th><th>parameters</th><th>held-out RMS, mm</th><th>ΔBIC</th><th>p (F)</th><th>p (sign)</th><th>breadth</th><th>rivals</th></tr>");
    for (k, st) in d.steps.iter().enumerate() {
        let rivals: Vec<String> = st.rivals.iter().map(|r| r.label()).collect();
        s.push_str(&format!(
            "<tr><td class=\"num\">{}</td><td>{}{}{}</td><td class=\"num\">{}</td>{}{}{}{}{}<td>{}{}</td></tr>",
            k + 1,
            esc(&st.effect),
            st.orders.as_ref().map_or(String::new(), |o| format!(
                " (order{} {})",
                if o.len() == 1 { "" } else { "s" },
                o.iter().map(|h| h.to_string()).collect::<Vec<_>>().join(", ")
            )),
            match (&st.together_with, st.closes) {
                (Some(w), _) => format!(
                    " (together with {}: neither passes alone; the two leave nothing unexplained)",
                    esc(w)
                ),
                (None, true) => " (leaves nothing unexplained; fails the breadth or sign test)".into(),
                (None, false) => String::new(),
            } + &st.replaces.as_ref().map_or(String::new(), |w| format!(
                " (in place of {}: fits better by the BIC and predicts the held-out poses better)",
                esc(w)
            )) + &st.reordered.as_ref().map_or(String::new(), |r| format!(
                " ({})",
                esc(&r.label())
            )),
            st.params,
            num(&format!("steps[{k}].heldout_rms_mm"), st.heldout_rms_mm),
            num(&format!("steps[{k}].evidence.delta_bic"), st.evidence.delta_bic),
            if st.replaces.is_some() {
                "<td class=\"num\">–</td>".to_string()
            } else {
                num(&format!("steps[{k}].evidence.p_value"), st.evidence.p_value)
            },
            num(&format!("steps[{k}].evidence.sign_p_value"), st.evidence.sign_p_value),
            num(&format!("steps[{k}].evidence.breadth"), st.evidence.breadth),
            if st.ambiguous { "<b>ambiguous</b>: " } else { "" },
            esc(&rivals.join(", "))
        ));
    }
    if d.steps.is_empty() {
        s.push_str("<tr><td colspan=\"9\">No effect passed the tests.</td></tr>");
    }
    s.push_str("</table>");
    if !d.exchanges.is_empty() {
        s.push_str("<p>After the selection, a model with no more parameters that fits better by the BIC and predicts the held-out poses better took the place of the one kept:</p><ul>");
        for (k, x) in d.exchanges.iter().enumerate() {
            s.push_str(&format!(
                "<li data-field=\"exchanges[{k}]\">{}</li>",
                esc(&x.label())
            ));
        }
        s.push_str("</ul>");
    }
    if let Some(v) = &d.validation {
        s.push_str(&format!(
            "<p>Validation on {} ({} poses, {}): RMS {:.4} mm geometry alone, {:.4} mm with the effects.</p>",
            esc(&v.file),
            v.poses,
            v.frames(),
            v.before.rms_mm,
            v.after.rms_mm
        ));
    }
    let mut figs = String::new();
    for (k, e) in d.evidence.iter().enumerate() {
        figs.push_str(&svg::scatter(
            &format!("fig-evidence-{k}"),
            &format!(
                "{}: residual along its direction against {}, mm",
                e.effect, e.regressor
            ),
            &e.points
                .iter()
                .map(|p| (p.x, p.before_mm, p.after_mm))
                .collect::<Vec<_>>(),
        ));
    }
    if !figs.is_empty() {
        s.push_str(&format!("<div class=\"figs\">{figs}</div>"));
    }
    s
}

/// O1..O5 (thesis eq. 4.57 and section 4.6) of an observability job's pose sets.
fn indices_table(id: i64, o: &kinematics::workflow::ObservabilityReport) -> String {
    let mut t = format!(
        "<p>Observability indices from job {id} ({} model, parameters {}):</p><table><tr><th>pose set</th><th>poses</th><th>rank</th><th>O1</th><th>O2</th><th>O3</th><th>O4</th><th>O5</th></tr>",
        esc(&o.model),
        esc(&o.current.observability.parameters.join(", "))
    );
    let mut sets = vec![
        (o.source.as_str(), &o.current),
        ("proposed (max O1)", &o.proposed),
    ];
    if let Some(b) = &o.boundary {
        sets.push(("boundary set (manual)", b));
    }
    for (name, set) in sets {
        let i = &set.observability.indices;
        t.push_str(&format!(
            "<tr><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>",
            esc(name),
            set.observability.poses,
            set.observability.rank
        ));
        for v in [i.o1, i.o2, i.o3, i.o4, i.o5] {
            t.push_str(&format!(
                "<td class=\"num\" data-obs-value=\"{v}\">{v:.4e}</td>"
            ));
        }
        t.push_str("</tr>");
    }
    t.push_str("</table>");
    t
}

fn observability_section(
    singular: &[f64],
    job: Option<&(i64, kinematics::workflow::ObservabilityReport)>,
) -> String {
    if singular.is_empty() {
        return String::new();
    }
    let indices = match job {
        Some((id, o)) => indices_table(*id, o),
        None => "<p class=\"note\">No observability job on this campaign's arm: run one for the indices O1..O5 of its poses.</p>".into(),
    };
    let max = singular.iter().cloned().fold(0.0, f64::max);
    let min = singular.iter().cloned().fold(f64::INFINITY, f64::min);
    let n = singular.len() as f64;
    // O1 (Born-Menq, thesis eq. 4.57) is normalised by the pose count, which the report
    // does not carry; the condition number and the product's geometric mean are shown.
    let geo = (singular.iter().map(|s| s.max(1e-300).ln()).sum::<f64>() / n).exp();
    let labels: Vec<String> = (1..=singular.len()).map(|k| format!("σ{k}")).collect();
    let values: Vec<Option<f64>> = singular
        .iter()
        .map(|s| Some(s.max(1e-300).log10()))
        .collect();
    format!(
        "<h2>Observability</h2>{indices}<p>Singular values of the identification Jacobian with unit columns: largest {max:.4e}, smallest {min:.4e}, condition number {:.1}, geometric mean {geo:.4e}.</p><div class=\"figs\">{}</div>",
        max / min.max(1e-300),
        svg::bars("fig-singular", "log10 of the singular values", &labels, &[svg::Series { label: "log10 σ", values: &values, errors: None }])
    )
}

const STYLE: &str = "body{font:14px/1.45 'Paracal Report Sans',system-ui,-apple-system,'Segoe UI',sans-serif;color:#1d2530;max-width:1100px;margin:24px auto;padding:0 16px}\
h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #d5dbe3;padding-bottom:4px}\
table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #d5dbe3;padding:3px 8px;text-align:left;vertical-align:top}\
th{background:#f1f4f8;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums}\
.note{color:#5b6573}.figs{display:flex;flex-wrap:wrap;gap:16px}.figs svg{border:1px solid #e3e7ed;background:#fff}\
dl{display:grid;grid-template-columns:max-content auto;gap:2px 16px}dt{font-weight:600}dd{margin:0}\
@media print{body{margin:0}h2{break-after:avoid}table,svg{break-inside:avoid}}";

/// The page.
pub fn html(run: &Run, generated_at: &str) -> String {
    let p = &run.provenance;
    let (kind, model, arm) = match &run.outcome {
        Outcome::Identify(r) => ("identify", r.model.clone(), r.arm.clone()),
        Outcome::Diagnose(r) => ("diagnose", r.model.clone(), r.arm.clone()),
        Outcome::Evaluate(r) => ("evaluate", r.model.clone(), r.arm.clone()),
        Outcome::Calibration(r) => ("calibration", r.model.clone(), String::new()),
    };
    let title = match p.job_id {
        Some(id) => format!("Paracal run report: job {id} ({kind})"),
        None => format!("Paracal run report: {kind}"),
    };
    let mut meta: Vec<(&str, String)> = Vec::new();
    if let Some(id) = p.job_id {
        meta.push(("job", id.to_string()));
    }
    if let Some(c) = &p.campaign {
        meta.push(("campaign", c.clone()));
    }
    if let Some(s) = &p.source {
        meta.push(("read from", s.clone()));
    }
    if !arm.is_empty() {
        meta.push(("arm", arm));
    }
    meta.push(("model", model));
    if let Outcome::Identify(r) = &run.outcome {
        meta.push(("level", r.level.to_string()));
        if !r.effects.is_empty() {
            meta.push((
                "effects declared",
                r.effects
                    .iter()
                    .map(|e| e.name.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
            ));
        }
    }
    if let Some(b) = &p.created_by {
        meta.push(("run by", b.clone()));
    }
    if let Some(t) = &p.created_at {
        meta.push(("submitted", t.clone()));
    }
    if let Some(t) = &p.finished_at {
        meta.push(("finished", t.clone()));
    }
    meta.push(("report generated", generated_at.to_string()));
    let mut body = format!("<h1>{}</h1><dl>", esc(&title));
    for (k, v) in &meta {
        body.push_str(&format!("<dt>{k}</dt><dd>{}</dd>", esc(v)));
    }
    body.push_str("</dl>");
    if let Some(Value::Object(o)) = &p.options {
        body.push_str("<h2>Options</h2><dl>");
        for (k, v) in o {
            let text = match v {
                Value::Null => continue,
                Value::String(s) => s.clone(),
                // A robot description: its name; the parameters table shows its values.
                Value::Object(m) if m.contains_key("joints") => format!(
                    "{} (robot description, {} joints)",
                    m.get("name").and_then(Value::as_str).unwrap_or("?"),
                    m.get("joints")
                        .and_then(Value::as_array)
                        .map_or(0, Vec::len)
                ),
                other => other.to_string(),
            };
            body.push_str(&format!("<dt>{}</dt><dd>{}</dd>", esc(k), esc(&text)));
        }
        body.push_str("</dl>");
    }
    match &run.outcome {
        Outcome::Identify(r) => {
            let a = Accuracy::against_nominal(
                "identified",
                &r.nominal,
                &r.identification,
                &r.reference,
            );
            push_accuracy(&mut body, &a);
            body.push_str(&format!(
                "<p>Identification residual: R2 {:.4} mm (eq. 4.49), R∞ {:.4} mm (eq. 4.50), σ {:.4} mm per coordinate; solver {}.</p>",
                r.r2_mm, r.rinf_mm, r.sigma_mm, esc(&r.solver.method)
            ));
            body.push_str("<h2>Parameters</h2>");
            body.push_str(&parameter_section(&r.parameters, "parameters"));
            body.push_str(&observability_section(
                &r.singular_values,
                run.provenance.observability.as_ref(),
            ));
            body.push_str("<h2>Warnings</h2>");
            body.push_str(&list(&r.warnings));
        }
        Outcome::Diagnose(r) => {
            let a = Accuracy {
                before_label: "geometry alone",
                after_label: "with the effects",
                before_path: "before",
                after_path: "after",
                ident_before: &r.before.identification,
                ident_after: &r.after.identification,
                ref_before: &r.before.reference,
                ref_after: &r.after.reference,
            };
            push_accuracy(&mut body, &a);
            body.push_str("<h2>Diagnosis</h2>");
            body.push_str(&diagnosis_section(r));
            body.push_str("<h2>Parameters</h2>");
            body.push_str(&parameter_section(&r.parameters, "parameters"));
            body.push_str("<h2>Warnings</h2>");
            body.push_str(&list(&r.warnings));
        }
        Outcome::Evaluate(r) => {
            let a = Accuracy::against_nominal(
                "calibrated",
                &r.nominal,
                &r.identification,
                &r.reference,
            );
            push_accuracy(&mut body, &a);
            body.push_str("<h2>Warnings</h2>");
            body.push_str(&list(&r.warnings));
        }
        Outcome::Calibration(r) => {
            body.push_str("<p class=\"note\">A calibration file holds its parameters only: no accuracy figures.</p><h2>Parameters</h2>");
            body.push_str(&parameter_section(&r.parameters, "parameters"));
        }
    }
    format!(
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">\
<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'; img-src data:; font-src data:\">\
<title>{}</title><style>{}{STYLE}</style></head><body>{body}</body></html>\n",
        esc(&title),
        fonts::faces()
    )
}

fn push_accuracy(body: &mut String, a: &Accuracy) {
    body.push_str("<h2>Accuracy</h2>");
    body.push_str(&summary_table(a));
    body.push_str("<h2>ISO 9283 per reference pose</h2>");
    body.push_str(&reference_section(a));
}

/// Prints the page to PDF with headless Chromium (`PARACAL_CHROMIUM`, else `chromium`,
/// `chromium-browser` or `google-chrome` on the PATH).
pub fn pdf(html: &str) -> Result<Vec<u8>, String> {
    let browser = chromium().ok_or(
        "PDF needs Chromium: install it (Debian: apt install chromium) or set PARACAL_CHROMIUM",
    )?;
    let dir = std::env::temp_dir().join(format!(
        "paracal-report-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    ));
    std::fs::create_dir_all(&dir).map_err(|e| format!("temporary folder: {e}"))?;
    let page = dir.join("report.html");
    let out = dir.join("report.pdf");
    let result = (|| {
        std::fs::write(&page, html).map_err(|e| format!("temporary file: {e}"))?;
        let status = std::process::Command::new(&browser)
            .args([
                "--headless",
                "--disable-gpu",
                "--no-sandbox",
                "--no-pdf-header-footer",
                &format!("--user-data-dir={}", dir.join("profile").display()),
                &format!("--print-to-pdf={}", out.display()),
            ])
            .arg(&page)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .map_err(|e| format!("{}: {e}", browser.display()))?;
        if !status.success() {
            return Err(format!(
                "{} could not print the report ({status})",
                browser.display()
            ));
        }
        std::fs::read(&out).map_err(|e| format!("the printed PDF: {e}"))
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn chromium() -> Option<std::path::PathBuf> {
    if let Some(p) = std::env::var_os("PARACAL_CHROMIUM") {
        return Some(p.into());
    }
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|n| std::env::split_paths(&path).map(move |d| d.join(n)))
        .find(|p| p.is_file())
}
