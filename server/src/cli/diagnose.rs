//! `paracal diagnose`: find what the model lacks, add it, report the error before and after.

use std::path::PathBuf;

use clap::Args;

use kinematics::diagnose::{DiagnoseReport, Step};
use kinematics::workflow::request::split_list;
use kinematics::workflow::{diagnose, DiagnoseRequest, ValidationCampaign};

use super::{clock, read_campaign, to_json, workflow_error, write_output, CliError, ModelArgs};

#[derive(Debug, Args)]
pub struct DiagnoseArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    #[arg(long)]
    pub arm: Option<String>,
    /// Try only these candidate effects, comma separated (default: the whole library).
    #[arg(long, value_name = "NAMES")]
    pub only: Option<String>,
    /// CMM noise per axis in mm, when known (default: estimated from repeated cycles). It
    /// sets the noise floor that judges what is left unexplained (overall and per pose); it
    /// does not change which effects are kept: the selection compares models with each
    /// other (BIC, F test, cross-validation) on the data's own scatter.
    // A negative value is a value (refused by the request's check, naming the option), not
    // an unknown option "-0".
    #[arg(long, allow_negative_numbers = true)]
    pub cmm_noise_mm: Option<f64>,
    /// Encoder noise in deg (standard deviation), one value for every joint or one per
    /// joint, comma separated; 0 for exact readings. Default: the model's (for the
    /// PARAGRIP arm thesis Table 6-1), scaled to what the repeated cycles support when they
    /// refute it. It enters the noise floor like --cmm-noise-mm.
    #[arg(
        long,
        value_name = "DEG",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub encoder_noise_deg: Option<Vec<f64>>,
    /// Cross-validation folds (by pose).
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    /// Most effects to add.
    #[arg(long, default_value_t = 6)]
    pub max_effects: usize,
    /// Seed of the fold assignment.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
    /// Save the calibration (geometry plus the effects found) for `paracal evaluate`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Another campaign of the robot: an effect is kept only when it also lowers the error
    /// there, with its base frame re-registered (measured elsewhere) unless
    /// --validate-same-setup; the report gives both.
    #[arg(long, value_name = "FILE")]
    pub validate: Option<PathBuf>,
    /// The --validate campaign was measured in this campaign's instrument setup (another
    /// region of the workspace, another day): its base frame is the one fitted here, not
    /// re-registered.
    #[arg(long, requires = "validate")]
    pub validate_same_setup: bool,
    /// No progress bar on standard error (it is shown only on a terminal anyway).
    #[arg(long)]
    pub quiet: bool,
    pub campaign: PathBuf,
}

pub fn run(a: DiagnoseArgs) -> Result<(), CliError> {
    let req = DiagnoseRequest {
        arm: a.arm.clone(),
        model: a.model.model_name(),
        robot: a.model.robot()?,
        fix: a.model.fix(),
        free: a.model.free(),
        only: a.only.as_deref().map(split_list),
        cmm_noise_mm: a.cmm_noise_mm,
        encoder_noise_deg: a.encoder_noise_deg.clone(),
        folds: a.folds,
        max_effects: a.max_effects,
        seed: a.seed,
        validate_same_setup: a.validate_same_setup,
    };
    let (built, _) = req.check().map_err(|e| workflow_error(e, &a.campaign))?;
    let campaign = read_campaign(&a.campaign)?;
    let other = match &a.validate {
        Some(path) => Some((path.display().to_string(), read_campaign(path)?)),
        None => None,
    };
    let validation = other.as_ref().map(|(name, c)| ValidationCampaign {
        name: name.as_str(),
        campaign: c,
    });
    let bar = super::progress::bar("diagnose: candidate fits of this step", a.quiet);
    let threads = super::progress::threads(paracal::parallel::Threads::default(), &bar);
    let report = diagnose(&req, &campaign, validation, &threads, &clock());
    super::progress::finish(bar);
    let report = report.map_err(|e| workflow_error(e, &a.campaign))?;
    let json = to_json(&report);
    if let Some(out) = &a.out {
        let calib = report.calibration_file(built.model.as_ref());
        write_output(out, to_json(&calib))?;
    }
    if a.json {
        outln!("{json}");
    } else {
        out!("{}", text(&report));
    }
    Ok(())
}

fn text(r: &DiagnoseReport) -> String {
    let mut s = format!(
        "{} model, arm {}: diagnosis in {:.0} ms\n",
        r.model, r.arm, r.elapsed_ms
    );
    match r.noise_floor_mm {
        Some(n) => s.push_str(&format!(
            "noise floor {:.4} mm (CMM {:.4} mm per axis from {}, plus encoder noise {})\n",
            n,
            r.cmm_noise_mm.unwrap_or(0.0),
            r.noise_source,
            r.encoder_noise_label()
        )),
        None => s.push_str(&format!("noise floor unknown ({})\n", r.noise_source)),
    }
    if let Some(t) = &r.neighbour_test {
        s.push_str(&format!(
            "neighbouring poses' held-out residuals: correlation {:.2} (p = {:.1e}{})\n",
            t.correlation,
            t.p_value,
            if r.noise_floor_mm.is_none() {
                ", this decides on unexplained structure"
            } else {
                ""
            }
        ));
    }
    if let Some(v) = &r.validation {
        s.push_str(&format!(
            "validation on {} ({} poses, {}): mean {:.4} -> {:.4} mm, rms {:.4} -> {:.4} mm\n",
            v.file,
            v.poses,
            v.frames(),
            v.before.mean_mm,
            v.after.mean_mm,
            v.before.rms_mm,
            v.after.rms_mm
        ));
    }
    let refused: Vec<&str> = r
        .candidates
        .iter()
        .filter(|c| c.refused_by_validation && !c.added)
        .map(|c| c.effect.as_str())
        .collect();
    if r.steps.is_empty() && !refused.is_empty() {
        s.push_str(&format!(
            "\nno effect added: {} passed every test on this campaign but did not lower the \
             error on the validation campaign\n",
            refused.join(", ")
        ));
    } else if r.steps.is_empty() {
        s.push_str("\nno effect added: nothing improves the held-out error significantly\n");
    } else {
        let w = r
            .steps
            .iter()
            .map(|st| step_name(st).chars().count())
            .max()
            .unwrap_or(0)
            .max(22);
        s.push_str(&format!(
            "\nstep  {:<w$} params  held-out rms   ident rms    delta BIC   p value\n",
            "effect"
        ));
        for (i, st) in r.steps.iter().enumerate() {
            s.push_str(&step_lines(i, st, w));
        }
    }
    if !r.exchanges.is_empty() {
        s.push_str(
            "\nafter the selection (a model with no more parameters that fits better by the BIC and predicts the held-out poses better):\n",
        );
        for x in &r.exchanges {
            s.push_str(&format!("      {}\n", x.label()));
        }
    }
    s.push_str("\n                       nominal     before      after   (mm)\n");
    let row =
        |label: &str, a: f64, b: f64, c: f64| format!("{label:<22} {a:>9.4}  {b:>9.4}  {c:>9.4}\n");
    s.push_str(&row(
        "identification rms",
        r.nominal.identification.rms_mm,
        r.before.identification.rms_mm,
        r.after.identification.rms_mm,
    ));
    s.push_str(&row(
        "held-out rms",
        r.nominal.heldout.rms_mm,
        r.before.heldout.rms_mm,
        r.after.heldout.rms_mm,
    ));
    if !r.after.reference.points.is_empty() {
        s.push_str(&row(
            "reference AP mean",
            r.nominal.reference.ap_mean_mm,
            r.before.reference.ap_mean_mm,
            r.after.reference.ap_mean_mm,
        ));
        s.push_str(&row(
            "reference AP max",
            r.nominal.reference.ap_max_mm,
            r.before.reference.ap_max_mm,
            r.after.reference.ap_max_mm,
        ));
        if let (Some(e), Some(p)) = (r.expected_ap_mm, r.reference_p_value) {
            s.push_str(&format!(
                "a right model's AP mean: about {e:.4} mm here (its parameters' uncertainty and the noise); the reference poses against it: p = {p:.1e}\n"
            ));
        }
    }
    if r.unexplained {
        s.push_str("\nunexplained structure remains");
        if !r.unexplained_poses.is_empty() {
            let poses: Vec<String> = r
                .unexplained_poses
                .iter()
                .take(10)
                .map(|p| format!("{} ({:.3} mm)", p.pose, p.residual_mm))
                .collect();
            s.push_str(&format!(", largest at: {}", poses.join(", ")));
        }
        s.push('\n');
    }
    let skipped: Vec<String> = r
        .candidates
        .iter()
        .filter(|c| !c.applicable)
        .map(|c| format!("{} ({})", c.effect, c.reason.clone().unwrap_or_default()))
        .collect();
    if !skipped.is_empty() {
        s.push_str(&format!("\nnot applicable: {}\n", skipped.join("; ")));
    }
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}

/// One step of the selection as text: its row, then what it was kept with or despite, the
/// orders that fit nearly as well, and its rivals.
/// A step's effect with its harmonic orders: `transmission_phi4 (order 3)`.
fn step_name(st: &Step) -> String {
    match &st.orders {
        Some(o) => format!(
            "{} (order{} {})",
            st.effect,
            if o.len() == 1 { "" } else { "s" },
            o.iter()
                .map(|h| h.to_string())
                .collect::<Vec<_>>()
                .join(",")
        ),
        None => st.effect.clone(),
    }
}

/// `w`: the width of the effect column.
fn step_lines(i: usize, st: &Step, w: usize) -> String {
    let mut out = String::new();
    // A step that replaced another is not a nested model of the one before: no F test.
    let p = match &st.replaces {
        Some(_) => format!("{:>8}", "-"),
        None => format!("{:>8.1e}", st.evidence.p_value),
    };
    out.push_str(&format!(
        "{:>4}  {:<w$} {:>6}  {:>9.4} mm  {:>8.4} mm  {:>10.1}  {p}\n",
        i + 1,
        step_name(st),
        st.params,
        st.heldout_rms_mm,
        st.ident_rms_mm,
        st.evidence.delta_bic,
    ));
    if let Some(w) = &st.replaces {
        out.push_str(&format!(
            "      in place of {w}: the model with it instead fits better by the BIC and predicts the held-out poses better (the evidence is against the model with {w})\n"
        ));
    }
    if let Some(r) = &st.reordered {
        out.push_str(&format!("      {}\n", r.label()));
    }
    if let Some(w) = &st.together_with {
        out.push_str(&format!(
            "      added together with {w}: neither passes the tests alone, the two leave nothing unexplained against the noise floor the selection started from (the evidence is the pair's)\n"
        ));
    } else if st.closes {
        out.push_str(
            "      kept because the model with it leaves nothing unexplained against the noise floor the selection started from, although it fails the breadth or sign test\n",
        );
    }
    if !st.alternatives.is_empty() {
        let alt: Vec<String> = st
            .alternatives
            .iter()
            .map(|a| {
                a.orders
                    .iter()
                    .map(|h| h.to_string())
                    .collect::<Vec<_>>()
                    .join("+")
            })
            .collect();
        let (what, fit) = match alt.as_slice() {
            [one] if !one.contains('+') => ("order", "predicts"),
            [_] => ("orders", "predict"),
            _ => ("the orders", "predict"),
        };
        // The alternatives are those within a tenth of the held-out gain: what is said is
        // that, not that the BIC cannot tell them apart (it may, by far).
        out.push_str(&format!(
            "      {what} {} {fit} the held-out poses nearly as well (within a tenth of the \
             gain)\n",
            alt.join(", ")
        ));
    }
    if st.ambiguous {
        let rivals: Vec<String> = st.rivals.iter().map(|r| r.label()).collect();
        out.push_str(&format!(
            "      ambiguous: {} {} the held-out poses as well, within the \
             cross-validation's scatter\n",
            rivals.join("; "),
            if rivals.len() == 1 {
                "predicts"
            } else {
                "predict"
            }
        ));
    }
    out
}
