//! Several servers on one database (issue 18).
//!
//! Any number of `paracal serve` processes may share a PostgreSQL database. What keeps them
//! apart:
//! - **Claims.** A worker takes a queued job in one UPDATE whose subquery locks the row
//!   `FOR UPDATE SKIP LOCKED` (`runner::claim`): two servers never take one job,
//!   and neither waits for the other's lock.
//! - **Heartbeats.** The job's row names the server that runs it (`worker`), and that server
//!   writes `heartbeat_at` every [`Config::heartbeat`](super::Config) while it runs. A job
//!   `running` whose heartbeat is older than the job timeout lost its server (a crash, a
//!   `kill -9`, a lost network): any server queues it again ([`sweep`]), and a later result
//!   of the lost server is refused (its row no longer names it). The heartbeat also reads the
//!   job's cancel flag, so a cancel reaches the job whichever server was asked.
//! - **Events.** Job changes, new jobs and cancels are sent to the other servers with
//!   PostgreSQL's `NOTIFY` on the channel [`CHANNEL`], and each server `LISTEN`s: the event
//!   streams (SSE) of every server follow every job, and an idle worker wakes at once for a
//!   job queued elsewhere (it also looks every 2 s). Changes of the campaign list travel the
//!   same way, so every server's list stream (`GET /api/events`) tells them.
//!
//! SQLite is one server's embedded database: the heartbeat runs there too, but a starting
//! server queues again every job left `running` (the last server of the file stopped).

use std::time::Duration;

use tokio::sync::mpsc;

use super::db::{self, Db, Engine};
use super::AppState;

/// The reason given to a job found `running` when the server starts, after its last attempt.
pub const INTERRUPTED: &str = "server stopped while the job was running";

/// Starts of one job before an interruption fails it instead of queueing it again.
pub const MAX_ATTEMPTS: i64 = 3;

/// The PostgreSQL notification channel of Paracal's servers.
pub const CHANNEL: &str = "paracal";

/// What one server tells the others.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A job was queued: an idle worker may take it.
    Queued,
    /// A job's row changed: event streams re-read it.
    Changed(i64),
    /// A cancel was asked for a running job: its server stops it.
    Cancel(i64),
    /// What the campaign list shows changed (a campaign, a set, a job created, archived,
    /// restored or purged): the list streams (`GET /api/events`) tell their clients.
    Campaigns,
}

impl Event {
    /// The notification payload: the sender, the verb, the job id.
    fn payload(self, server: &str) -> String {
        match self {
            Event::Queued => format!("{server} queued"),
            Event::Changed(id) => format!("{server} changed {id}"),
            Event::Cancel(id) => format!("{server} cancel {id}"),
            Event::Campaigns => format!("{server} campaigns"),
        }
    }

    /// (sender, event) of a payload; None for one this build does not know.
    fn parse(payload: &str) -> Option<(&str, Event)> {
        let mut parts = payload.split(' ');
        let server = parts.next()?;
        let event = match (parts.next()?, parts.next()) {
            ("queued", None) => Event::Queued,
            ("changed", Some(id)) => Event::Changed(id.parse().ok()?),
            ("cancel", Some(id)) => Event::Cancel(id.parse().ok()?),
            ("campaigns", None) => Event::Campaigns,
            _ => return None,
        };
        parts.next().is_none().then_some((server, event))
    }
}

/// A name for this server process, unique among the servers of a database: the host, the
/// process id and 32 random bits (a restarted process never takes a dead one's name).
pub fn server_name() -> String {
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty() && !h.contains(' '))
        .unwrap_or_else(|| "host".into());
    let mut random = [0u8; 4];
    let tag = match getrandom::fill(&mut random) {
        Ok(()) => u32::from_le_bytes(random),
        Err(_) => std::process::id().rotate_left(16),
    };
    format!("{host}-{}-{tag:08x}", std::process::id())
}

/// Starts the heartbeat and sweep loop, and on PostgreSQL the event bridge.
pub fn start(state: &AppState) {
    let s = state.clone();
    tokio::spawn(async move { heartbeat_loop(s).await });
    if db::engine(&state.db) == Engine::Postgres {
        let (tx, rx) = mpsc::unbounded_channel();
        state.jobs.tell_peers(tx);
        let s = state.clone();
        tokio::spawn(async move { notify_loop(s, rx).await });
        let s = state.clone();
        tokio::spawn(async move { listen_loop(s).await });
    }
}

/// Every heartbeat: marks this server's jobs alive, stops those it should no longer run, and
/// queues again the jobs whose server went silent.
async fn heartbeat_loop(state: AppState) {
    let mut stopping = state.shutdown.clone();
    let period = state.config.heartbeat();
    loop {
        tokio::select! {
            _ = tokio::time::sleep(period) => {}
            _ = stopping.changed() => return,
        }
        if *stopping.borrow() {
            return;
        }
        match heartbeat(&state.db, &state.jobs.server, &state.jobs.running_here()).await {
            Ok(stop) => {
                for id in stop {
                    state.jobs.request_cancel(id);
                }
            }
            Err(e) => tracing::warn!(error = %e, "cannot write the heartbeat"),
        }
        if let Err(e) = sweep(&state).await {
            tracing::warn!(error = %e, "cannot look for jobs whose server went silent");
        }
    }
}

/// Queues again the jobs whose heartbeat is older than the job timeout.
pub async fn sweep(state: &AppState) -> Result<Recovered, sqlx::Error> {
    let cutoff = db::time_ago(state.config.job_timeout);
    let r = requeue_interrupted(&state.db, Lost::SilentSince(&cutoff), false).await?;
    if r.requeued + r.cancelled + r.failed > 0 {
        tracing::warn!(
            requeued = r.requeued,
            cancelled = r.cancelled,
            failed = r.failed,
            timeout_s = state.config.job_timeout.as_secs_f64(),
            "jobs whose server stopped answering"
        );
        for id in &r.ids {
            state.jobs.changed(*id);
        }
        state.jobs.queued();
    }
    Ok(r)
}

/// Sends this server's events as notifications, a burst at a time (progress comes often).
async fn notify_loop(state: AppState, mut rx: mpsc::UnboundedReceiver<Event>) {
    while let Some(first) = rx.recv().await {
        let mut batch = vec![first];
        while let Ok(next) = rx.try_recv() {
            if !batch.contains(&next) {
                batch.push(next);
            }
        }
        for event in batch {
            let sent = sqlx::query("SELECT pg_notify($1, $2)")
                .bind(CHANNEL)
                .bind(event.payload(&state.jobs.server))
                .execute(&state.db)
                .await;
            if let Err(e) = sent {
                tracing::warn!(error = %e, ?event, "cannot tell the other servers");
            }
        }
    }
}

/// Receives the other servers' events. The listener reconnects by itself after a lost
/// connection; events sent meanwhile are lost, which costs at most a poll period.
async fn listen_loop(state: AppState) {
    let mut stopping = state.shutdown.clone();
    let url = state.config.database_url.clone();
    loop {
        let mut listener = match sqlx::postgres::PgListener::connect(&url).await {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen to the other servers; retrying");
                tokio::time::sleep(Duration::from_secs(2)).await;
                continue;
            }
        };
        if let Err(e) = listener.listen(CHANNEL).await {
            tracing::warn!(error = %e, "cannot listen to the other servers; retrying");
            tokio::time::sleep(Duration::from_secs(2)).await;
            continue;
        }
        loop {
            tokio::select! {
                n = listener.recv() => match n {
                    Ok(n) => match Event::parse(n.payload()) {
                        Some((from, event)) if from != state.jobs.server => {
                            state.jobs.from_peer(event)
                        }
                        Some(_) => {}
                        None => tracing::debug!(payload = n.payload(), "unknown event"),
                    },
                    Err(e) => {
                        tracing::warn!(error = %e, "lost the other servers' events");
                        break;
                    }
                },
                _ = stopping.changed() => return,
            }
        }
    }
}

/// What [`requeue_interrupted`] did with the jobs it found `running`.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Recovered {
    pub requeued: u64,
    pub cancelled: u64,
    pub failed: u64,
    /// The jobs concerned.
    pub ids: Vec<i64>,
}

/// Which `running` jobs lost their server.
#[derive(Debug, Clone, Copy)]
pub enum Lost<'a> {
    /// All of them: the one server of an SQLite file is starting.
    All,
    /// Those of the server named, at its shutdown.
    OfServer(&'a str),
    /// Those whose heartbeat (or start, for a job claimed before heartbeats existed) is
    /// older than the RFC 3339 time given ([`sweep`]).
    SilentSince(&'a str),
}

impl Lost<'_> {
    /// The condition, its parameter numbered `n`, and the value to bind.
    fn condition(self, n: usize) -> (String, Option<String>) {
        match self {
            Lost::All => ("1 = 1".into(), None),
            Lost::OfServer(s) => (format!("worker = ${n}"), Some(s.to_string())),
            Lost::SilentSince(t) => (
                format!("COALESCE(heartbeat_at, started_at, created_at) < ${n}"),
                Some(t.to_string()),
            ),
        }
    }
}

/// The jobs left `running` by a server that stopped (crash, kill, shutdown, lost network):
/// queued again, or `cancelled` when a cancel was asked, or `failed` after [`MAX_ATTEMPTS`]
/// starts. In one transaction, so a job is never both queued and failed. `graceful`: the
/// stop was a shutdown, not the job's doing, so that start is not counted.
pub async fn requeue_interrupted(
    db: &Db,
    lost: Lost<'_>,
    graceful: bool,
) -> Result<Recovered, sqlx::Error> {
    let mut tx = db.begin().await?;
    let now = db::now();
    let ids = |rows: Vec<(i64,)>| rows.into_iter().map(|(id,)| id).collect::<Vec<_>>();
    let (lost_2, value) = lost.condition(2);
    let sql = format!(
        "UPDATE jobs SET status = 'cancelled', message = 'cancelled', finished_at = $1
         WHERE status = 'running' AND cancel_requested = 1 AND {lost_2} RETURNING id"
    );
    let mut q = sqlx::query_as(&sql).bind(&now);
    if let Some(v) = &value {
        q = q.bind(v);
    }
    let cancelled = ids(q.fetch_all(&mut *tx).await?);
    let (lost_5, value) = lost.condition(5);
    let sql = format!(
        "UPDATE jobs SET status = 'failed', error = $1, finished_at = $2, message = 'interrupted'
         WHERE status = 'running' AND attempts >= $3 AND NOT $4 AND {lost_5} RETURNING id"
    );
    let mut q = sqlx::query_as(&sql)
        .bind(format!(
            "{INTERRUPTED}, at each of its {MAX_ATTEMPTS} starts; not run again"
        ))
        .bind(&now)
        .bind(MAX_ATTEMPTS)
        .bind(graceful);
    if let Some(v) = &value {
        q = q.bind(v);
    }
    let failed = ids(q.fetch_all(&mut *tx).await?);
    let (lost_2, value) = lost.condition(2);
    let sql = format!(
        "UPDATE jobs SET status = 'queued', progress = 0, started_at = NULL,
            worker = NULL, heartbeat_at = NULL,
            attempts = CASE WHEN $1 AND attempts > 0 THEN attempts - 1 ELSE attempts END,
            message = 'queued again: the server stopped while the job was running'
         WHERE status = 'running' AND {lost_2} RETURNING id"
    );
    let mut q = sqlx::query_as(&sql).bind(graceful);
    if let Some(v) = &value {
        q = q.bind(v);
    }
    let requeued = ids(q.fetch_all(&mut *tx).await?);
    tx.commit().await?;
    Ok(Recovered {
        requeued: requeued.len() as u64,
        cancelled: cancelled.len() as u64,
        failed: failed.len() as u64,
        ids: [cancelled, failed, requeued].concat(),
    })
}

/// Marks the jobs this server runs alive, and returns those of `running` (the jobs running
/// in this process) it should stop: a cancel was asked (perhaps of another server), or the
/// job was queued again after a silence and may now be another server's.
pub async fn heartbeat(db: &Db, server: &str, running: &[i64]) -> Result<Vec<i64>, sqlx::Error> {
    sqlx::query("UPDATE jobs SET heartbeat_at = $1 WHERE worker = $2 AND status = 'running'")
        .bind(db::now())
        .bind(server)
        .execute(db)
        .await?;
    let mut stop = Vec::new();
    for &id in running {
        let row: Option<(i64, Option<String>, String)> =
            sqlx::query_as("SELECT cancel_requested, worker, status FROM jobs WHERE id = $1")
                .bind(id)
                .fetch_optional(db)
                .await?;
        let keep = matches!(&row, Some((0, Some(w), status)) if w == server && status == "running");
        if !keep {
            stop.push(id);
        }
    }
    Ok(stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_read_back_as_sent_and_strangers_are_ignored() {
        for e in [
            Event::Queued,
            Event::Changed(42),
            Event::Cancel(7),
            Event::Campaigns,
        ] {
            let p = e.payload("lab-1-0000beef");
            assert_eq!(Event::parse(&p), Some(("lab-1-0000beef", e)));
        }
        for bad in [
            "",
            "a",
            "a changed",
            "a changed x",
            "a queued 3",
            "a cancel 1 2",
            "a stop 1",
        ] {
            assert_eq!(Event::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn server_names_differ_between_calls() {
        assert_ne!(server_name(), server_name());
        assert!(!server_name().contains(' '));
    }
}
