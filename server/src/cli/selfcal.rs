//! `paracal selfcal`: self-calibration of the handling system (thesis section 6).
//!
//! `system` writes the built-in system description, `identify` finds the grasp points and
//! wrist-joint offsets from a self-calibration file, `simulate` runs the verification study
//! (and writes a simulated measurement set with its truth for `identify` to round-trip).
//! The numerics are `kinematics::selfcal`; the server's jobs call the same functions.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};

use kinematics::selfcal::identify::Solver;
use kinematics::selfcal::montecarlo::StudyOptions;
use kinematics::selfcal::system::{builtin_spec, System};
use kinematics::selfcal::{
    identify_csv, simulate_measurement_set, simulate_report, write_poses_csv, PoseSet,
    SelfcalError, SelfcalIdentifyReport, SimulationReport, StudyChoice,
};
use paracal::parallel::Threads;

use super::{emit, read_text, to_json, write_output, CliError};

#[derive(Debug, Args)]
pub struct SelfcalArgs {
    #[command(subcommand)]
    pub command: SelfcalCommand,
}

#[derive(Debug, Subcommand)]
pub enum SelfcalCommand {
    /// Write the built-in handling system (3 or 4 arms) as JSON.
    System(SystemArgs),
    /// Identify the grasp points and wrist-joint offsets from a self-calibration CSV.
    Identify(IdentifyArgs),
    /// Run the Monte Carlo verification study; optionally write one simulated measurement set.
    Simulate(SimulateArgs),
}

#[derive(Debug, Args)]
pub struct SystemArgs {
    /// Number of arms of the built-in system: 3 (top, rear, left) or 4 (plus front).
    #[arg(long, default_value_t = 3)]
    pub arms: usize,
    /// Output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Handling system JSON (default: the built-in 3-arm system).
    #[arg(long)]
    pub system: Option<PathBuf>,
    /// Self-calibration measurements (DATA.md, second table).
    pub poses: PathBuf,
    /// lm (weighted least squares, default) or nm (Nelder-Mead on R_sc, the thesis).
    #[arg(long, default_value = "lm")]
    pub solver: String,
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON result to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Handling system JSON (default: the built-in system with --arms arms).
    #[arg(long)]
    pub system: Option<PathBuf>,
    /// Arms of the built-in system when no --system is given.
    #[arg(long, default_value_t = 3)]
    pub arms: usize,
    /// Monte Carlo trials (0: only write --poses-out / --truth-out).
    #[arg(long, default_value_t = 1000)]
    pub trials: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// lm or nm.
    #[arg(long, default_value = "lm")]
    pub solver: String,
    /// Identification poses: manual, observability or observability-alpha.
    #[arg(long, default_value = "manual")]
    pub pose_set: String,
    /// Arm accuracy (mm, one sigma per direction x,y,z of the arm frame) for the
    /// identification and before/after; default: the system's calibrated accuracy.
    #[arg(long, value_name = "X,Y,Z")]
    pub arm_sigma_mm: Option<String>,
    /// Identify with the nominal arm models' accuracy (thesis: the identification fails).
    #[arg(long, conflicts_with = "arm_sigma_mm")]
    pub nominal_arms: bool,
    /// Scale the arm accuracy by this factor (one-factor-at-a-time sensitivity).
    #[arg(long, default_value_t = 1.0)]
    pub arm_scale: f64,
    /// Scale the encoder noise of Table 6-1 by this factor.
    #[arg(long, default_value_t = 1.0)]
    pub encoder_scale: f64,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar on standard error (it is shown only on a terminal anyway).
    #[arg(long)]
    pub quiet: bool,
    /// Write one simulated measurement set (seed --seed) as a self-calibration CSV.
    #[arg(long)]
    pub poses_out: Option<PathBuf>,
    /// Write the truth of that set (grasp points, offsets) as JSON.
    #[arg(long)]
    pub truth_out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON result to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(a: SelfcalArgs) -> Result<(), CliError> {
    match a.command {
        SelfcalCommand::System(a) => run_system(a),
        SelfcalCommand::Identify(a) => run_identify(a),
        SelfcalCommand::Simulate(a) => run_simulate(a),
    }
}

fn builtin_arms(arms: usize) -> Result<System, CliError> {
    if arms != 3 && arms != 4 {
        return Err(CliError::input(format!(
            "--arms {arms}: the built-in system has 3 or 4 arms"
        )));
    }
    System::new(builtin_spec(arms)).map_err(|e| CliError::failed(e.to_string()))
}

fn read_system(path: &Path) -> Result<System, CliError> {
    let text = read_text(path)?;
    System::from_json(&text).map_err(|e| CliError::input(format!("{}: {e}", path.display())))
}

fn solver(name: &str) -> Result<Solver, CliError> {
    Solver::parse(name).ok_or_else(|| CliError::input(format!("--solver {name}: one of lm, nm")))
}

fn run_system(a: SystemArgs) -> Result<(), CliError> {
    let system = builtin_arms(a.arms)?;
    let text = system.to_json() + "\n";
    match &a.out {
        Some(path) => write_output(path, &text),
        None => {
            out!("{text}");
            Ok(())
        }
    }
}

/// The identification as the CLI and the `selfcal_identify` job compute it.
pub fn identify_text(
    system: &System,
    csv: &str,
    solver: Solver,
) -> Result<SelfcalIdentifyReport, CliError> {
    let t = Instant::now();
    let mut report = identify_csv(system, csv, solver).map_err(|e| match e {
        SelfcalError::Failed(_) => CliError::failed(e.to_string()),
        _ => CliError::input(e.to_string()),
    })?;
    report.elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
    Ok(report)
}

fn run_identify(a: IdentifyArgs) -> Result<(), CliError> {
    let system = match &a.system {
        Some(p) => read_system(p)?,
        None => builtin_arms(3)?,
    };
    let solver = solver(&a.solver)?;
    let csv = read_text(&a.poses)?;
    let report = identify_text(&system, &csv, solver)
        .map_err(|e| CliError::input(format!("{}: {e}", a.poses.display())))?;
    emit(&report, a.out.as_ref(), a.json, identify_summary)
}

fn identify_summary(r: &SelfcalIdentifyReport) -> String {
    let mut s = format!(
        "self-calibration of {} ({} poses, {}), R_sc {:.5} (R_alpha {:.4} deg, R_TCP {:.3} mm; \
         R_sc = R_alpha / 9 + R_TCP in m, eq. 6.34)\n",
        r.system,
        r.poses,
        r.solver.as_str(),
        r.residual.r_sc,
        r.residual.r_alpha_deg,
        r.residual.r_tcp_m * 1e3
    );
    s.push_str("arm  plane   u, v nominal (mm)      u, v identified (mm)         dalpha_R (deg)\n");
    for a in &r.arms {
        s.push_str(&format!(
            "{:<4} {:<7} {:>8.3} {:>8.3}    {:>8.3} +- {:.3} {:>8.3} +- {:.3}  {:>7.3} +- {:.3}\n",
            a.arm,
            a.plane,
            a.surface_nominal_mm[0],
            a.surface_nominal_mm[1],
            a.surface_mm[0],
            a.surface_sd_mm[0],
            a.surface_mm[1],
            a.surface_sd_mm[1],
            a.wrist_offset_deg,
            a.wrist_offset_sd_deg
        ));
    }
    let acc = &r.accuracy;
    s.push_str(
        "object accuracy at the reference poses (predicted): AP mean/max mm, AO mean/max deg\n",
    );
    for (name, a) in [
        ("nominal", &acc.nominal),
        ("before", &acc.before),
        ("after", &acc.after),
    ] {
        s.push_str(&format!(
            "  {name:<8} {:.3} / {:.3}   {:.3} / {:.3}\n",
            a.ap_mean_mm, a.ap_max_mm, a.ao_mean_deg, a.ao_max_deg
        ));
    }
    s.push_str(&format!(
        "observability O1 {:.3} (min alpha_S {:.1} deg); recommended set O1 {:.3} (min alpha_S {:.1} deg)\n",
        r.observability.o1,
        r.observability.min_alpha_s_deg,
        r.recommended_poses.quality.o1,
        r.recommended_poses.quality.min_alpha_s_deg
    ));
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}

fn parse_sigma(text: &str) -> Result<[f64; 3], CliError> {
    let v: Vec<f64> = text
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| CliError::input(format!("--arm-sigma-mm {text}: {e}")))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|s| s.is_finite() && *s >= 0.0) => Ok([*x, *y, *z]),
        _ => Err(CliError::input(format!(
            "--arm-sigma-mm {text}: three standard deviations >= 0, e.g. 0.3,0.24,0.19"
        ))),
    }
}

/// The study as the CLI and the `selfcal_simulate` job compute it.
pub fn simulate_study(
    system: &System,
    opts: &StudyOptions,
    pose_set: PoseSet,
    threads: &Threads,
) -> Result<SimulationReport, String> {
    let t = Instant::now();
    let mut report = simulate_report(system, opts, pose_set, threads).map_err(|e| e.to_string())?;
    report.elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
    Ok(report)
}

fn run_simulate(a: SimulateArgs) -> Result<(), CliError> {
    let system = match &a.system {
        Some(p) => read_system(p)?,
        None => builtin_arms(a.arms)?,
    };
    let pose_set = PoseSet::parse(&a.pose_set).ok_or_else(|| {
        CliError::input(format!(
            "--pose-set {}: one of manual, observability, observability-alpha",
            a.pose_set
        ))
    })?;
    let choice = StudyChoice {
        trials: a.trials,
        seed: a.seed,
        solver: solver(&a.solver)?,
        pose_set,
        arm_sigma_mm: a.arm_sigma_mm.as_deref().map(parse_sigma).transpose()?,
        nominal_arms: a.nominal_arms,
        arm_scale: a.arm_scale,
        encoder_scale: a.encoder_scale,
    };
    let opts = choice.options(&system).map_err(CliError::input)?;
    if a.poses_out.is_some() || a.truth_out.is_some() {
        let (truth, readings) = simulate_measurement_set(&system, &opts, pose_set)
            .map_err(|e| CliError::failed(e.to_string()))?;
        if let Some(p) = &a.poses_out {
            write_output(p, write_poses_csv(&system, &readings))?;
        }
        if let Some(p) = &a.truth_out {
            write_output(p, &(to_json(&truth) + "\n"))?;
        }
    }
    if a.trials == 0 {
        return Ok(());
    }
    let threads = match a.threads {
        Some(0) => return Err(CliError::input("--threads: at least 1")),
        Some(n) => Threads::new(n),
        None => Threads::default(),
    };
    let bar = super::progress::bar("selfcal simulate: Monte Carlo trials", a.quiet);
    let threads = super::progress::threads(threads, &bar);
    let report = simulate_study(&system, &opts, pose_set, &threads);
    super::progress::finish(bar);
    let report = report.map_err(CliError::failed)?;
    emit(&report, a.out.as_ref(), a.json, simulate_summary)
}

fn simulate_summary(r: &SimulationReport) -> String {
    let mut s = format!(
        "{} trials on {} ({} arms, {} poses, {}), {:.0} ms\n",
        r.trials,
        r.system,
        r.arms,
        r.identification_poses.len(),
        r.solver.as_str(),
        r.elapsed_ms
    );
    s.push_str("average over trials: AP mean/max mm, AO mean/max deg (thesis Table 6-3)\n");
    let acc = &r.accuracy;
    for (name, a) in [
        ("nominal", &acc.nominal),
        ("before", &acc.before),
        ("after", &acc.after),
    ] {
        s.push_str(&format!(
            "  {name:<8} {:.3} / {:.3}   {:.3} / {:.3}\n",
            a.ap_mean_mm, a.ap_max_mm, a.ao_mean_deg, a.ao_max_deg
        ));
    }
    s.push_str(&format!(
        "improvement before/after: position x{:.1}, orientation x{:.1}\n",
        r.improvement.ap_mean, r.improvement.ao_mean
    ));
    s.push_str(&format!(
        "remaining grasp point deviation {:.3} mm (median {:.3}), wrist offset {:.3} deg, R_sc {:.4}\n",
        r.grasp_deviation_mm.mean,
        r.grasp_deviation_mm.median,
        r.wrist_deviation_deg.mean,
        r.r_sc.mean
    ));
    if r.failed_trials > 0 {
        s.push_str(&format!(
            "{} trial(s) failed; first: {}\n",
            r.failed_trials,
            r.first_failure.as_deref().unwrap_or("?")
        ));
    }
    s
}
