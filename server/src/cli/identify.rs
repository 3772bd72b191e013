//! `paracal identify` and `paracal evaluate`.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use kinematics::effects::{Augmented, Effect, EffectSpec};
use kinematics::identify::{IdentifyOptions, Residual};
use kinematics::report::{parameters_from_file, CalibrationFile, EvaluateReport, IdentifyReport};
use kinematics::workflow::{
    evaluate_campaign_rebased, identify_campaign, model_at_level, model_from_calibration,
};

use super::{emit, read_campaign, read_text, to_json, CliError, ModelArgs};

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
    /// The campaign CSV (format of shared/spec/DATA.md).
    pub campaign: PathBuf,
}

/// Parses `--effects`.
pub fn parse_effects(list: &str) -> Result<Vec<EffectSpec>, CliError> {
    let mut out = Vec::new();
    for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, orders) = match item.split_once(':') {
            Some((n, o)) => {
                let orders = o
                    .split('+')
                    .map(|h| {
                        h.trim().parse::<u32>().map_err(|_| {
                            CliError::input(format!(
                                "--effects {item}: '{h}' is not a harmonic order"
                            ))
                        })
                    })
                    .collect::<Result<Vec<u32>, CliError>>()?;
                (n.trim().to_string(), Some(orders))
            }
            None => (item.to_string(), None),
        };
        out.push(EffectSpec {
            name,
            orders,
            t0_c: None,
        });
    }
    Ok(out)
}

pub fn run_identify(a: IdentifyArgs) -> Result<(), CliError> {
    let base = a.model.model()?;
    let effect_specs = match &a.effects {
        Some(list) => parse_effects(list)?,
        None => vec![],
    };
    let model: Box<dyn kinematics::Model> = if effect_specs.is_empty() {
        base
    } else {
        let joints = base.joint_names();
        let effects = effect_specs
            .iter()
            .map(|e| {
                Effect::from_spec(e, &joints)
                    .map_err(|m| CliError::input(format!("--effects: {m}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Box::new(
            Augmented::new(base.name(), effects)
                .map_err(|m| CliError::input(format!("--effects: {m}")))?,
        )
    };
    let start = a.model.start(model.as_ref())?;
    let residual = Residual::parse(&a.residual).ok_or_else(|| {
        CliError::input(format!(
            "--residual: '{}' is not one of l2, linf",
            a.residual
        ))
    })?;
    // Level 3 (thesis eq. 4.51): the gravity sag of each pose from the stiffness model is
    // added to the kinematic model.
    let model = model_at_level(model, a.level).map_err(|e| CliError::input(format!("--{e}")))?;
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
    report.effects = effect_specs;
    report.level = a.level;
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
    /// Re-register the base frame (6 parameters) on this campaign first: for a campaign
    /// measured with the instrument set up elsewhere. The robot's parameters stay.
    #[arg(long)]
    pub rebase: bool,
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
    let model = model_from_calibration(&calib)
        .map_err(|e| CliError::input(format!("{}: {e}", a.params.display())))?;
    let params = parameters_from_file(model.parameters(), &calib.parameters)
        .map_err(|e| CliError::input(format!("{}: {e}", a.params.display())))?;
    let campaign = read_campaign(&a.campaign)?;
    let report = evaluate_campaign_rebased(
        model.as_ref(),
        &params,
        &campaign,
        a.arm.as_deref(),
        a.rebase,
    )
    .map_err(|e| CliError::input(format!("{}: {e}", a.campaign.display())))?;
    if a.json {
        outln!("{}", to_json(&report));
    } else {
        out!("{}", evaluate_text(&report));
    }
    Ok(())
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
