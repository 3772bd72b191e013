//! `paracal identify` and `paracal evaluate`.

use std::path::PathBuf;

use clap::Args;

use kinematics::report::{EvaluateReport, IdentifyReport};
use kinematics::workflow::request::{parse_residual, split_list};
use kinematics::workflow::{evaluate, identify, EvaluateRequest, IdentifyRequest};

use super::{clock, emit, read_campaign, to_json, workflow_error, CliError, ModelArgs};

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Calibration level: 2 (kinematic parameters) or 3 (the PARAGRIP arm's gravity sag from
    /// the stiffness model added to each pose, thesis eq. 4.51).
    #[arg(long, default_value_t = 2)]
    pub level: u8,
    /// Residual to minimise: l2 (eq. 4.49, Levenberg-Marquardt) or linf (eq. 4.50, Nelder-Mead).
    #[arg(long, default_value = "l2")]
    pub residual: String,
    /// Arm label, when the campaign holds several arms.
    #[arg(long)]
    pub arm: Option<String>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Save the calibration (the JSON result) to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Effects to add to the model up front, comma separated; harmonic orders of a
    /// transmission effect after a colon, joined by '+': `backlash_phi1,transmission_phi4:3+5`.
    #[arg(long, value_name = "EFFECTS")]
    pub effects: Option<String>,
    /// Seed of the multi-start used when the first fit is poor.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Encoder noise in deg (standard deviation), one value for every joint or one per
    /// joint, comma separated; 0 for exact readings. It enters the parameters'
    /// uncertainty (default: the model's, for the PARAGRIP arm thesis Table 6-1).
    #[arg(
        long,
        value_name = "DEG",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub encoder_noise_deg: Option<Vec<f64>>,
    /// The campaign CSV (format of shared/spec/DATA.md).
    pub campaign: PathBuf,
}

pub fn run_identify(a: IdentifyArgs) -> Result<(), CliError> {
    let req = IdentifyRequest {
        arm: a.arm.clone(),
        model: a.model.model_name(),
        robot: a.model.robot()?,
        fix: a.model.fix(),
        free: a.model.free(),
        effects: a.effects.as_deref().map(split_list).unwrap_or_default(),
        level: a.level,
        residual: parse_residual(&a.residual).map_err(|e| workflow_error(e, &a.campaign))?,
        seed: a.seed,
        encoder_noise_deg: a.encoder_noise_deg.clone(),
    };
    // The request is checked before the campaign is read, as the job checks it at submission.
    req.check().map_err(|e| workflow_error(e, &a.campaign))?;
    let campaign = read_campaign(&a.campaign)?;
    let report = identify(&req, &campaign, &clock()).map_err(|e| workflow_error(e, &a.campaign))?;
    emit(&report, a.out.as_ref(), a.json, identify_text)
}

fn identify_text(r: &IdentifyReport) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{} model, level {}, residual {}, arm {}: {} ({}), {} iterations, {:.2} ms\n\n",
        r.model,
        r.level,
        r.residual.as_str(),
        r.arm,
        r.solver.method,
        if r.solver.converged {
            "converged"
        } else {
            "NOT converged"
        },
        r.solver.iterations,
        r.elapsed_ms
    ));
    // The name column as wide as the longest name (effect parameters such as
    // `transmission_phi4.a3` are longer than the geometry's).
    let w = r
        .parameters
        .iter()
        .map(|p| p.name.chars().count())
        .max()
        .unwrap_or(0)
        .max(10);
    s.push_str(&format!(
        "{:<w$} {:>12} {:>12} unit\n",
        "parameter", "value", "std"
    ));
    for p in &r.parameters {
        let std = match p.std {
            Some(v) => format!("{v:12.5}"),
            None => format!("{:>12}", "fixed"),
        };
        s.push_str(&format!(
            "{:<w$} {:>12.5} {} {}\n",
            p.name,
            p.value,
            std,
            p.unit.symbol()
        ));
    }
    s.push_str(&format!(
        "\nidentification ({} measurements): mean {:.4} mm, rms {:.4} mm, max {:.4} mm \
         (nominal: mean {:.4}, max {:.4})\n",
        r.identification.n,
        r.identification.mean_mm,
        r.identification.rms_mm,
        r.identification.max_mm,
        r.nominal.identification.mean_mm,
        r.nominal.identification.max_mm
    ));
    s.push_str(&reference_text(&r.reference, &r.nominal.reference));
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}

fn reference_text(
    after: &kinematics::accuracy::ReferenceAccuracy,
    before: &kinematics::accuracy::ReferenceAccuracy,
) -> String {
    let mut s = String::new();
    if after.points.is_empty() {
        return s;
    }
    s.push_str("\nEN ISO 9283 reference poses   AP (mm)   RP (mm)  cycles   nominal AP (mm)\n");
    for (a, b) in after.points.iter().zip(&before.points) {
        s.push_str(&format!(
            "  {:<26} {:>8.4}  {:>8.4}  {:>6}   {:>8.4}\n",
            a.pose, a.ap_mm, a.rp_mm, a.cycles, b.ap_mm
        ));
    }
    s.push_str(&format!(
        "  mean AP {:.4} mm, max AP {:.4} mm, mean RP {:.4} mm (nominal: mean AP {:.4}, max AP {:.4})\n",
        after.ap_mean_mm, after.ap_max_mm, after.rp_mean_mm, before.ap_mean_mm, before.ap_max_mm
    ));
    s
}

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// A calibration saved by `identify --out` (or any JSON with "model" and "parameters").
    #[arg(long)]
    pub params: PathBuf,
    #[arg(long)]
    pub arm: Option<String>,
    #[arg(long)]
    pub json: bool,
    /// Re-register the base frame (6 parameters) on this campaign first: for a campaign
    /// measured with the instrument set up elsewhere. The robot's parameters stay.
    #[arg(long)]
    pub rebase: bool,
    /// The campaign CSV to evaluate on.
    pub campaign: PathBuf,
}

pub fn run_evaluate(a: EvaluateArgs) -> Result<(), CliError> {
    let calib = super::read_calibration(&a.params)?;
    let req = EvaluateRequest {
        arm: a.arm.clone(),
        rebase: a.rebase,
    };
    // The calibration is checked before the campaign is read.
    kinematics::workflow::calibrated_model(&calib)
        .map_err(|e| CliError::input(format!("{}: {}", a.params.display(), message_of(&e))))?;
    let campaign = read_campaign(&a.campaign)?;
    let report = evaluate(&calib, &campaign, &req).map_err(|e| workflow_error(e, &a.campaign))?;
    if a.json {
        outln!("{}", to_json(&report));
    } else {
        out!("{}", evaluate_text(&report));
    }
    Ok(())
}

/// A workflow error's message without its field name (the file names it instead).
fn message_of(e: &kinematics::workflow::WorkflowError) -> String {
    match e {
        kinematics::workflow::WorkflowError::Field { message, .. } => message.clone(),
        other => other.to_string(),
    }
}

fn evaluate_text(r: &EvaluateReport) -> String {
    let mut s = format!("{} model on arm {}\n", r.model, r.arm);
    if let Some(b) = &r.rebase {
        s.push_str(&format!(
            "base frame re-registered on {} poses (rms {:.4} mm):",
            b.poses, b.rms_mm
        ));
        for p in &b.parameters {
            s.push_str(&format!(" {} {:+.4}", p.name, p.value));
        }
        s.push_str(" (deg, mm); the nominal model re-registered the same way\n");
    }
    s.push_str(&format!(
        "identification rows ({}): mean {:.4} mm, rms {:.4} mm, max {:.4} mm (nominal: mean {:.4}, max {:.4})\n",
        r.identification.n,
        r.identification.mean_mm,
        r.identification.rms_mm,
        r.identification.max_mm,
        r.nominal.identification.mean_mm,
        r.nominal.identification.max_mm
    ));
    s.push_str(&reference_text(&r.reference, &r.nominal.reference));
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}
