//! `paracal backup` and `paracal restore`: a consistent copy of the lab's database while
//! the server runs, and the database brought back from one.
//!
//! SQLite:
//! - Backup is SQLite's `VACUUM INTO`: one read transaction, so the copy is the database at
//!   one instant even while jobs write, compacted, in a new file (an existing file is never
//!   overwritten). The copy is then opened and checked (`PRAGMA integrity_check`).
//! - Restore checks the copy first (integrity, a Paracal schema whose migrations this build
//!   knows), writes it beside the target and renames it into place, so a failed restore
//!   leaves the target as it was; then it migrates it to this build's schema. It refuses a
//!   database in use (its `-wal` or `-shm` file exists: a server has it open, or crashed
//!   with it open) unless forced.
//!
//! PostgreSQL (`postgres://` URLs; [`pg`]):
//! - Backup is `pg_dump --format=custom` (the file `pg_restore` reads) on a snapshot this
//!   process exported from a REPEATABLE READ transaction, in which it also counts the rows:
//!   the counts reported are those of the dump, whatever the servers write meanwhile.
//! - Restore is `pg_restore --clean --if-exists --single-transaction` into the target
//!   database (all or nothing), refused while other sessions use it unless forced; then this
//!   build's migrations.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{bail, Context};
use sqlx::sqlite::{SqliteConnectOptions, SqlitePoolOptions};
use sqlx::SqlitePool;

use crate::http::db;

pub mod pg;

/// What a backup or restore wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CopyReport {
    pub file: String,
    pub bytes: u64,
    /// Rows per table in the copy.
    pub tables: BTreeMap<String, i64>,
}

fn file_of(url: &str) -> anyhow::Result<PathBuf> {
    let options =
        SqliteConnectOptions::from_str(url).with_context(|| format!("bad database URL '{url}'"))?;
    Ok(options.get_filename().to_path_buf())
}

async fn open_existing(path: &Path, read_only: bool) -> anyhow::Result<SqlitePool> {
    if !path.is_file() {
        bail!("{}: no such database file", path.display());
    }
    let options = SqliteConnectOptions::new()
        .filename(path)
        .create_if_missing(false)
        .read_only(read_only)
        .foreign_keys(true);
    SqlitePoolOptions::new()
        .max_connections(1)
        .connect_with(options)
        .await
        .with_context(|| format!("cannot open {}", path.display()))
}

/// `PRAGMA integrity_check` and the row counts; an error when the file is not a sound
/// Paracal database.
async fn check(db: &SqlitePool, path: &Path) -> anyhow::Result<BTreeMap<String, i64>> {
    let (ok,): (String,) = sqlx::query_as("PRAGMA integrity_check")
        .fetch_one(db)
        .await
        .with_context(|| format!("{}: not an SQLite database", path.display()))?;
    if ok != "ok" {
        bail!("{}: the integrity check failed: {ok}", path.display());
    }
    let has_schema: Option<(String,)> = sqlx::query_as(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name = 'campaigns'",
    )
    .fetch_optional(db)
    .await?;
    if has_schema.is_none() {
        bail!(
            "{}: not a Paracal database (no campaigns table)",
            path.display()
        );
    }
    // Every table the file has (an older backup lacks the newer ones).
    let tables: Vec<(String,)> = sqlx::query_as(db::list_tables_sql(db::Engine::Sqlite))
        .fetch_all(db)
        .await?;
    let mut out = BTreeMap::new();
    for (t,) in tables {
        let (n,): (i64,) = sqlx::query_as(&db::count_rows_sql(&t))
            .fetch_one(db)
            .await
            .with_context(|| format!("{}: cannot count the rows of {t}", path.display()))?;
        out.insert(t, n);
    }
    Ok(out)
}

/// Copies the database at `database_url` into the new file `out`, consistently while a
/// server may be writing.
pub async fn backup(database_url: &str, out: &Path) -> anyhow::Result<CopyReport> {
    if db::Engine::of_url(database_url)? == db::Engine::Postgres {
        return pg::backup(database_url, out).await;
    }
    let source = file_of(database_url)?;
    if out.exists() {
        bail!(
            "{}: the file exists; a backup never overwrites one",
            out.display()
        );
    }
    let db = open_existing(&source, false).await?;
    check(&db, &source).await?;
    let target = out
        .to_str()
        .with_context(|| format!("{}: the path is not UTF-8", out.display()))?;
    sqlx::query("VACUUM INTO $1")
        .bind(target)
        .execute(&db)
        .await
        .with_context(|| format!("cannot write the backup {}", out.display()))?;
    db.close().await;
    let copy = open_existing(out, true).await?;
    let tables = check(&copy, out).await?;
    copy.close().await;
    Ok(CopyReport {
        file: out.display().to_string(),
        bytes: std::fs::metadata(out)?.len(),
        tables,
    })
}

/// Brings the backup `from` back as the database at `database_url`.
pub async fn restore(database_url: &str, from: &Path, force: bool) -> anyhow::Result<CopyReport> {
    if db::Engine::of_url(database_url)? == db::Engine::Postgres {
        return pg::restore(database_url, from, force).await;
    }
    let target = file_of(database_url)?;
    let copy = open_existing(from, true).await?;
    check(&copy, from).await?;
    // A backup made by a newer Paracal has migrations this build does not know.
    let applied: Vec<(i64,)> = sqlx::query_as("SELECT version FROM _sqlx_migrations")
        .fetch_all(&copy)
        .await
        .with_context(|| format!("{}: no migration table", from.display()))?;
    copy.close().await;
    let known: Vec<i64> = db::SQLITE_MIGRATOR.iter().map(|m| m.version).collect();
    if let Some((v,)) = applied.iter().find(|(v,)| !known.contains(v)) {
        bail!(
            "{}: made by a newer Paracal (migration {v} is unknown to this one)",
            from.display()
        );
    }
    let side = |ext: &str| PathBuf::from(format!("{}{ext}", target.display()));
    let in_use: Vec<PathBuf> = ["-wal", "-shm"]
        .iter()
        .map(|e| side(e))
        .filter(|p| p.exists())
        .collect();
    if !in_use.is_empty() && !force {
        bail!(
            "{}: the database is in use ({} exists): stop the server first, or give --force \
             if it crashed",
            target.display(),
            in_use[0].display()
        );
    }
    if let Some(dir) = target.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
    }
    let tmp = side(".restore-tmp");
    std::fs::copy(from, &tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::File::open(&tmp).and_then(|f| f.sync_all())?;
    for p in &in_use {
        let _ = std::fs::remove_file(p);
    }
    if let Err(e) = std::fs::rename(&tmp, &target) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("cannot replace {}", target.display()));
    }
    let pool = db::connect(database_url, 2).await?;
    db::migrate(&pool).await?;
    pool.close().await;
    let copy = open_existing(&target, true).await?;
    let tables = check(&copy, &target).await?;
    copy.close().await;
    Ok(CopyReport {
        file: target.display().to_string(),
        bytes: std::fs::metadata(&target)?.len(),
        tables,
    })
}
