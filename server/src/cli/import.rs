//! `paracal import jacobi|landgraf FILE`: converts a public tracker campaign into the
//! project's campaign CSV (shared/spec/DATA.md, serial robots), on standard output or into
//! `--out`. The conversion itself is `kinematics::import`; this only reads and writes.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use kinematics::campaign::write_campaign;
use kinematics::import::{jacobi, landgraf, landgraf_setups, DifSign, Imported};

use super::{read_text, write_output, CliError};

#[derive(Debug, Args)]
pub struct ImportArgs {
    #[command(subcommand)]
    pub format: ImportFormat,
}

#[derive(Debug, Subcommand)]
pub enum ImportFormat {
    /// Jacobi 2025 `grid.csv` (UR5 or WAM): targets, differences, commanded joints.
    Jacobi(JacobiArgs),
    /// Landgraf 2021 measurement file (UR10): `;` separated, decimal commas, tracker frame.
    Landgraf(LandgrafArgs),
}

#[derive(Debug, Args)]
pub struct JacobiArgs {
    /// Robot of the file: ur5 (6 joints) or wam (7 joints).
    #[arg(long, default_value = "ur5")]
    pub robot: String,
    /// How `dif` relates measured and target: target-minus-measured (the source's
    /// definition) or measured-minus-target.
    #[arg(long, default_value = "target-minus-measured")]
    pub dif: String,
    /// Write the campaign here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The grid.csv file.
    pub file: PathBuf,
}

#[derive(Debug, Args)]
pub struct LandgrafArgs {
    /// Robot of the file (its nominal model registers tracker to base).
    #[arg(long, default_value = "ur10")]
    pub robot: String,
    /// Write the campaign here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The measurements_*.csv file, or several: one campaign with a `setup` per file (each
    /// registered on its own, the robot's parameters shared). A setup is named after its
    /// file's folder (`Series_A`), or the file name when folders repeat.
    #[arg(required = true, num_args = 1..)]
    pub files: Vec<PathBuf>,
}

/// Setup labels of the files: their folders' names when those differ, else their names.
fn setup_labels(files: &[PathBuf]) -> Vec<String> {
    let name = |p: Option<&std::ffi::OsStr>| p.map(|s| s.to_string_lossy().to_string());
    let folders = files
        .iter()
        .map(|f| name(f.parent().and_then(|d| d.file_name())))
        .collect();
    let stems = files.iter().map(|f| name(f.file_stem())).collect();
    kinematics::import::setup_labels(&[folders, stems], files.len())
}

fn robot(format: &str, name: &str) -> Result<kinematics::mdh::MdhModel, CliError> {
    kinematics::import::robot_for(format, Some(name))
        .map_err(|e| CliError::input(format!("--robot: {e}")))
}

fn finish(
    path: &std::path::Path,
    result: Result<Imported, Vec<kinematics::campaign::CsvError>>,
    out: Option<&PathBuf>,
) -> Result<(), CliError> {
    let imported = result.map_err(|errors| {
        let mut msg = format!("{}: {} error(s)", path.display(), errors.len());
        for e in errors.iter().take(50) {
            msg.push_str(&format!("\n  {e}"));
        }
        if errors.len() > 50 {
            msg.push_str(&format!("\n  ... and {} more", errors.len() - 50));
        }
        CliError::input(msg)
    })?;
    // Notes go to standard error so that standard output stays a clean CSV.
    for n in &imported.notes {
        eprintln!("{}: {n}", path.display());
    }
    let csv = write_campaign(&imported.campaign);
    match out {
        Some(out) => write_output(out, &csv),
        None => {
            out!("{csv}");
            Ok(())
        }
    }
}

pub fn run(a: ImportArgs) -> Result<(), CliError> {
    match a.format {
        ImportFormat::Jacobi(a) => {
            let model = robot("jacobi", &a.robot)?;
            let sign =
                DifSign::from_name(&a.dif).map_err(|e| CliError::input(format!("--dif: {e}")))?;
            let text = read_text(&a.file)?;
            finish(&a.file, jacobi(&text, &model, sign), a.out.as_ref())
        }
        ImportFormat::Landgraf(a) => {
            let model = robot("landgraf", &a.robot)?;
            if let [file] = &a.files[..] {
                let text = read_text(file)?;
                return finish(file, landgraf(&text, &model), a.out.as_ref());
            }
            let texts = a
                .files
                .iter()
                .map(|f| read_text(f))
                .collect::<Result<Vec<_>, _>>()?;
            let labels = setup_labels(&a.files);
            let files: Vec<(String, &str)> = labels
                .into_iter()
                .zip(texts.iter().map(String::as_str))
                .collect();
            match landgraf_setups(&files, &model) {
                Ok(imported) => finish(&a.files[0], Ok(imported), a.out.as_ref()),
                Err((k, errors)) => finish(&a.files[k], Err(errors), a.out.as_ref()),
            }
        }
    }
}
