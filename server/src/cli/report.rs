//! `paracal report RUN.json --out run.html [--pdf]`: the page a lab files for a run (a job
//! as `GET /api/jobs/{id}` gives it, or the JSON of `identify`, `diagnose`, `evaluate`, or a
//! calibration file). The page is `paracal::report`; this reads and writes.

use std::path::PathBuf;

use clap::Args;

use paracal::report::{html, pdf, Run};

use super::{read_text, CliError};

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Write the page (or with --pdf the PDF) here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the page to PDF through headless Chromium.
    #[arg(long)]
    pub pdf: bool,
    /// The job or result JSON.
    pub run: PathBuf,
}

pub fn run(a: ReportArgs) -> Result<(), CliError> {
    let text = read_text(&a.run)?;
    let source = a.run.display().to_string();
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        CliError::input(format!(
            "{source}: not JSON (line {}, column {}: {e})",
            e.line(),
            e.column()
        ))
    })?;
    let run = Run::from_json(&v, &source).map_err(CliError::input)?;
    let page = html(&run, &paracal::http::db::now());
    if a.pdf {
        let Some(out) = &a.out else {
            return Err(CliError::input("--pdf writes a file: give --out run.pdf"));
        };
        let bytes = pdf(&page).map_err(CliError::failed)?;
        return super::write_output(out, &bytes);
    }
    match &a.out {
        Some(out) => super::write_output(out, &page),
        None => {
            out!("{page}");
            Ok(())
        }
    }
}
