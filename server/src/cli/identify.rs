//! `paracal identify` and `paracal evaluate`.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use kinematics::identify::{IdentifyOptions, Residual};
use kinematics::report::{parameters_from_file, CalibrationFile, EvaluateReport, IdentifyReport};
use kinematics::workflow::{evaluate_campaign, identify_campaign};

use super::{read_campaign, read_text, to_json, write_output, CliError, ModelArgs};

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Calibration level: 2 (kinematic parameters).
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
    /// Seed of the multi-start used when the first fit is poor.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The campaign CSV (format of shared/spec/DATA.md).
    pub campaign: PathBuf,
}

pub fn run_identify(a: IdentifyArgs) -> Result<(), CliError> {
    let model = a.model.model()?;
    let start = a.model.start(model.as_ref())?;
    let residual = Residual::parse(&a.residual).ok_or_else(|| {
        CliError::input(format!(
            "--residual: '{}' is not one of l2, linf",
            a.residual
        ))
    })?;
    if a.level != 2 {
        return Err(CliError::input(format!(
            "--level {}: this build identifies level 2 (kinematic parameters); level 3 needs the \
             stiffness model, which is not available yet",
            a.level
        )));
    }
    let campaign = read_campaign(&a.campaign)?;
    let opts = IdentifyOptions {
        residual,
        seed: a.seed,
        ..Default::default()
    };
    let t = Instant::now();
    let mut report = identify_campaign(model.as_ref(), &start, &campaign, a.arm.as_deref(), &opts)
        .map_err(CliError::failed)?;
    report.elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
    let json = to_json(&report);
    if let Some(out) = &a.out {
        write_output(out, &json)?;
    }
    if a.json {
        println!("{json}");
    } else {
        print!("{}", identify_text(&report));
    }
    Ok(())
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
    s.push_str("parameter        value          std   unit\n");
    for p in &r.parameters {
        let std = match p.std {
            Some(v) => format!("{v:12.5}"),
            None => format!("{:>12}", "fixed"),
        };
        s.push_str(&format!(
            "{:<10} {:>12.5} {} {}\n",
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
    /// The campaign CSV to evaluate on.
    pub campaign: PathBuf,
}

pub fn run_evaluate(a: EvaluateArgs) -> Result<(), CliError> {
    let text = read_text(&a.params)?;
    let calib: CalibrationFile = serde_json::from_str(&text).map_err(|e| {
        CliError::input(format!(
            "{}: not a calibration file (line {}, column {}: {e})",
            a.params.display(),
            e.line(),
            e.column()
        ))
    })?;
    let model = kinematics::model_by_name(&calib.model).ok_or_else(|| {
        CliError::input(format!(
            "{}: unknown model '{}'",
            a.params.display(),
            calib.model
        ))
    })?;
    let params = parameters_from_file(model.parameters(), &calib.parameters)
        .map_err(|e| CliError::input(format!("{}: {e}", a.params.display())))?;
    let campaign = read_campaign(&a.campaign)?;
    let report = evaluate_campaign(model.as_ref(), &params, &campaign, a.arm.as_deref())
        .map_err(CliError::input)?;
    if a.json {
        println!("{}", to_json(&report));
    } else {
        print!("{}", evaluate_text(&report));
    }
    Ok(())
}

fn evaluate_text(r: &EvaluateReport) -> String {
    let mut s = format!("{} model on arm {}\n", r.model, r.arm);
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
