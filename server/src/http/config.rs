//! Settings of `paracal serve`: command-line options (each with an environment variable) and
//! the [`Config`] the server runs with.

use std::path::PathBuf;

use clap::Parser;

/// `paracal serve` options. Every option has an environment variable, so a lab can put the
/// server in a service file without a long command line.
#[derive(Debug, Clone, Parser)]
#[command(name = "paracal serve")]
pub struct ServeArgs {
    /// Address to listen on. The default accepts connections from this machine only; give
    /// e.g. 0.0.0.0:8080 to serve the lab, once users exist (`paracal user add`) or with
    /// --token (else --open). Port 0 picks a free port.
    #[arg(long, env = "PARACAL_BIND", default_value = "127.0.0.1:8080")]
    pub bind: String,
    /// Database URL; the file is created when missing.
    #[arg(
        long,
        env = "PARACAL_DATABASE_URL",
        default_value = "sqlite://paracal.db"
    )]
    pub database: String,
    /// A token of an engineer, beside the users of the database (`paracal user add`): sent as
    /// `Authorization: Bearer <token>`. `name:secret` names the engineer, recorded as the
    /// author of uploads and jobs; several tokens are separated by commas. Closes the server
    /// like a user does: reads need a token too unless --public-read.
    #[arg(long, env = "PARACAL_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// On a server with users (or --token), let reads through without a token; changes still
    /// need one.
    #[arg(
        long,
        env = "PARACAL_PUBLIC_READ",
        action = clap::ArgAction::SetTrue,
        value_parser = clap::builder::BoolishValueParser::new()
    )]
    pub public_read: bool,
    /// Serve with no users and no token on an address other than loopback: anyone who reaches
    /// it may change and purge everything. Refused without this flag.
    #[arg(
        long,
        env = "PARACAL_OPEN",
        action = clap::ArgAction::SetTrue,
        value_parser = clap::builder::BoolishValueParser::new()
    )]
    pub open: bool,
    /// Jobs run at the same time (default: one per core).
    #[arg(long, env = "PARACAL_WORKERS")]
    pub workers: Option<usize>,
    /// Folder served at `/` (the dashboard); default `static/` of the workspace.
    #[arg(long, env = "PARACAL_STATIC_DIR")]
    pub static_dir: Option<PathBuf>,
    /// Largest accepted upload, megabytes.
    #[arg(long, env = "PARACAL_MAX_UPLOAD_MB", default_value_t = 20)]
    pub max_upload_mb: usize,
    /// Most rows accepted in one uploaded file.
    #[arg(long, env = "PARACAL_MAX_ROWS", default_value_t = 200_000)]
    pub max_rows: usize,
    /// Seconds without a heartbeat after which a running job is taken for lost (its server
    /// crashed or was cut off) and queued again on any server of the database.
    #[arg(long, env = "PARACAL_JOB_TIMEOUT_S", default_value_t = 30.0)]
    pub job_timeout_s: f64,
    /// Do not create the demo campaign on an empty database.
    #[arg(
        long,
        env = "PARACAL_NO_DEMO",
        action = clap::ArgAction::SetTrue,
        value_parser = clap::builder::BoolishValueParser::new()
    )]
    pub no_demo: bool,
}

impl ServeArgs {
    /// The options of a bare `paracal` (no subcommand): the defaults, overridden by the
    /// environment variables.
    pub fn from_env() -> ServeArgs {
        ServeArgs::parse_from(["paracal serve"])
    }

    pub fn into_config(self) -> Result<Config, String> {
        let tokens = match &self.token {
            Some(t) => Token::parse_list(t)?,
            None => Vec::new(),
        };
        if self.workers == Some(0) {
            return Err("--workers must be at least 1".into());
        }
        if !(self.job_timeout_s >= 1.0 && self.job_timeout_s <= 86_400.0) {
            return Err(format!(
                "--job-timeout-s must be between 1 and 86400 seconds, not {}",
                self.job_timeout_s
            ));
        }
        if self.max_upload_mb == 0 || self.max_rows == 0 {
            return Err("--max-upload-mb and --max-rows must be at least 1".into());
        }
        Ok(Config {
            bind: self.bind,
            database_url: self.database,
            tokens,
            public_read: self.public_read,
            open: self.open,
            workers: self.workers.unwrap_or_else(default_workers),
            static_dir: self.static_dir.unwrap_or_else(super::default_static_dir),
            max_body_bytes: self.max_upload_mb.saturating_mul(1 << 20),
            max_rows: self.max_rows,
            demo: !self.no_demo,
            db_connections: 8,
            job_timeout: std::time::Duration::from_secs_f64(self.job_timeout_s),
        })
    }
}

fn default_workers() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// An engineer's `--token` and the name recorded for what is done with it.
#[derive(Clone, PartialEq, Eq)]
pub struct Token {
    pub name: String,
    pub secret: String,
}

impl std::fmt::Debug for Token {
    /// Never prints the secret (configs end up in logs).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Token({})", self.name)
    }
}

impl Token {
    /// `secret`, `name:secret`, or several of them separated by commas.
    pub fn parse_list(text: &str) -> Result<Vec<Token>, String> {
        let mut tokens = Vec::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, secret) = match part.split_once(':') {
                Some((n, s)) => (n.trim().to_string(), s.trim().to_string()),
                None => ("token".to_string(), part.to_string()),
            };
            if name.is_empty() || secret.is_empty() {
                return Err(format!("--token: '{part}' has an empty name or secret"));
            }
            tokens.push(Token { name, secret });
        }
        if tokens.is_empty() {
            return Err("--token is empty".into());
        }
        Ok(tokens)
    }
}

/// What the server runs with.
#[derive(Debug, Clone)]
pub struct Config {
    pub bind: String,
    pub database_url: String,
    /// Engineers' tokens from `--token`; with none and no users, the server is open.
    pub tokens: Vec<Token>,
    /// Reads need no token on a closed server.
    pub public_read: bool,
    /// Serve open on an address other than loopback.
    pub open: bool,
    pub workers: usize,
    pub static_dir: PathBuf,
    pub max_body_bytes: usize,
    pub max_rows: usize,
    /// Create the demo campaign on an empty database.
    pub demo: bool,
    /// Size of the database connection pool.
    pub db_connections: u32,
    /// A running job without a heartbeat for this long lost its server ([`super::cluster`]).
    pub job_timeout: std::time::Duration,
}

impl Config {
    /// The defaults with the given database, for tests and embedding.
    pub fn new(database_url: impl Into<String>) -> Config {
        Config {
            bind: "127.0.0.1:0".into(),
            database_url: database_url.into(),
            tokens: Vec::new(),
            public_read: false,
            open: false,
            workers: default_workers(),
            static_dir: super::default_static_dir(),
            max_body_bytes: 20 << 20,
            max_rows: 200_000,
            demo: true,
            db_connections: 8,
            job_timeout: std::time::Duration::from_secs(30),
        }
    }

    /// How often a server marks its running jobs alive: six times per job timeout, so a
    /// slow write or two never makes a live job look lost.
    pub fn heartbeat(&self) -> std::time::Duration {
        (self.job_timeout / 6).max(std::time::Duration::from_millis(100))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_parse_with_and_without_names() {
        let t = Token::parse_list("s3cret").unwrap();
        assert_eq!(t[0].name, "token");
        assert_eq!(t[0].secret, "s3cret");
        let t = Token::parse_list("alice:a1, bob:b2").unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!((t[1].name.as_str(), t[1].secret.as_str()), ("bob", "b2"));
        assert!(Token::parse_list(":x").is_err());
        assert!(Token::parse_list(" , ").is_err());
        assert_eq!(format!("{:?}", t[0]), "Token(alice)");
    }
}
