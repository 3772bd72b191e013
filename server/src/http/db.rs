//! The database: connection pool, migrations and the small helpers every resource uses.
//!
//! SQLite in WAL mode: readers never wait for the writer, so the API answers reads while an
//! upload or a job writes. Queries are the runtime `sqlx::query` functions (no database at
//! compile time) with `$n` placeholders, which SQLite and PostgreSQL both read.

use std::str::FromStr;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::SqlitePool;

/// Embedded at compile time from the top-level `migrations/` (see build.rs).
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// Opens the database, creating the file when missing. Foreign keys are enforced (sqlx turns
/// them on for every connection; set here too so the intent is visible).
pub async fn connect(url: &str, max_connections: u32) -> anyhow::Result<SqlitePool> {
    if url.contains(":memory:") || url.contains("mode=memory") {
        // Each pooled connection would get its own empty database: jobs would not see the
        // campaigns the requests stored.
        anyhow::bail!("an in-memory database cannot be shared by the pool; use a file");
    }
    let options = SqliteConnectOptions::from_str(url)
        .with_context(|| format!("bad database URL '{url}'"))?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        // NORMAL is durable in WAL mode except for the last commits on a power cut.
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        // Writers queue behind each other (uploads, job progress); wait rather than fail.
        .busy_timeout(Duration::from_secs(30));
    // SQLite creates the file but not its folder (`sqlite://data/paracal.db`).
    if let Some(dir) = options.get_filename().parent() {
        if !dir.as_os_str().is_empty() && !dir.exists() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create the folder {}", dir.display()))?;
        }
    }
    SqlitePoolOptions::new()
        .max_connections(max_connections.max(2))
        .acquire_timeout(Duration::from_secs(30))
        .connect_with(options)
        .await
        .with_context(|| format!("cannot open the database '{url}'"))
}

pub async fn migrate(db: &SqlitePool) -> anyhow::Result<()> {
    MIGRATOR
        .run(db)
        .await
        .context("cannot migrate the database")
}

/// The current time as RFC 3339 UTC with milliseconds (`2025-01-31T12:00:00.123Z`): sorts as
/// text, reads in any language, fits SQLite's TEXT and PostgreSQL's TIMESTAMPTZ.
pub fn now() -> String {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or(Duration::ZERO);
    format_utc(d.as_secs() as i64, d.subsec_millis())
}

/// Unix seconds to a calendar date (H. Hinnant's `civil_from_days`), without a date crate.
fn format_utc(secs: i64, millis: u32) -> String {
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let (h, m, s) = (rem / 3600, (rem % 3600) / 60, rem % 60);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}.{millis:03}Z")
}

/// True when the error is a UNIQUE constraint violation (a race the checks before the insert
/// could not see, e.g. two uploads of the same rows at once).
pub fn is_unique_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.is_unique_violation())
}

/// Row counts of every table, for tests and `/api/health`: proof that a rejected request
/// stored nothing.
pub async fn table_counts(db: &SqlitePool) -> Result<Vec<(String, i64)>, sqlx::Error> {
    let mut out = Vec::new();
    for table in [
        "campaigns",
        "arms",
        "measurement_sets",
        "measurements",
        "jobs",
        "job_inputs",
        "results",
        "raw_files",
        "job_raw_inputs",
        "robots",
        "archived_campaigns",
        "archived_sets",
        "audit_log",
        "users",
    ] {
        let (n,): (i64,) = sqlx::query_as(&format!("SELECT COUNT(*) FROM {table}"))
            .fetch_one(db)
            .await?;
        out.push((table.to_string(), n));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::format_utc;

    #[test]
    fn dates_format_as_rfc3339() {
        assert_eq!(format_utc(0, 0), "1970-01-01T00:00:00.000Z");
        assert_eq!(format_utc(951_782_400, 5), "2000-02-29T00:00:00.005Z");
        assert_eq!(format_utc(1_767_225_599, 999), "2025-12-31T23:59:59.999Z");
        assert_eq!(format_utc(4_107_542_400, 0), "2100-03-01T00:00:00.000Z");
    }
}
