//! `paracal user add|list|revoke`: the users of a server's database (`paracal::users`), also
//! while the server runs. `add` prints the new token alone on standard output, once.

use clap::{Args, Subcommand};

use paracal::users::{self, Role};

use super::{to_json, CliError};

#[derive(Debug, Args)]
pub struct UserArgs {
    #[command(subcommand)]
    pub command: UserCommand,
}

#[derive(Debug, Subcommand)]
pub enum UserCommand {
    /// Add a user and print its token (only now: the database keeps a hash).
    Add {
        /// The name the history records for what the user does.
        name: String,
        /// viewer (reads), engineer (also uploads, runs jobs, archives), admin (also purges
        /// and manages users).
        #[arg(long)]
        role: String,
        #[command(flatten)]
        db: DatabaseArg,
    },
    /// The users, active and revoked.
    List {
        #[command(flatten)]
        db: DatabaseArg,
        #[arg(long)]
        json: bool,
    },
    /// Revoke a user's token at once; the user stays in the history.
    Revoke {
        name: String,
        #[command(flatten)]
        db: DatabaseArg,
    },
}

#[derive(Debug, Args)]
pub struct DatabaseArg {
    /// The server's database (as `serve --database`); created when missing.
    #[arg(
        long,
        env = "PARACAL_DATABASE_URL",
        default_value = "sqlite://paracal.db"
    )]
    pub database: String,
}

/// Who ran the command, as recorded in `created_by` / `revoked_by`.
fn operator() -> String {
    let who = std::env::var("USER")
        .or_else(|_| std::env::var("USERNAME"))
        .unwrap_or_else(|_| "unknown".into());
    format!("command line ({who})")
}

fn user_error(e: users::UserError) -> CliError {
    match e {
        users::UserError::Input(m) => CliError::input(m),
        users::UserError::Db(e) => CliError::failed(format!("database: {e}")),
    }
}

pub fn run(a: UserArgs) -> Result<(), CliError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::failed(format!("cannot start the async runtime: {e}")))?;
    rt.block_on(async move {
        let url = match &a.command {
            UserCommand::Add { db, .. }
            | UserCommand::List { db, .. }
            | UserCommand::Revoke { db, .. } => db.database.clone(),
        };
        // Check what can be checked before the database is touched (nothing created for a
        // bad role).
        let role = match &a.command {
            UserCommand::Add { role, name, .. } => {
                users::check_name(name).map_err(CliError::input)?;
                Some(Role::parse(role).map_err(|m| CliError::input(format!("--role: {m}")))?)
            }
            _ => None,
        };
        let pool = paracal::http::db::connect(&url, 2)
            .await
            .map_err(|e| CliError::input(format!("{e:#}")))?;
        paracal::http::db::migrate(&pool)
            .await
            .map_err(|e| CliError::failed(format!("{e:#}")))?;
        let out = match a.command {
            UserCommand::Add { name, .. } => {
                let role = role.unwrap_or(Role::Viewer);
                let token = users::add(&pool, &name, role, &operator())
                    .await
                    .map_err(user_error)?;
                eprintln!(
                    "added {} ({role}); its token, shown only this once:",
                    name.trim()
                );
                outln!("{token}");
                Ok(())
            }
            UserCommand::List { json, .. } => {
                let list = users::list(&pool)
                    .await
                    .map_err(|e| CliError::failed(format!("database: {e}")))?;
                if json {
                    outln!("{}", to_json(&list));
                } else if list.is_empty() {
                    outln!("no users: the server is open on loopback (see paracal user add)");
                } else {
                    outln!("{:<24} {:<9} {:<26} state", "name", "role", "added");
                    for u in &list {
                        let state = match (&u.revoked_at, &u.revoked_by) {
                            (Some(at), Some(by)) => format!("revoked {at} by {by}"),
                            (Some(at), None) => format!("revoked {at}"),
                            _ => "active".into(),
                        };
                        outln!(
                            "{:<24} {:<9} {:<26} {state}",
                            u.name,
                            u.role.as_str(),
                            u.created_at
                        );
                    }
                }
                Ok(())
            }
            UserCommand::Revoke { name, .. } => {
                users::revoke(&pool, &name, &operator())
                    .await
                    .map_err(user_error)?;
                eprintln!("revoked {}: its token no longer works", name.trim());
                Ok(())
            }
        };
        pool.close().await;
        out
    })
}
