//! Users and roles (issue 18): who may read, change and purge a lab's history, and who did it.
//!
//! A user is a name, a [`Role`] and one API token. The token is printed once, when the user is
//! added (`paracal user add`); the database keeps only its Argon2id hash (RFC 9106, the
//! `argon2` crate's defaults) and a random public prefix that finds the row, so checking a
//! token costs one hash verification however many users there are. Tokens carry 256 random
//! bits; the slow hash is for the day a database copy leaks, not for guessing over the network
//! (that is slowed down in `http::auth`).
//!
//! Shared by the command line (`paracal user add|list|revoke`, straight on the database) and
//! the server (`http::auth` authenticates with [`authenticate`], `http::users` is the admin's
//! API), so both keep the same rules and messages.

use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use argon2::Argon2;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::http::db::{self, Db};

/// What a user may do. Ordered: each role may do what the ones before it may.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Reads campaigns, results, reports and exports.
    Viewer,
    /// Also uploads, runs and cancels jobs, edits campaigns, archives and restores.
    Engineer,
    /// Also purges (deletes for good) and manages users.
    Admin,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Viewer, Role::Engineer, Role::Admin];

    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Engineer => "engineer",
            Role::Admin => "admin",
        }
    }

    pub fn parse(text: &str) -> Result<Role, String> {
        Role::ALL
            .into_iter()
            .find(|r| r.as_str() == text.trim())
            .ok_or_else(|| format!("unknown role '{text}'; the roles are viewer, engineer, admin"))
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An authenticated user.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct User {
    pub id: i64,
    pub name: String,
    pub role: Role,
}

/// A user as listed (`paracal user list`, `GET /api/users`): never the token or its hash.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct UserRow {
    pub name: String,
    pub role: Role,
    pub created_by: String,
    pub created_at: String,
    pub revoked_by: Option<String>,
    pub revoked_at: Option<String>,
}

#[derive(Debug)]
pub enum UserError {
    /// The request breaks a rule (bad name, unknown user, name taken): the message says which.
    Input(String),
    Db(sqlx::Error),
}

impl From<sqlx::Error> for UserError {
    fn from(e: sqlx::Error) -> Self {
        UserError::Db(e)
    }
}

impl std::fmt::Display for UserError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            UserError::Input(m) => f.write_str(m),
            UserError::Db(e) => write!(f, "database error: {e}"),
        }
    }
}

/// Prefix of every user token, so a token found in a log or a script is recognisable.
const TOKEN_PREFIX: &str = "pc_";
const LOOKUP_BYTES: usize = 8;
const SECRET_BYTES: usize = 32;

/// A user name: 1-64 characters, none of them a control character, no leading or trailing
/// space (it is shown in the history and compared as written).
pub fn check_name(name: &str) -> Result<&str, String> {
    let n = name.trim();
    if n.is_empty() {
        return Err("the user name is empty".into());
    }
    if n.chars().count() > 64 {
        return Err(format!("the user name '{n}' is longer than 64 characters"));
    }
    if n.chars().any(char::is_control) {
        return Err("the user name has a control character".into());
    }
    Ok(n)
}

fn random_hex(bytes: usize) -> Result<String, UserError> {
    let mut buf = vec![0u8; bytes];
    getrandom::fill(&mut buf)
        .map_err(|e| UserError::Input(format!("the system has no random source: {e}")))?;
    Ok(buf.iter().map(|b| format!("{b:02x}")).collect())
}

/// `pc_<lookup>_<secret>`: the lookup finds the row, the secret is what the hash checks.
fn split_token(token: &str) -> Option<&str> {
    let rest = token.strip_prefix(TOKEN_PREFIX)?;
    let (lookup, secret) = rest.split_once('_')?;
    let hex = |s: &str, n: usize| s.len() == 2 * n && s.bytes().all(|b| b.is_ascii_hexdigit());
    (hex(lookup, LOOKUP_BYTES) && hex(secret, SECRET_BYTES)).then_some(lookup)
}

fn hash_token(token: &str) -> Result<String, UserError> {
    let mut salt = [0u8; 16];
    getrandom::fill(&mut salt)
        .map_err(|e| UserError::Input(format!("the system has no random source: {e}")))?;
    let salt = SaltString::encode_b64(&salt).map_err(|e| UserError::Input(e.to_string()))?;
    Argon2::default()
        .hash_password(token.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(|e| UserError::Input(format!("cannot hash the token: {e}")))
}

fn token_matches(token: &str, stored: &str) -> bool {
    PasswordHash::new(stored)
        .map(|h| {
            Argon2::default()
                .verify_password(token.as_bytes(), &h)
                .is_ok()
        })
        .unwrap_or(false)
}

/// Adds a user and returns its token (the only time it is seen). A revoked name gets a new
/// token and role; an active one is refused (revoke it first), so no token is replaced by
/// accident.
pub async fn add(db: &Db, name: &str, role: Role, by: &str) -> Result<String, UserError> {
    let name = check_name(name).map_err(UserError::Input)?.to_string();
    let lookup = random_hex(LOOKUP_BYTES)?;
    let token = format!("{TOKEN_PREFIX}{lookup}_{}", random_hex(SECRET_BYTES)?);
    let hash = {
        let token = token.clone();
        tokio::task::spawn_blocking(move || hash_token(&token))
            .await
            .map_err(|e| UserError::Input(format!("hashing failed: {e}")))??
    };
    let mut tx = db.begin().await?;
    let existing: Option<(Option<String>,)> =
        sqlx::query_as("SELECT revoked_at FROM users WHERE name = $1")
            .bind(&name)
            .fetch_optional(&mut *tx)
            .await?;
    match existing {
        Some((None,)) => {
            return Err(UserError::Input(format!(
                "the user '{name}' exists; revoke it first (paracal user revoke '{name}') to \
                 issue a new token"
            )))
        }
        Some((Some(_),)) => {
            sqlx::query(
                "UPDATE users SET role = $1, token_lookup = $2, token_hash = $3, created_by = $4,
                 created_at = $5, revoked_by = NULL, revoked_at = NULL WHERE name = $6",
            )
            .bind(role.as_str())
            .bind(&lookup)
            .bind(&hash)
            .bind(by)
            .bind(db::now())
            .bind(&name)
            .execute(&mut *tx)
            .await?;
        }
        None => {
            sqlx::query(
                "INSERT INTO users (name, role, token_lookup, token_hash, created_by, created_at)
                 VALUES ($1, $2, $3, $4, $5, $6)",
            )
            .bind(&name)
            .bind(role.as_str())
            .bind(&lookup)
            .bind(&hash)
            .bind(by)
            .bind(db::now())
            .execute(&mut *tx)
            .await?;
        }
    }
    tx.commit().await?;
    Ok(token)
}

/// Every user, active and revoked, by name.
pub async fn list(db: &Db) -> Result<Vec<UserRow>, sqlx::Error> {
    type Row = (
        String,
        String,
        String,
        String,
        Option<String>,
        Option<String>,
    );
    let rows: Vec<Row> = sqlx::query_as(
        "SELECT name, role, created_by, created_at, revoked_by, revoked_at FROM users ORDER BY name",
    )
    .fetch_all(db)
    .await?;
    Ok(rows
        .into_iter()
        .map(
            |(name, role, created_by, created_at, revoked_by, revoked_at)| UserRow {
                name,
                role: Role::parse(&role).unwrap_or(Role::Viewer),
                created_by,
                created_at,
                revoked_by,
                revoked_at,
            },
        )
        .collect())
}

/// Revokes a user's token at once (also for a server that is running: every request reads
/// the user's row). The row stays, so the history still names the user.
pub async fn revoke(db: &Db, name: &str, by: &str) -> Result<(), UserError> {
    // Not checked as a new name would be: a name no user can have is simply not found.
    let name = name.trim();
    let done = sqlx::query(
        "UPDATE users SET revoked_by = $1, revoked_at = $2 WHERE name = $3 AND revoked_at IS NULL",
    )
    .bind(by)
    .bind(db::now())
    .bind(name)
    .execute(db)
    .await?;
    if done.rows_affected() == 1 {
        return Ok(());
    }
    let known: Option<(i64,)> = sqlx::query_as("SELECT id FROM users WHERE name = $1")
        .bind(name)
        .fetch_optional(db)
        .await?;
    Err(UserError::Input(match known {
        Some(_) => format!("the user '{name}' is already revoked"),
        None => format!("there is no user '{name}'"),
    }))
}

/// True once any user was ever added (revoking the last one must not open the server).
pub async fn any(db: &Db) -> Result<bool, sqlx::Error> {
    let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM users")
        .fetch_one(db)
        .await?;
    Ok(n > 0)
}

/// The active user with this id (None when revoked or gone).
pub async fn active_by_id(db: &Db, id: i64) -> Result<Option<User>, sqlx::Error> {
    let row: Option<(String, String)> =
        sqlx::query_as("SELECT name, role FROM users WHERE id = $1 AND revoked_at IS NULL")
            .bind(id)
            .fetch_optional(db)
            .await?;
    Ok(row.and_then(|(name, role)| Role::parse(&role).ok().map(|role| User { id, name, role })))
}

/// The active user whose token this is, checking the hash on a blocking thread.
pub async fn authenticate(db: &Db, token: &str) -> Result<Option<User>, sqlx::Error> {
    let Some(lookup) = split_token(token) else {
        return Ok(None);
    };
    let row: Option<(i64, String, String, String)> = sqlx::query_as(
        "SELECT id, name, role, token_hash FROM users WHERE token_lookup = $1 AND revoked_at IS NULL",
    )
    .bind(lookup)
    .fetch_optional(db)
    .await?;
    let Some((id, name, role, hash)) = row else {
        return Ok(None);
    };
    let token = token.to_string();
    let ok = tokio::task::spawn_blocking(move || token_matches(&token, &hash))
        .await
        .unwrap_or(false);
    Ok(match (ok, Role::parse(&role)) {
        (true, Ok(role)) => Some(User { id, name, role }),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_are_ordered_by_what_they_may_do() {
        assert!(Role::Viewer < Role::Engineer && Role::Engineer < Role::Admin);
        for r in Role::ALL {
            assert_eq!(Role::parse(r.as_str()), Ok(r));
        }
        assert!(Role::parse("root")
            .unwrap_err()
            .contains("viewer, engineer, admin"));
    }

    #[test]
    fn a_token_matches_its_hash_only() {
        let lookup = random_hex(LOOKUP_BYTES).unwrap();
        let token = format!(
            "{TOKEN_PREFIX}{lookup}_{}",
            random_hex(SECRET_BYTES).unwrap()
        );
        assert_eq!(split_token(&token), Some(lookup.as_str()));
        let stored = hash_token(&token).unwrap();
        assert!(stored.starts_with("$argon2id$"), "{stored}");
        assert!(!stored.contains(&token[20..]));
        assert!(token_matches(&token, &stored));
        let mut other = token.clone();
        other.pop();
        other.push(if token.ends_with('0') { '1' } else { '0' });
        assert!(!token_matches(&other, &stored));
        assert!(!token_matches(&token, "not a hash"));
        for bad in ["", "pc_", "pc_zz_11", &token[..token.len() - 1], "bearer"] {
            assert_eq!(split_token(bad), None, "{bad}");
        }
    }

    #[test]
    fn names_are_checked() {
        assert_eq!(check_name("  Bob Meyer "), Ok("Bob Meyer"));
        assert!(check_name(" ").is_err());
        assert!(check_name("a\nb").is_err());
        assert!(check_name(&"x".repeat(65)).is_err());
    }
}
