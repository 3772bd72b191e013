//! `paracal export urdf|ur-kinematics|table CALIBRATION`: a saved calibration (the JSON of
//! `identify`, or the `--out` file of `identify` or `diagnose`) in a file a controller, ROS
//! or a quality record reads. The conversion is `kinematics::export`; this reads and writes.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use kinematics::export::{export, ExportFormat};

use super::{read_calibration, write_output, CliError};

#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(subcommand)]
    pub format: ExportKind,
}

#[derive(Debug, Subcommand)]
pub enum ExportKind {
    /// The serial robot as a URDF: identified joint origins, base frame and tool point as
    /// fixed joints (m, rad).
    Urdf(ExportFile),
    /// The `kinematics_parameters_file` YAML of Universal Robots' `ur_description`.
    UrKinematics(ExportFile),
    /// Every parameter with unit and standard deviation; for serial robots the absolute MDH
    /// table.
    Table(TableArgs),
}

#[derive(Debug, Args)]
pub struct ExportFile {
    /// Write the export here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The calibration file.
    pub calibration: PathBuf,
}

#[derive(Debug, Args)]
pub struct TableArgs {
    /// csv or json.
    #[arg(long, default_value = "csv")]
    pub format: String,
    #[command(flatten)]
    pub file: ExportFile,
}

pub fn run(a: ExportArgs) -> Result<(), CliError> {
    let (format, file) = match a.format {
        ExportKind::Urdf(f) => (ExportFormat::Urdf, f),
        ExportKind::UrKinematics(f) => (ExportFormat::UrKinematics, f),
        ExportKind::Table(t) => (
            match t.format.as_str() {
                "csv" => ExportFormat::TableCsv,
                "json" => ExportFormat::TableJson,
                other => return Err(CliError::input(format!("--format {other}: csv or json"))),
            },
            t.file,
        ),
    };
    let calib = read_calibration(&file.calibration)?;
    let source = file.calibration.display().to_string();
    let out =
        export(&calib, format, &source).map_err(|e| CliError::input(format!("{source}: {e}")))?;
    for w in &out.warnings {
        eprintln!("warning: {w}");
    }
    match &file.out {
        Some(path) => write_output(path, &out.text),
        None => {
            out!("{}", out.text);
            Ok(())
        }
    }
}
