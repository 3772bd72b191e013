//! The database: connection pool, migrations and the small helpers every resource uses.
//!
//! Two engines behind one pool type ([`Db`], sqlx's `Any` driver), chosen by the URL:
//! - **SQLite** (`sqlite://paracal.db`), the embedded default: WAL mode, so readers never
//!   wait for the writer and the API answers reads while an upload or a job writes.
//! - **PostgreSQL** (`postgres://user@host/db`), for several servers on one database.
//!
//! Queries are the runtime `sqlx::query` functions (no database at compile time) with `$n`
//! placeholders, which both engines read, and keep to SQL both accept; the few statements
//! that differ ask [`engine`]. The schemas are twins: `migrations/sqlite` and
//! `migrations/postgres` hold one file per version each, with BIGINT for INTEGER, DOUBLE
//! PRECISION for REAL and identity ids for rowids; timestamps are RFC 3339 text and flags
//! 0/1 integers on both, so every query returns the same values (the `Any` driver decodes
//! neither NUMERIC nor TIMESTAMPTZ: sums are cast to BIGINT).

use std::collections::BTreeMap;
use std::str::FromStr;
use std::sync::Once;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use sqlx::any::{AnyConnectOptions, AnyPoolOptions};
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{AnyPool, ConnectOptions, Executor};

/// The pool every resource, job and command uses, on either engine.
pub type Db = AnyPool;

/// A transaction on [`Db`].
pub type Tx<'c> = sqlx::Transaction<'c, sqlx::Any>;

/// Embedded at compile time from `migrations/sqlite` (see build.rs).
pub static SQLITE_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/sqlite");

/// Embedded at compile time from `migrations/postgres`: the same versions.
pub static POSTGRES_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/postgres");

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Sqlite,
    Postgres,
}

impl Engine {
    /// The engine a database URL names; an error naming the URL for any other scheme.
    pub fn of_url(url: &str) -> anyhow::Result<Engine> {
        let scheme = url.split(':').next().unwrap_or_default();
        match scheme {
            "sqlite" => Ok(Engine::Sqlite),
            "postgres" | "postgresql" => Ok(Engine::Postgres),
            // A plain path is most likely a SQLite file: say how to name it, rather than
            // guess (a path may hold a colon).
            // Only for what looks like a path: no credentials (`user:secret@host`) or
            // keywords (`password=...`) to repeat.
            _ if !url.contains("://") && !url.contains('@') && !url.contains('=') => anyhow::bail!(
                "bad database URL '{}': it must start with sqlite: or postgres: (for a SQLite \
                 file at that path: sqlite://{})",
                redact(url),
                url
            ),
            _ => anyhow::bail!(
                "bad database URL '{}': it must start with sqlite: or postgres:",
                redact(url)
            ),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Engine::Sqlite => "sqlite",
            Engine::Postgres => "postgres",
        }
    }
}

/// The engine of an open pool.
pub fn engine(db: &Db) -> Engine {
    match db.connect_options().database_url.scheme() {
        "postgres" | "postgresql" => Engine::Postgres,
        _ => Engine::Sqlite,
    }
}

/// A database URL without its password, for messages and logs.
pub fn redact(url: &str) -> String {
    match url::Url::parse(url) {
        Ok(mut u) if u.password().is_some() => {
            let _ = u.set_password(Some("***"));
            u.to_string()
        }
        Ok(u) if u.has_host() => u.to_string(),
        // Not a URL with an authority (`user:secret@host/db` without its scheme, a keyword
        // DSN): mask what may be a password all the same.
        _ => {
            let mut out = url.to_string();
            if let (Some(colon), Some(at)) = (out.find(':'), out.rfind('@')) {
                if colon < at {
                    out.replace_range(colon + 1..at, "***");
                }
            }
            out.split(' ')
                .map(|w| match w.split_once('=') {
                    Some((k, _)) if k.eq_ignore_ascii_case("password") => format!("{k}=***"),
                    _ => w.to_string(),
                })
                .collect::<Vec<_>>()
                .join(" ")
        }
    }
}

/// Opens the database. SQLite: creates the file (and its folder) when missing, WAL mode,
/// foreign keys on. PostgreSQL: the database must exist (`createdb`).
pub async fn connect(url: &str, max_connections: u32) -> anyhow::Result<Db> {
    static DRIVERS: Once = Once::new();
    DRIVERS.call_once(sqlx::any::install_default_drivers);
    let engine = Engine::of_url(url)?;
    let options = match engine {
        Engine::Sqlite => sqlite_options(url)?,
        Engine::Postgres => AnyConnectOptions::from_str(url)
            .with_context(|| format!("bad database URL '{}'", redact(url)))?,
    };
    AnyPoolOptions::new()
        .max_connections(max_connections.max(2))
        .acquire_timeout(Duration::from_secs(30))
        .after_connect(move |conn, _| {
            Box::pin(async move {
                if engine == Engine::Sqlite {
                    // NORMAL is durable in WAL mode except for the last commits on a power
                    // cut. Writers queue behind each other (uploads, job progress): wait
                    // rather than fail. Foreign keys: sqlx turns them on for every
                    // connection; set here too so the intent is visible.
                    conn.execute(
                        "PRAGMA journal_mode = WAL; PRAGMA synchronous = NORMAL;
                         PRAGMA busy_timeout = 30000; PRAGMA foreign_keys = ON;",
                    )
                    .await?;
                }
                Ok(())
            })
        })
        .connect_with(options)
        .await
        .with_context(|| format!("cannot open the database '{}'", redact(url)))
}

/// The SQLite URL as `Any` options that create the file, after the checks `Any` cannot do.
fn sqlite_options(url: &str) -> anyhow::Result<AnyConnectOptions> {
    if url.contains(":memory:") || url.contains("mode=memory") {
        // Each pooled connection would get its own empty database: jobs would not see the
        // campaigns the requests stored.
        anyhow::bail!("an in-memory database cannot be shared by the pool; use a file");
    }
    let options = SqliteConnectOptions::from_str(url)
        .with_context(|| format!("bad database URL '{url}'"))?
        .create_if_missing(true);
    // SQLite creates the file but not its folder (`sqlite://data/paracal.db`).
    if let Some(dir) = options.get_filename().parent() {
        if !dir.as_os_str().is_empty() && !dir.exists() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create the folder {}", dir.display()))?;
        }
    }
    AnyConnectOptions::from_url(&options.to_url_lossy())
        .with_context(|| format!("bad database URL '{url}'"))
}

/// Applies the migrations of the pool's engine.
pub async fn migrate(db: &Db) -> anyhow::Result<()> {
    migrator(engine(db))
        .run(db)
        .await
        .context("cannot migrate the database")
}

pub fn migrator(engine: Engine) -> &'static sqlx::migrate::Migrator {
    match engine {
        Engine::Sqlite => &SQLITE_MIGRATOR,
        Engine::Postgres => &POSTGRES_MIGRATOR,
    }
}

/// The current time as RFC 3339 UTC with milliseconds (`2025-01-31T12:00:00.123Z`): sorts as
/// text, reads in any language, fits SQLite's TEXT and PostgreSQL's TIMESTAMPTZ.
pub fn now() -> String {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or(Duration::ZERO);
    format_utc(d.as_secs() as i64, d.subsec_millis())
}

/// The time `ago` before now, formatted as [`now`].
pub fn time_ago(ago: Duration) -> String {
    let d = SystemTime::now()
        .checked_sub(ago)
        .unwrap_or(UNIX_EPOCH)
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

/// The constraints whose violation means something to the client: a foreign key (the row
/// referred to was deleted meanwhile, or is still used), a UNIQUE key (a name taken, a race
/// the checks before the insert could not see, e.g. two uploads of the same rows at once).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Violation {
    ForeignKey,
    Unique,
}

/// True when the error is a violation of that kind of constraint, on either engine.
pub fn violates(e: &sqlx::Error, violation: Violation) -> bool {
    match (e, violation) {
        (sqlx::Error::Database(d), Violation::ForeignKey) => d.is_foreign_key_violation(),
        (sqlx::Error::Database(d), Violation::Unique) => d.is_unique_violation(),
        _ => false,
    }
}

/// The statement listing the Paracal tables of a database on `engine`, by name: every base
/// table but the engine's own and the migration table (`_sqlx_migrations`). The one listing
/// behind [`table_counts`] and the backup's checks of its copies, so a table added by a
/// migration is counted everywhere without being named here.
pub fn list_tables_sql(engine: Engine) -> &'static str {
    match engine {
        Engine::Sqlite => {
            "SELECT name FROM sqlite_master WHERE type = 'table'
             AND name NOT LIKE 'sqlite_%' AND substr(name, 1, 1) <> '_' ORDER BY name"
        }
        Engine::Postgres => {
            "SELECT table_name::TEXT FROM information_schema.tables
             WHERE table_schema = current_schema() AND table_type = 'BASE TABLE'
               AND substr(table_name, 1, 1) <> '_' ORDER BY table_name"
        }
    }
}

/// `SELECT COUNT(*)` of one table, its name quoted for both engines.
pub fn count_rows_sql(table: &str) -> String {
    format!("SELECT COUNT(*) FROM \"{}\"", table.replace('"', "\"\""))
}

/// Rows per table of the Paracal schema ([`list_tables_sql`]).
pub async fn table_counts(db: &Db) -> Result<BTreeMap<String, i64>, sqlx::Error> {
    let tables: Vec<(String,)> = sqlx::query_as(list_tables_sql(engine(db)))
        .fetch_all(db)
        .await?;
    let mut out = BTreeMap::new();
    for (table,) in tables {
        let (n,): (i64,) = sqlx::query_as(&count_rows_sql(&table))
            .fetch_one(db)
            .await?;
        out.insert(table, n);
    }
    Ok(out)
}

/// The id column and its value for a new row of `table` (campaigns, jobs, measurement_sets,
/// raw_files), to put first in an INSERT's columns and VALUES. On SQLite the id is given
/// explicitly, one above both the largest id present and the largest ever deleted
/// (`id_high_water`, migration 20261224000000): SQLite's own choice, the largest present
/// plus one, would hand a purged campaign's id to the next one. Writers are serialised on
/// SQLite, so two inserts cannot compute the same id. On PostgreSQL the identity sequence
/// decides, and it never goes back.
pub fn new_id(engine: Engine, table: &'static str) -> (&'static str, String) {
    match engine {
        Engine::Sqlite => (
            "id, ",
            format!(
                "(SELECT MAX(v) + 1 FROM (SELECT COALESCE(MAX(id), 0) AS v FROM {table} \
                 UNION ALL SELECT last_id FROM id_high_water WHERE name = '{table}')), "
            ),
        ),
        Engine::Postgres => ("", String::new()),
    }
}

/// `($1, $2), ($3, $4)`: the VALUES of a multi-row insert of `rows` rows of `width` columns,
/// numbered as PostgreSQL reads them; with `anonymous`, `(?, ?), (?, ?)` for SQLite.
///
/// SQLite could read the numbered form too, but sqlx asks SQLite for each parameter's name
/// (`sqlite3_bind_parameter_name`, a walk of the statement's list of names), which makes a
/// statement of n numbered parameters cost n^2: 32,000 of them took seconds each, and a
/// 200,000-row upload held the database's write lock for two minutes. Anonymous `?`
/// parameters have no names, so sqlx binds them by position.
pub fn values_placeholders(rows: usize, width: usize, anonymous: bool) -> String {
    let row = |i: usize| {
        let cols: Vec<String> = (1..=width)
            .map(|j| {
                if anonymous {
                    "?".to_string()
                } else {
                    format!("${}", i * width + j)
                }
            })
            .collect();
        format!("({})", cols.join(", "))
    };
    (0..rows).map(row).collect::<Vec<_>>().join(", ")
}

/// The columns of a table, in their order, on either engine.
pub async fn columns(db: &Db, table: &str) -> Result<Vec<String>, sqlx::Error> {
    let sql = match engine(db) {
        Engine::Sqlite => "SELECT name FROM pragma_table_info($1) ORDER BY cid",
        Engine::Postgres => {
            "SELECT column_name::TEXT FROM information_schema.columns
             WHERE table_schema = current_schema() AND table_name = $1 ORDER BY ordinal_position"
        }
    };
    let rows: Vec<(String,)> = sqlx::query_as(sql).bind(table).fetch_all(db).await?;
    Ok(rows.into_iter().map(|(c,)| c).collect())
}

#[cfg(test)]
mod tests {
    use super::format_utc;

    #[test]
    fn placeholders_number_every_value_once() {
        assert_eq!(
            super::values_placeholders(2, 2, false),
            "($1, $2), ($3, $4)"
        );
        assert_eq!(super::values_placeholders(1, 3, false), "($1, $2, $3)");
        assert_eq!(super::values_placeholders(2, 2, true), "(?, ?), (?, ?)");
    }

    #[test]
    fn a_password_is_masked_in_urls_and_what_only_looks_like_one() {
        use super::{redact, Engine};
        assert_eq!(
            redact("postgres://paracal:secret@db/lab"),
            "postgres://paracal:***@db/lab"
        );
        assert_eq!(redact("paracal:secret@db/lab"), "paracal:***@db/lab");
        assert_eq!(
            redact("host=db password=secret dbname=lab"),
            "host=db password=*** dbname=lab"
        );
        assert_eq!(redact("/tmp/lab.db"), "/tmp/lab.db");
        let e = Engine::of_url("paracal:secret@db/lab")
            .unwrap_err()
            .to_string();
        assert!(!e.contains("secret") && !e.contains("sqlite://"), "{e}");
        let e = Engine::of_url("/tmp/lab.db").unwrap_err().to_string();
        assert!(e.contains("sqlite:///tmp/lab.db"), "{e}");
    }

    #[test]
    fn dates_format_as_rfc3339() {
        assert_eq!(format_utc(0, 0), "1970-01-01T00:00:00.000Z");
        assert_eq!(format_utc(951_782_400, 5), "2000-02-29T00:00:00.005Z");
        assert_eq!(format_utc(1_767_225_599, 999), "2025-12-31T23:59:59.999Z");
        assert_eq!(format_utc(4_107_542_400, 0), "2100-03-01T00:00:00.000Z");
    }
}
