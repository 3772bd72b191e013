//! `paracal measure sphere-fit | register | reduce | drift`: from raw CMM data to TCP
//! positions (thesis 4.3). The numerics are `kinematics::measure`; this reads the files and
//! prints text or `--json`.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use kinematics::measure::{
    drift_csv, reduce_csv, register_csv, sphere_fit_csv, DriftOptions, DriftReport, MeasureError,
    NominalFrame, ReduceOptions, ReduceReport, RegisterReport, RigidTransform, SphereFitOptions,
    SphereFitReport,
};

use super::{emit, read_text, to_json, write_output, CliError};

#[derive(Debug, Args)]
pub struct MeasureArgs {
    #[command(subcommand)]
    pub command: MeasureCommand,
}

#[derive(Debug, Subcommand)]
pub enum MeasureCommand {
    /// Sphere centre per adapter LED and their common centre (the TCP), camera frame.
    SphereFit(SphereFitArgs),
    /// Rigid transform camera -> robot frame from three or more probed reference marks.
    Register(RegisterArgs),
    /// Average the 50 Hz bursts of a raw file into a campaign CSV ready to upload.
    Reduce(ReduceArgs),
    /// Linear drift of a fixed reference LED over a campaign.
    Drift(DriftArgs),
}

#[derive(Debug, Args)]
pub struct SphereFitArgs {
    /// Warn when an LED's path covers less arc than this, degrees.
    #[arg(long, default_value_t = 60.0)]
    pub min_arc_deg: f64,
    #[arg(long)]
    pub json: bool,
    /// CSV with columns led, t_s (optional), x_mm, y_mm, z_mm (docs/measurement.md).
    pub leds: PathBuf,
}

#[derive(Debug, Args)]
pub struct RegisterArgs {
    /// Probed marks, camera frame: CSV with columns mark, x_mm, y_mm, z_mm.
    #[arg(long)]
    pub marks: PathBuf,
    /// Nominal frame JSON: {"marks": [{"mark": "M1", "position_mm": [x, y, z]}, ...]}.
    #[arg(long)]
    pub nominal: PathBuf,
    #[arg(long)]
    pub json: bool,
    /// Save the result (JSON) to this file, for `reduce --transform` and `drift --transform`.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ReduceArgs {
    /// A `register` result: move every sample from the camera to the robot frame first.
    #[arg(long)]
    pub transform: Option<PathBuf>,
    /// Modified z-score (median absolute deviations) above which a sample is an outlier.
    #[arg(long, default_value_t = 3.5)]
    pub mad_k: f64,
    /// Write the campaign CSV here (otherwise it goes to standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON (with the campaign CSV in "campaign_csv").
    #[arg(long)]
    pub json: bool,
    /// Raw CSV: the campaign columns plus `sample` (or a per-reading t_s), one row per sample.
    pub raw: PathBuf,
}

#[derive(Debug, Args)]
pub struct DriftArgs {
    /// A `register` result: move every sample from the camera to the robot frame first.
    #[arg(long)]
    pub transform: Option<PathBuf>,
    /// Most points of the chart series.
    #[arg(long, default_value_t = 500)]
    pub points: usize,
    #[arg(long)]
    pub json: bool,
    /// CSV with columns t_s, x_mm, y_mm, z_mm (a reduced campaign of the LED also reads).
    pub reference: PathBuf,
}

pub fn run(a: MeasureArgs) -> Result<(), CliError> {
    match a.command {
        MeasureCommand::SphereFit(a) => sphere_fit(a),
        MeasureCommand::Register(a) => register(a),
        MeasureCommand::Reduce(a) => reduce(a),
        MeasureCommand::Drift(a) => drift(a),
    }
}

/// Input errors are the user's to fix (exit 2, every one listed with line and column); a
/// degenerate geometry is a failure of the measurement (exit 1).
fn measure_error(path: &Path, e: MeasureError) -> CliError {
    match e {
        MeasureError::Input { errors } => {
            let mut msg = format!("{}: {} error(s)", path.display(), errors.len());
            for e in errors.iter().take(50) {
                msg.push_str(&format!("\n  {e}"));
            }
            if errors.len() > 50 {
                msg.push_str(&format!("\n  ... and {} more", errors.len() - 50));
            }
            CliError::input(msg)
        }
        MeasureError::Degenerate { message } => {
            CliError::failed(format!("{}: {message}", path.display()))
        }
    }
}

/// A JSON file read with serde_json; its errors carry line and column.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T, CliError> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| {
        CliError::input(format!(
            "{}: not {what} (line {}, column {}: {e})",
            path.display(),
            e.line(),
            e.column()
        ))
    })
}

fn transform(path: &Option<PathBuf>) -> Result<Option<RigidTransform>, CliError> {
    path.as_ref()
        .map(|p| read_json::<RigidTransform>(p, "a registration result"))
        .transpose()
}

fn v3(v: [f64; 3], digits: usize) -> String {
    format!("{:.d$}, {:.d$}, {:.d$}", v[0], v[1], v[2], d = digits)
}

fn sphere_fit(a: SphereFitArgs) -> Result<(), CliError> {
    let text = read_text(&a.leds)?;
    let opts = SphereFitOptions {
        min_arc_deg: a.min_arc_deg,
        ..Default::default()
    };
    let r = sphere_fit_csv(&text, &opts).map_err(|e| measure_error(&a.leds, e))?;
    if a.json {
        outln!("{}", to_json(&r));
    } else {
        out!("{}", sphere_text(&r));
    }
    Ok(())
}

fn sphere_text(r: &SphereFitReport) -> String {
    let mut s = String::from(
        "LED        points   centre (mm)                                radius (mm)   rms (mm)  mean dev (mm)  arc (deg)\n",
    );
    for l in &r.leds {
        s.push_str(&format!(
            "{:<10} {:>6}   {:<42} {:>10.4}   {:>8.4}  {:>13.4}  {:>9.1}\n",
            l.led,
            l.points,
            v3(l.center_mm, 4),
            l.radius_mm,
            l.rms_mm,
            l.mean_deviation_mm,
            l.arc_deg
        ));
    }
    s.push_str(&format!(
        "\nTCP (common centre, joint fit of {} points): {} mm\n  std {} mm, rms {:.4} mm\n",
        r.points,
        v3(r.tcp_mm, 4),
        v3(r.tcp_std_mm, 4),
        r.rms_mm
    ));
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}

fn register(a: RegisterArgs) -> Result<(), CliError> {
    let nominal: NominalFrame = read_json(&a.nominal, "a nominal frame")?;
    let marks = read_text(&a.marks)?;
    let r = register_csv(&marks, &nominal).map_err(|e| measure_error(&a.marks, e))?;
    emit(&r, a.out.as_ref(), a.json, register_text)
}

fn register_text(r: &RegisterReport) -> String {
    let mut s = String::from("camera -> robot: p_robot = R p_camera + t\n");
    for (i, row) in r.rotation.iter().enumerate() {
        let label = if i == 1 { "R = " } else { "    " };
        s.push_str(&format!("  {label}[{}]\n", v3(*row, 9)));
    }
    s.push_str(&format!("  t = [{}] mm\n\n", v3(r.translation_mm, 4)));
    s.push_str("mark       line   residual (mm)   dx, dy, dz (mm)\n");
    for m in &r.marks {
        s.push_str(&format!(
            "{:<10} {:>4}   {:>13.4}   {}\n",
            m.mark,
            m.line,
            m.residual_mm,
            v3(m.residual_xyz_mm, 4)
        ));
    }
    s.push_str(&format!("\nrms {:.4} mm", r.rms_mm));
    if let Some(sigma) = r.sigma_mm {
        s.push_str(&format!(", noise per coordinate {sigma:.4} mm"));
    }
    s.push('\n');
    if !r.unmeasured.is_empty() {
        s.push_str(&format!("not probed: {}\n", r.unmeasured.join(", ")));
    }
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}

fn reduce(a: ReduceArgs) -> Result<(), CliError> {
    if !(a.mad_k.is_finite() && a.mad_k > 0.0) {
        return Err(CliError::input(format!(
            "--mad-k {}: must be a positive number",
            a.mad_k
        )));
    }
    let opts = ReduceOptions {
        mad_k: a.mad_k,
        transform: transform(&a.transform)?,
        ..Default::default()
    };
    let text = read_text(&a.raw)?;
    let reduced = reduce_csv(&text, &opts).map_err(|e| measure_error(&a.raw, e))?;
    let output = reduced.output();
    let csv = &output.campaign_csv;
    if let Some(out) = &a.out {
        write_output(out, csv)?;
    }
    if a.json {
        outln!("{}", to_json(&output));
    } else if a.out.is_some() {
        out!("{}", reduce_text(&reduced.report));
    } else {
        // The campaign on standard output (for a pipe); the summary beside it.
        out!("{csv}");
        eprint!("{}", reduce_text(&reduced.report));
    }
    Ok(())
}

fn reduce_text(r: &ReduceReport) -> String {
    let mut s = format!(
        "{} bursts from {} samples, {} outlier(s) flagged and left out\n\
         pooled std per axis {} mm (thesis Table 4-3: 0.014, 0.002, 0.004)\n",
        r.poses.len(),
        r.samples,
        r.outliers,
        v3(r.pooled_std_mm, 4)
    );
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}

fn drift(a: DriftArgs) -> Result<(), CliError> {
    let opts = DriftOptions {
        max_points: a.points.max(1),
        transform: transform(&a.transform)?,
    };
    let text = read_text(&a.reference)?;
    let r = drift_csv(&text, &opts).map_err(|e| measure_error(&a.reference, e))?;
    if a.json {
        outln!("{}", to_json(&r));
    } else {
        out!("{}", drift_text(&r));
    }
    Ok(())
}

fn drift_text(r: &DriftReport) -> String {
    let mut s = format!(
        "{} readings over {:.2} h\n\
         rate          {} mm/h (std {})\n\
         drift         {} mm over the log\n\
         max deviation {} mm (peak to peak)\n\
         std           {} mm (about the line: {})\n",
        r.samples,
        r.duration_h,
        v3(r.rate_mm_per_h, 4),
        v3(r.rate_std_mm_per_h, 4),
        v3(r.drift_mm, 4),
        v3(r.max_deviation_mm, 4),
        v3(r.std_mm, 4),
        v3(r.residual_std_mm, 4)
    );
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}
