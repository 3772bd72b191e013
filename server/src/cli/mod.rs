//! Command line: argument definitions and dispatch. Each subcommand lives in its own module and
//! returns its JSON report; printing (text or `--json`) happens here.

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};

use kinematics::campaign::{parse_campaign, Campaign};
use kinematics::mdh::{MdhModel, RobotDescription};
use kinematics::workflow::request::split_list;
use kinematics::workflow::WorkflowError;
use kinematics::Model;

/// `print!` to standard output, except that a closed pipe (`paracal ... | head`) ends the
/// program quietly instead of panicking.
macro_rules! out {
    ($($t:tt)*) => { crate::cli::write_stdout(&format!($($t)*)) };
}

/// `println!` to standard output, with [`out!`]'s handling of a closed pipe.
macro_rules! outln {
    ($($t:tt)*) => { crate::cli::write_stdout(&format!("{}\n", format_args!($($t)*))) };
}

mod backup;
mod diagnose;
mod export;
mod identify;
mod import;
mod measure;
mod observability;
mod progress;
mod report;
mod selfcal;
mod simulate;
mod stiffness;
mod user;

#[derive(Debug, Parser)]
#[command(
    name = "paracal",
    version,
    about = "Calibration workbench for PARAGRIP arms and serial robots"
)]
pub struct Cli {
    /// Without a subcommand, `paracal` serves the workbench with the defaults of `serve`.
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Identify the model parameters of one arm from a campaign CSV.
    Identify(identify::IdentifyArgs),
    /// Report how a saved calibration does on another campaign.
    Evaluate(identify::EvaluateArgs),
    /// Find what the model lacks (gravity, transmission error, backlash, drift, ...), add it,
    /// and report the error before and after.
    Diagnose(diagnose::DiagnoseArgs),
    /// Observability indices of a pose set, and a better set proposed from the workspace.
    Observability(observability::ObservabilityArgs),
    /// Write a synthetic campaign for a chosen truth.
    Simulate(simulate::SimulateArgs),
    /// Self-calibration of the handling system: grasp points and wrist offsets (thesis 6).
    Selfcal(selfcal::SelfcalArgs),
    /// Write a calibration where it is used: a URDF, Universal Robots' kinematics YAML, or
    /// the parameter table (CSV or JSON).
    Export(export::ExportArgs),
    /// The report of a run a lab files: one self-contained HTML page (or PDF).
    Report(report::ReportArgs),
    /// Convert a public tracker campaign (jacobi, landgraf) into a campaign CSV.
    Import(import::ImportArgs),
    /// From raw CMM data to TCP positions: sphere fit, registration, burst reduction, drift.
    Measure(measure::MeasureArgs),
    /// The stiffness model (thesis section 5): solve a structure, the gravity sag map, the
    /// identification load cases, the influence analysis.
    Stiffness(stiffness::StiffnessArgs),
    /// A consistent copy of the database, also while the server runs.
    Backup(backup::BackupArgs),
    /// Bring the database back from a backup (the server stopped).
    Restore(backup::RestoreArgs),
    /// The users of a server and their roles: add (prints the token once), list, revoke.
    User(user::UserArgs),
    /// Serve the workbench: REST API, job runner and dashboard (the default).
    Serve(paracal::http::ServeArgs),
}

/// Options shared by the commands that pick a model and its free parameters.
#[derive(Debug, Clone, Args)]
pub struct ModelArgs {
    /// Kinematic model: serial (11 parameters), hybrid (14, four-bar closure), or a serial
    /// robot built in: ur5, ur10, wam.
    #[arg(long, default_value = "hybrid")]
    pub model: String,
    /// A serial robot of your own: its modified Denavit-Hartenberg table as JSON or TOML
    /// (docs/real-robots.md). Replaces --model.
    #[arg(long, value_name = "FILE", conflicts_with = "model")]
    pub model_file: Option<PathBuf>,
    /// Parameters to keep fixed at their nominal value, comma separated (e.g. dl1,dxaxis).
    #[arg(long, value_name = "NAMES")]
    pub fix: Option<String>,
    /// Parameters to identify that are fixed by default (e.g. dl4), comma separated.
    #[arg(long, value_name = "NAMES")]
    pub free: Option<String>,
}

impl ModelArgs {
    pub fn model(&self) -> Result<Box<dyn Model>, CliError> {
        match self.robot()? {
            Some(desc) => {
                let where_ = self
                    .model_file
                    .as_deref()
                    .unwrap_or(Path::new(""))
                    .display();
                let model =
                    MdhModel::new(desc).map_err(|e| CliError::input(format!("{where_}: {e}")))?;
                Ok(Box::new(model))
            }
            None => kinematics::model_by_name(&self.model).ok_or_else(|| {
                CliError::input(format!(
                    "unknown model '{}'; known models: {} (or --model-file robot.json)",
                    self.model,
                    kinematics::MODEL_NAMES.join(", ")
                ))
            }),
        }
    }

    /// The request's `model`: the name given, unless a robot file replaces it.
    pub fn model_name(&self) -> Option<String> {
        self.model_file.is_none().then(|| self.model.clone())
    }

    /// The request's `robot`: the description in `--model-file`, read and checked.
    pub fn robot(&self) -> Result<Option<RobotDescription>, CliError> {
        self.model_file.as_deref().map(load_robot).transpose()
    }

    pub fn fix(&self) -> Vec<String> {
        self.fix.as_deref().map(split_list).unwrap_or_default()
    }

    pub fn free(&self) -> Vec<String> {
        self.free.as_deref().map(split_list).unwrap_or_default()
    }
}

/// A robot description file: JSON, or TOML when the name ends in `.toml`.
pub fn load_robot(path: &Path) -> Result<RobotDescription, CliError> {
    let text = read_text(path)?;
    let where_ = shown(path);
    let format = if path.extension().is_some_and(|e| e == "toml") {
        paracal::robots::RobotFormat::Toml
    } else {
        paracal::robots::RobotFormat::Json
    };
    paracal::robots::parse_robot(&text, format)
        .map_err(|e| CliError::input(format!("{where_}: {e}")))
}

/// The model named on the command line, or the robot described in `file`.
pub fn load_model(name: &str, file: Option<&Path>) -> Result<Box<dyn Model>, CliError> {
    ModelArgs {
        model: name.to_string(),
        model_file: file.map(Path::to_path_buf),
        fix: None,
        free: None,
    }
    .model()
}

/// Milliseconds since the call, for the workflows' `now_ms`.
pub fn clock() -> impl Fn() -> f64 {
    let t0 = std::time::Instant::now();
    move || t0.elapsed().as_secs_f64() * 1e3
}

/// A workflow's error as the command line says it: a request field by its flag, a
/// campaign problem with the campaign's file name, a failure of the method as exit code 1.
pub fn workflow_error(e: WorkflowError, campaign: &Path) -> CliError {
    match e {
        WorkflowError::Field { field, message } => {
            CliError::input(format!("{}: {message}", flag_of(&field)))
        }
        WorkflowError::Campaign(m) => CliError::input(format!("{}: {m}", campaign.display())),
        WorkflowError::Failed(m) => CliError::failed(m),
    }
}

/// The command-line flag of a request field (`max_effects` is `--max-effects`).
pub fn flag_of(field: &str) -> String {
    match field {
        "robot" => "--model-file".into(),
        "calibration" => "--params".into(),
        f => format!("--{}", f.replace('_', "-")),
    }
}

/// An error for the user: bad input (exit code 2) or a failure of the method (exit code 1).
#[derive(Debug)]
pub struct CliError {
    message: String,
    code: u8,
}

impl CliError {
    pub fn input(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            code: 2,
        }
    }
    pub fn failed(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            code: 1,
        }
    }
    pub fn exit_code(&self) -> u8 {
        self.code
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// The files this command has read (canonical paths): `write_output` refuses to replace one
/// of them, so that `identify --out c.csv c.csv` cannot turn the campaign into its JSON.
static INPUTS: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

pub fn read_text(path: &Path) -> Result<String, CliError> {
    let bytes = if path == Path::new("-") {
        read_stdin()?
    } else {
        std::fs::read(path)
            .map_err(|e| CliError::input(format!("cannot read {}: {e}", path.display())))?
    };
    if let (Ok(c), Ok(mut inputs)) = (path.canonicalize(), INPUTS.lock()) {
        inputs.push(c);
    }
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..at];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |i| i + 1);
        // Characters, not bytes, before the bad one on its line (the prefix is valid UTF-8).
        let column = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
        CliError::input(format!(
            "{}: line {line}, column {column}: not UTF-8 text (byte {at} of the file is invalid); \
             export the file as UTF-8",
            shown(path)
        ))
    })
}

/// How a file read is named in messages: `-` is standard input.
pub fn shown(path: &Path) -> String {
    if path == Path::new("-") {
        "standard input".into()
    } else {
        path.display().to_string()
    }
}

/// Standard input, for a file named `-` (`paracal simulate | paracal identify -`); it can be
/// read once per command.
fn read_stdin() -> Result<Vec<u8>, CliError> {
    use std::io::Read;
    static READ: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    if READ.swap(true, std::sync::atomic::Ordering::SeqCst) {
        return Err(CliError::input(
            "'-' (standard input) is named twice: it can be read once; give the other as a file",
        ));
    }
    let mut bytes = Vec::new();
    std::io::stdin()
        .read_to_end(&mut bytes)
        .map_err(|e| CliError::input(format!("cannot read standard input: {e}")))?;
    Ok(bytes)
}

/// Reads a calibration file (the JSON of `identify`, or the `--out` file of `identify` or
/// `diagnose`), naming line and column when it is not one.
pub fn read_calibration(path: &Path) -> Result<kinematics::report::CalibrationFile, CliError> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| {
        // serde_json puts the place at the end of its message; it is given once, up front.
        let place = format!(" at line {} column {}", e.line(), e.column());
        let message = e.to_string();
        let message = message.strip_suffix(&place).unwrap_or(&message);
        CliError::input(format!(
            "{}: not a calibration file (line {}, column {}: {})",
            shown(path),
            e.line(),
            e.column(),
            kinematics::workflow::plain_serde(message)
        ))
    })
}

/// Reads and validates a campaign file; every error of the file is listed.
pub fn read_campaign(path: &Path) -> Result<Campaign, CliError> {
    let text = read_text(path)?;
    parse_campaign(&text)
        .map_err(|errors| CliError::input(format!("{}: {}", shown(path), csv_errors_text(&errors))))
}

/// "N error(s)" and the first 50, one per line with line and column.
pub fn csv_errors_text(errors: &[kinematics::campaign::CsvError]) -> String {
    let mut msg = format!("{} error(s)", errors.len());
    for e in errors.iter().take(50) {
        msg.push_str(&format!("\n  {e}"));
    }
    if errors.len() > 50 {
        msg.push_str(&format!("\n  ... and {} more", errors.len() - 50));
    }
    msg
}

pub fn write_output(path: &PathBuf, text: impl AsRef<[u8]>) -> Result<(), CliError> {
    if let (Ok(c), Ok(inputs)) = (path.canonicalize(), INPUTS.lock()) {
        if inputs.contains(&c) {
            return Err(CliError::input(format!(
                "--out {}: this command read that file; write the output to another file",
                path.display()
            )));
        }
    }
    // Something that is not a file (/dev/null, /dev/stdout, a named pipe) is written to as
    // it is: renamed over, a device would be replaced by a plain file (as root, /dev/null
    // itself; the sixteenth session's outside checks broke every later build that way).
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        return std::fs::write(path, text)
            .map_err(|e| CliError::input(format!("cannot write {}: {e}", path.display())));
    }
    // Write to a temporary file first and rename, so a failed write leaves no half file.
    let tmp = path.with_extension("tmp-paracal");
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            CliError::input(format!("cannot write {}: {e}", path.display()))
        })
}

/// Gives a report out: its JSON to the `--out` file when one is given, and on stdout the JSON
/// (`--json`) or the text for a person.
pub fn emit<T: serde::Serialize>(
    report: &T,
    out: Option<&PathBuf>,
    json: bool,
    text: impl FnOnce(&T) -> String,
) -> Result<(), CliError> {
    let j = to_json(report);
    if let Some(out) = out {
        write_output(out, &(j.clone() + "\n"))?;
    }
    if json {
        outln!("{j}");
    } else {
        out!("{}", text(report));
    }
    Ok(())
}

/// Writes `text` to standard output. A reader that went away (a closed pipe) ends the
/// program with success, as other command-line tools do; any other write error ends it with
/// a message.
pub fn write_stdout(text: &str) {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    if let Err(e) = stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to standard output: {e}");
        std::process::exit(1);
    }
}

pub fn to_json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Some(Command::Identify(a)) => identify::run_identify(a),
        Some(Command::Evaluate(a)) => identify::run_evaluate(a),
        Some(Command::Diagnose(a)) => diagnose::run(a),
        Some(Command::Observability(a)) => observability::run(a),
        Some(Command::Simulate(a)) => simulate::run(a),
        Some(Command::Selfcal(a)) => selfcal::run(a),
        Some(Command::Import(a)) => import::run(a),
        Some(Command::Export(a)) => export::run(a),
        Some(Command::Report(a)) => report::run(a),
        Some(Command::Measure(a)) => measure::run(a),
        Some(Command::Stiffness(a)) => stiffness::run(a),
        Some(Command::Backup(a)) => backup::run_backup(a),
        Some(Command::Restore(a)) => backup::run_restore(a),
        Some(Command::User(a)) => user::run(a),
        Some(Command::Serve(a)) => serve(a),
        None => serve(paracal::http::ServeArgs::from_env()),
    }
}

/// Runs the server on a multi-threaded runtime until Ctrl-C or SIGTERM. The command-line
/// subcommands stay synchronous; only `serve` starts a runtime.
fn serve(args: paracal::http::ServeArgs) -> Result<(), CliError> {
    let config = args.into_config().map_err(CliError::input)?;
    paracal::http::init_logging();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::failed(format!("cannot start the async runtime: {e}")))?;
    runtime
        .block_on(paracal::http::serve(config))
        .map_err(|e| CliError::failed(format!("{e:#}")))
}

#[cfg(test)]
mod tests {
    //! Every option of a workflow's command exists in its request and its job kind, and the
    //! other way round.

    use clap::CommandFactory;
    use kinematics::workflow::{
        DiagnoseRequest, EvaluateRequest, IdentifyRequest, ObservabilityRequest, Request,
    };

    /// The request fields a subcommand's flags map onto (`flag_of` in reverse), less the
    /// flags that only concern the command line's input and output.
    fn cli_fields(sub: &str, cli_only: &[&str]) -> Vec<String> {
        let cmd = super::Cli::command();
        let sub = cmd.find_subcommand(sub).expect("subcommand");
        let mut out: Vec<String> = sub
            .get_arguments()
            .filter(|a| !a.is_positional())
            .filter_map(|a| a.get_long())
            .filter(|l| !cli_only.contains(l))
            .map(|l| match l {
                "model-file" => "robot".to_string(),
                "params" => "calibration".to_string(),
                l => l.replace('-', "_"),
            })
            .collect();
        out.sort();
        out
    }

    fn sorted(list: impl IntoIterator<Item = impl ToString>) -> Vec<String> {
        let mut v: Vec<String> = list.into_iter().map(|s| s.to_string()).collect();
        v.sort();
        v
    }

    fn job_fields(kind: &str) -> Vec<String> {
        let k = paracal::http::registry::kind(kind).expect("kind");
        sorted(k.parameters().iter().map(|(n, _)| *n))
    }

    #[test]
    fn every_option_of_identify_diagnose_and_evaluate_is_in_the_cli_and_the_api() {
        for (sub, fields, extra) in [
            ("identify", IdentifyRequest::FIELDS, &[][..]),
            ("diagnose", DiagnoseRequest::FIELDS, &["validate"][..]),
            ("evaluate", EvaluateRequest::FIELDS, &["calibration"][..]),
        ] {
            let request = sorted(fields.iter().chain(extra));
            assert_eq!(
                cli_fields(sub, &["json", "out", "quiet"]),
                request,
                "paracal {sub} flags and the request differ"
            );
            assert_eq!(
                job_fields(sub),
                request,
                "the {sub} job's parameters and the request differ"
            );
        }
    }

    /// `observability` and the two jobs on its request (`select_poses` calls `select`
    /// `count`).
    #[test]
    fn every_option_of_observability_is_in_the_cli_and_both_jobs() {
        let request = sorted(ObservabilityRequest::FIELDS.iter());
        assert_eq!(cli_fields("observability", &["json"]), request);
        assert_eq!(job_fields("observability"), request);
        let renamed: Vec<String> = sorted(ObservabilityRequest::FIELDS.iter().map(|f| {
            if *f == "select" {
                "count"
            } else {
                f
            }
        }));
        assert_eq!(job_fields("select_poses"), renamed);
    }

    #[test]
    fn every_flag_maps_back_to_its_field() {
        for field in IdentifyRequest::FIELDS
            .iter()
            .chain(DiagnoseRequest::FIELDS)
        {
            let flag = super::flag_of(field);
            let back = match flag.as_str() {
                "--model-file" => "robot".to_string(),
                f => f.trim_start_matches("--").replace('-', "_"),
            };
            assert_eq!(&back, field);
        }
    }

    /// `--out` onto something that is not a file (here a named pipe; /dev/null is one such)
    /// writes into it: renamed over, the pipe or device was replaced by a plain file.
    #[test]
    fn an_output_that_is_not_a_file_is_written_into_not_replaced() {
        use std::io::Read;
        use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
        let dir = std::env::temp_dir().join(format!("paracal-fifo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("out");
        let _ = std::fs::remove_file(&fifo);
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if !made.is_ok_and(|s| s.success()) {
            eprintln!("skipped: mkfifo is not available");
            return;
        }
        // A reader that does not block on open (O_NONBLOCK), so that the writer's open
        // finds it.
        let mut reader = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(0o4000)
            .open(&fifo)
            .unwrap();
        super::write_output(&fifo, "calibration\n").unwrap();
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
        let mut got = String::new();
        reader.read_to_string(&mut got).unwrap();
        assert_eq!(got, "calibration\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
