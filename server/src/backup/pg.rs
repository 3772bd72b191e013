//! Backup and restore of a PostgreSQL database with the PostgreSQL client tools
//! (`pg_dump`, `pg_restore`), found on the PATH or in Debian's `/usr/lib/postgresql/N/bin`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;

use anyhow::{bail, Context};
use sqlx::Row;

use super::CopyReport;
use crate::http::db::{self, Db};

/// A PostgreSQL client program: the PATH first, then the newest Debian server folder.
pub fn tool(name: &str) -> anyhow::Result<PathBuf> {
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            let p = dir.join(name);
            if p.is_file() {
                return Ok(p);
            }
        }
    }
    let mut versions: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let v = e.file_name().to_str()?.parse::<u32>().ok()?;
            let p = e.path().join("bin").join(name);
            p.is_file().then_some((v, p))
        })
        .collect();
    versions.sort();
    match versions.pop() {
        Some((_, p)) => Ok(p),
        None => bail!(
            "{name} not found: install the PostgreSQL client tools (Debian: postgresql-client)"
        ),
    }
}

/// Rows per table of the Paracal schema (the migration table aside), in the transaction or
/// pool given.
async fn counts(conn: &mut sqlx::AnyConnection) -> anyhow::Result<BTreeMap<String, i64>> {
    let tables = sqlx::query(db::list_tables_sql(db::Engine::Postgres))
        .fetch_all(&mut *conn)
        .await?;
    let mut out = BTreeMap::new();
    for row in tables {
        let t: String = row.try_get(0)?;
        let (n,): (i64,) = sqlx::query_as(&db::count_rows_sql(&t))
            .fetch_one(&mut *conn)
            .await?;
        out.insert(t, n);
    }
    if !out.contains_key("campaigns") {
        bail!("not a Paracal database (no campaigns table)");
    }
    Ok(out)
}

/// Runs a client tool, its standard error in the error when it fails. The URL goes in the
/// `--dbname` argument, which both tools take as a connection string.
async fn run(name: &str, args: &[&str]) -> anyhow::Result<String> {
    let out = tokio::process::Command::new(tool(name)?)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .await
        .with_context(|| format!("cannot run {name}"))?;
    if !out.status.success() {
        bail!(
            "{name} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The migration versions recorded in a dump (the data of its `_sqlx_migrations` table).
async fn dumped_migrations(file: &str) -> anyhow::Result<Vec<i64>> {
    let sql = run(
        "pg_restore",
        &["--data-only", "--table=_sqlx_migrations", "--file=-", file],
    )
    .await?;
    let mut versions = Vec::new();
    let mut in_copy = false;
    for line in sql.lines() {
        if line.starts_with("COPY ") && line.contains("_sqlx_migrations") {
            in_copy = true;
        } else if in_copy && line == "\\." {
            break;
        } else if in_copy {
            if let Some(Ok(v)) = line.split('\t').next().map(str::parse::<i64>) {
                versions.push(v);
            }
        }
    }
    Ok(versions)
}

/// `pg_dump` of the database on a snapshot exported here, with the row counts of that
/// snapshot.
pub async fn backup(database_url: &str, out: &Path) -> anyhow::Result<CopyReport> {
    if out.exists() {
        bail!(
            "{}: the file exists; a backup never overwrites one",
            out.display()
        );
    }
    let target = out
        .to_str()
        .with_context(|| format!("{}: the path is not UTF-8", out.display()))?;
    let pool = db::connect(database_url, 2).await?;
    let mut tx = pool.begin().await?;
    sqlx::query("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
        .execute(&mut *tx)
        .await?;
    let (snapshot,): (String,) = sqlx::query_as("SELECT pg_export_snapshot()")
        .fetch_one(&mut *tx)
        .await?;
    let tables = counts(&mut tx).await;
    let dumped = match &tables {
        Ok(_) => {
            run(
                "pg_dump",
                &[
                    "--format=custom",
                    "--no-owner",
                    "--snapshot",
                    &snapshot,
                    "--file",
                    target,
                    "--dbname",
                    database_url,
                ],
            )
            .await
        }
        Err(_) => Ok(String::new()),
    };
    // The snapshot lives as long as the transaction: end it only after pg_dump.
    tx.rollback().await?;
    pool.close().await;
    let tables = tables.with_context(|| db::redact(database_url))?;
    if let Err(e) = dumped {
        let _ = std::fs::remove_file(out);
        return Err(e).with_context(|| format!("cannot write the backup {}", out.display()));
    }
    Ok(CopyReport {
        file: out.display().to_string(),
        bytes: std::fs::metadata(out)?.len(),
        tables,
    })
}

/// `pg_restore` of a backup into the database (replacing its Paracal tables in one
/// transaction), then this build's migrations.
pub async fn restore(database_url: &str, from: &Path, force: bool) -> anyhow::Result<CopyReport> {
    if !from.is_file() {
        bail!("{}: no such backup file", from.display());
    }
    let file = from
        .to_str()
        .with_context(|| format!("{}: the path is not UTF-8", from.display()))?;
    // The file must be a dump (the header pg_restore --list reads) before anything changes.
    run("pg_restore", &["--list", file])
        .await
        .with_context(|| format!("{}: not a pg_dump archive", from.display()))?;
    let applied = dumped_migrations(file).await?;
    if applied.is_empty() {
        bail!(
            "{}: not a Paracal backup (no migration table)",
            from.display()
        );
    }
    if let Some(v) = applied
        .iter()
        .find(|v| db::POSTGRES_MIGRATOR.iter().all(|m| m.version != **v))
    {
        bail!(
            "{}: made by a newer Paracal (migration {v} is unknown to this one)",
            from.display()
        );
    }
    let pool: Db = db::connect(database_url, 2).await?;
    let (others,): (i64,) = sqlx::query_as(
        "SELECT COUNT(*) FROM pg_stat_activity
         WHERE datname = current_database() AND pid <> pg_backend_pid()",
    )
    .fetch_one(&pool)
    .await?;
    // The pool's own second connection may be open too.
    if others > 1 && !force {
        pool.close().await;
        bail!(
            "{}: the database is in use ({others} other sessions): stop the servers first, or \
             give --force",
            db::redact(database_url)
        );
    }
    pool.close().await;
    let _ = run(
        "pg_restore",
        &[
            "--clean",
            "--if-exists",
            "--no-owner",
            "--single-transaction",
            "--exit-on-error",
            "--dbname",
            database_url,
            file,
        ],
    )
    .await?;
    let pool = db::connect(database_url, 2).await?;
    db::migrate(&pool).await?;
    let tables = counts(&mut *pool.acquire().await?).await?;
    pool.close().await;
    Ok(CopyReport {
        file: db::redact(database_url),
        bytes: std::fs::metadata(from)?.len(),
        tables,
    })
}
