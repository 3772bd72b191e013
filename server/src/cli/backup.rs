//! `paracal backup --out FILE` and `paracal restore FILE`: the database copied while the
//! server runs, and brought back (`paracal::backup`).

use std::path::PathBuf;

use clap::Args;

use super::{to_json, CliError};

#[derive(Debug, Args)]
pub struct BackupArgs {
    /// The database to copy (as `serve --database`).
    #[arg(
        long,
        env = "PARACAL_DATABASE_URL",
        default_value = "sqlite://paracal.db"
    )]
    pub database: String,
    /// The new file to write; an existing file is never overwritten.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct RestoreArgs {
    /// The database to bring back (as `serve --database`); replaced when it exists.
    #[arg(
        long,
        env = "PARACAL_DATABASE_URL",
        default_value = "sqlite://paracal.db"
    )]
    pub database: String,
    /// Replace a database that looks in use (its -wal or -shm file exists), e.g. after a
    /// crash. Never while a server runs on it.
    #[arg(long)]
    pub force: bool,
    #[arg(long)]
    pub json: bool,
    /// The backup file (`paracal backup --out`).
    pub from: PathBuf,
}

fn runtime() -> Result<tokio::runtime::Runtime, CliError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::failed(format!("cannot start the async runtime: {e}")))
}

fn print(r: &paracal::backup::CopyReport, json: bool, what: &str) {
    if json {
        outln!("{}", to_json(r));
        return;
    }
    let rows: i64 = r
        .tables
        .iter()
        .filter(|(t, _)| !t.starts_with('_'))
        .map(|(_, n)| n)
        .sum();
    outln!("{what} {} ({} bytes, {rows} rows):", r.file, r.bytes);
    for (t, n) in &r.tables {
        outln!("  {t:<24} {n}");
    }
}

pub fn run_backup(a: BackupArgs) -> Result<(), CliError> {
    let r = runtime()?
        .block_on(paracal::backup::backup(&a.database, &a.out))
        .map_err(|e| CliError::input(format!("{e:#}")))?;
    print(&r, a.json, "wrote");
    Ok(())
}

pub fn run_restore(a: RestoreArgs) -> Result<(), CliError> {
    let r = runtime()?
        .block_on(paracal::backup::restore(&a.database, &a.from, a.force))
        .map_err(|e| CliError::input(format!("{e:#}")))?;
    print(&r, a.json, "restored");
    Ok(())
}
