//! The job runner: a queue in the database and a pool of workers.
//!
//! A job is a row of `jobs` with status `queued`. Each worker (one per core by default) claims
//! the oldest queued job in one UPDATE, loads the campaign's measurement files, runs the kind
//! on a blocking thread (`spawn_blocking`: the computation never holds up the async runtime)
//! and stores the result. Progress goes from the blocking thread through a channel to the
//! worker, which writes it to the database and tells the event streams.
//!
//! Cancelling a queued job is immediate. A running job is cancelled at its next progress
//! point (the kind's `progress.step`; the diagnosis also between any two candidate fits,
//! through `Progress::cancel_flag`), and a result that arrives after the cancel is thrown
//! away. A job still `running` when the server starts was interrupted by a crash, a kill or a
//! shutdown: it is queued again and runs from the start ([`requeue_interrupted`]), unless it
//! was cancelled (then it is `cancelled`) or has already been started [`MAX_ATTEMPTS`] times
//! (then it is `failed` with the reason: a job that brings the server down must not do so
//! forever). Jobs whose server died are found by [`cluster`]: heartbeats, the sweep, and
//! the events between servers.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::value::RawValue;
use serde_json::Value;
use tokio::sync::{broadcast, mpsc, Notify};

use super::cluster;
use super::db::{self, Db};
use super::job_context::{JobContext, JobError, Progress};
use super::AppState;

pub use super::cluster::{INTERRUPTED, MAX_ATTEMPTS};

/// Shared between the request handlers and the workers.
pub struct JobQueue {
    /// This server's name in `jobs.worker`: unique per process ([`cluster::server_name`]).
    pub server: String,
    /// Wakes an idle worker when a job is queued.
    wake: Notify,
    /// Cancel flags of the jobs running in this process.
    running: Mutex<HashMap<i64, Arc<AtomicBool>>>,
    /// Ids of jobs whose row changed (status, progress): the event streams re-read them.
    changes: broadcast::Sender<i64>,
    /// A tick for each change of what the campaign list shows, here or on a peer.
    campaigns: broadcast::Sender<()>,
    /// The other servers on the database (PostgreSQL: NOTIFY), when there can be any.
    peers: Mutex<Option<mpsc::UnboundedSender<cluster::Event>>>,
}

impl Default for JobQueue {
    fn default() -> Self {
        Self::new()
    }
}

impl JobQueue {
    pub fn new() -> Self {
        let (changes, _) = broadcast::channel(1024);
        let (campaigns, _) = broadcast::channel(64);
        JobQueue {
            server: cluster::server_name(),
            wake: Notify::new(),
            running: Mutex::new(HashMap::new()),
            changes,
            campaigns,
            peers: Mutex::new(None),
        }
    }

    /// From now on, what happens here is also told to the other servers through `tx`.
    pub fn tell_peers(&self, tx: mpsc::UnboundedSender<cluster::Event>) {
        if let Ok(mut p) = self.peers.lock() {
            *p = Some(tx);
        }
    }

    fn to_peers(&self, event: cluster::Event) {
        if let Ok(p) = self.peers.lock() {
            if let Some(tx) = p.as_ref() {
                let _ = tx.send(event);
            }
        }
    }

    /// Call after a job was queued.
    pub fn queued(&self) {
        self.wake.notify_one();
        self.to_peers(cluster::Event::Queued);
    }

    pub fn changed(&self, id: i64) {
        let _ = self.changes.send(id);
        self.to_peers(cluster::Event::Changed(id));
    }

    /// Call after a committed change of what the campaign list shows: this server's list
    /// streams and the other servers' hear of it.
    pub fn campaigns_changed(&self) {
        let _ = self.campaigns.send(());
        self.to_peers(cluster::Event::Campaigns);
    }

    /// Ticks of the campaign list's changes ([`JobQueue::campaigns_changed`]).
    pub fn subscribe_campaigns(&self) -> broadcast::Receiver<()> {
        self.campaigns.subscribe()
    }

    /// What another server told (never sent on to the peers again).
    pub fn from_peer(&self, event: cluster::Event) {
        match event {
            cluster::Event::Queued => self.wake.notify_one(),
            cluster::Event::Changed(id) => {
                let _ = self.changes.send(id);
            }
            cluster::Event::Cancel(id) => {
                self.request_cancel(id);
            }
            cluster::Event::Campaigns => {
                let _ = self.campaigns.send(());
            }
        }
    }

    /// Asks the server running the job to stop it: this one, or another one on the database.
    pub fn cancel_anywhere(&self, id: i64) {
        if !self.request_cancel(id) {
            self.to_peers(cluster::Event::Cancel(id));
        }
    }

    /// Ids of the jobs running in this process.
    pub fn running_here(&self) -> Vec<i64> {
        self.running
            .lock()
            .map(|m| m.keys().copied().collect())
            .unwrap_or_default()
    }

    pub fn subscribe(&self) -> broadcast::Receiver<i64> {
        self.changes.subscribe()
    }

    /// Asks a job running in this process to stop at its next progress point. False when it
    /// is not running here.
    pub fn request_cancel(&self, id: i64) -> bool {
        match self.running.lock() {
            Ok(map) => match map.get(&id) {
                Some(flag) => {
                    flag.store(true, Ordering::SeqCst);
                    true
                }
                None => false,
            },
            Err(_) => false,
        }
    }

    fn register(&self, id: i64) -> Arc<AtomicBool> {
        let flag = Arc::new(AtomicBool::new(false));
        if let Ok(mut map) = self.running.lock() {
            map.insert(id, flag.clone());
        }
        flag
    }

    fn unregister(&self, id: i64) {
        if let Ok(mut map) = self.running.lock() {
            map.remove(&id);
        }
    }
}

pub fn start_workers(state: &AppState) {
    for n in 0..state.config.workers {
        let state = state.clone();
        tokio::spawn(async move { worker(state, n).await });
    }
}

struct Claimed {
    id: i64,
    campaign_id: i64,
    kind: String,
    params: String,
}

/// Takes the oldest queued job, in one statement so two workers never take the same job. On
/// PostgreSQL the row is locked `FOR UPDATE SKIP LOCKED`: a worker of another server that
/// is claiming the same row at this instant takes the next one instead of waiting (SQLite
/// has one writer at a time, so the statement alone is enough there).
async fn claim(db: &Db, server: &str) -> Result<Option<Claimed>, sqlx::Error> {
    let lock = match db::engine(db) {
        db::Engine::Postgres => " FOR UPDATE SKIP LOCKED",
        db::Engine::Sqlite => "",
    };
    let row: Option<(i64, i64, String, String)> = sqlx::query_as(&format!(
        "UPDATE jobs SET status = 'running', started_at = $1, heartbeat_at = $1, worker = $2,
            progress = 0, message = 'starting', attempts = attempts + 1
         WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1{lock})
           AND status = 'queued'
         RETURNING id, campaign_id, kind, params"
    ))
    .bind(db::now())
    .bind(server)
    .fetch_optional(db)
    .await?;
    Ok(row.map(|(id, campaign_id, kind, params)| Claimed {
        id,
        campaign_id,
        kind,
        params,
    }))
}

async fn worker(state: AppState, n: usize) {
    let mut stopping = state.shutdown.clone();
    loop {
        if *stopping.borrow() {
            return;
        }
        match claim(&state.db, &state.jobs.server).await {
            Ok(Some(job)) => {
                let id = job.id;
                tracing::info!(worker = n, job = id, kind = %job.kind, "job started");
                state.jobs.changed(id);
                run(&state, job).await;
                state.jobs.changed(id);
            }
            Ok(None) => {
                // Woken by a new job; the timeout also picks up jobs queued by another
                // server sharing the database.
                tokio::select! {
                    _ = state.jobs.wake.notified() => {}
                    _ = tokio::time::sleep(Duration::from_secs(2)) => {}
                    _ = stopping.changed() => {}
                }
            }
            Err(e) => {
                tracing::error!(error = %e, "cannot claim a job");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}

#[derive(Clone)]
enum Outcome {
    Done(Box<RawValue>),
    Cancelled,
    Failed(String),
}

async fn run(state: &AppState, job: Claimed) {
    let id = job.id;
    let cancel = state.jobs.register(id);
    // A cancel that came between the claim and the registration of the flag.
    if let Ok(Some((1,))) =
        sqlx::query_as::<_, (i64,)>("SELECT cancel_requested FROM jobs WHERE id = $1")
            .bind(id)
            .fetch_optional(&state.db)
            .await
    {
        cancel.store(true, Ordering::SeqCst);
    }
    let outcome = match prepare_context(state, &job, cancel.clone()).await {
        Ok((ctx, rx)) => execute(state, &job, ctx, rx, &cancel).await,
        Err(e) => Outcome::Failed(e),
    };
    state.jobs.unregister(id);
    // The end is what the work was for: a database busy for a while (another writer holds
    // the lock) must not leave the job "running" with its result lost. Try again for about
    // eight minutes (1, 2, 4, ... 60 s); a job whose end still cannot be stored stays
    // `running` until the server restarts and queues it again (`requeue_interrupted`).
    let mut wait = Duration::from_secs(1);
    for attempt in 1.. {
        match finish(&state.db, &state.jobs.server, &job, outcome.clone()).await {
            Ok(()) => break,
            Err(e) if attempt < 10 => {
                tracing::warn!(job = id, attempt, error = %e, "cannot store the end of a job yet; trying again");
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(Duration::from_secs(60));
            }
            Err(e) => {
                tracing::error!(job = id, error = %e, "cannot store the end of a job");
                break;
            }
        }
    }
}

async fn prepare_context(
    state: &AppState,
    job: &Claimed,
    cancel: Arc<AtomicBool>,
) -> Result<(JobContext, mpsc::UnboundedReceiver<(f64, String)>), String> {
    let internal = |e: sqlx::Error| {
        tracing::error!(job = job.id, error = %e, "cannot load a job's input");
        "internal error while loading the measurements; see the server log".to_string()
    };
    let name: Option<(String,)> = sqlx::query_as("SELECT name FROM campaigns WHERE id = $1")
        .bind(job.campaign_id)
        .fetch_optional(&state.db)
        .await
        .map_err(internal)?;
    let name = name.map(|(n,)| n).unwrap_or_default();
    let sets: Vec<(i64, String)> = sqlx::query_as(
        "SELECT s.id, s.raw FROM job_inputs i JOIN measurement_sets s
            ON s.id = i.measurement_set_id
         WHERE i.job_id = $1 ORDER BY s.id",
    )
    .bind(job.id)
    .fetch_all(&state.db)
    .await
    .map_err(internal)?;
    let raw_files: Vec<(i64, String)> = sqlx::query_as(
        "SELECT f.id, f.raw FROM job_raw_inputs i JOIN raw_files f ON f.id = i.raw_file_id
         WHERE i.job_id = $1 ORDER BY f.id",
    )
    .bind(job.id)
    .fetch_all(&state.db)
    .await
    .map_err(internal)?;
    let calibration = match calibration_job(job) {
        Some(id) => {
            let row: Option<(String, String, Option<String>)> = sqlx::query_as(
                "SELECT j.kind, j.params, r.data FROM jobs j
                 LEFT JOIN results r ON r.job_id = j.id
                 WHERE j.id = $1 AND j.status = 'done'",
            )
            .bind(id)
            .fetch_optional(&state.db)
            .await
            .map_err(internal)?;
            row.and_then(|(kind, params, result)| {
                Some((kind, serde_json::from_str(&params).ok()?, result?))
            })
        }
        None => None,
    };
    let validation = match validation_campaign(job) {
        Some(id) => {
            let name: Option<(String,)> =
                sqlx::query_as("SELECT name FROM campaigns WHERE id = $1")
                    .bind(id)
                    .fetch_optional(&state.db)
                    .await
                    .map_err(internal)?;
            let sets: Vec<(i64, String)> = sqlx::query_as(
                "SELECT id, raw FROM measurement_sets WHERE campaign_id = $1
                 AND id NOT IN (SELECT set_id FROM archived_sets) ORDER BY id",
            )
            .bind(id)
            .fetch_all(&state.db)
            .await
            .map_err(internal)?;
            name.map(|(n,)| (format!("campaign {id} ({n})"), sets))
        }
        None => None,
    };
    let (tx, rx) = mpsc::unbounded_channel();
    Ok((
        JobContext {
            job_id: job.id,
            campaign_id: job.campaign_id,
            campaign_name: name,
            sets,
            raw_files,
            calibration,
            validation,
            progress: Progress::new(tx, cancel),
        },
        rx,
    ))
}

/// The validation campaign the claimed job's kind names in its parameters.
fn validation_campaign(job: &Claimed) -> Option<i64> {
    let kind = super::registry::kind(&job.kind)?;
    let params: Value = serde_json::from_str(&job.params).ok()?;
    kind.validation_campaign(&params)
}

/// The calibration job the claimed job's kind names in its parameters.
fn calibration_job(job: &Claimed) -> Option<i64> {
    let kind = super::registry::kind(&job.kind)?;
    let params: Value = serde_json::from_str(&job.params).ok()?;
    kind.calibration_job(&params)
}

async fn execute(
    state: &AppState,
    job: &Claimed,
    ctx: JobContext,
    mut rx: mpsc::UnboundedReceiver<(f64, String)>,
    cancel: &AtomicBool,
) -> Outcome {
    let Some(kind) = super::registry::kind(&job.kind) else {
        return Outcome::Failed(format!(
            "this server cannot run jobs of kind '{}'",
            job.kind
        ));
    };
    let params: Value = match serde_json::from_str(&job.params) {
        Ok(p) => p,
        Err(e) => return Outcome::Failed(format!("stored parameters: {e}")),
    };
    let mut handle = tokio::task::spawn_blocking(move || kind.run(&params, &ctx));
    let result = loop {
        tokio::select! {
            r = &mut handle => break r,
            Some((f, msg)) = rx.recv() => {
                // Only the newest report matters; skip those already superseded.
                let mut latest = (f, msg);
                while let Ok(next) = rx.try_recv() {
                    latest = next;
                }
                report_progress(state, job.id, latest.0, &latest.1).await;
            }
        }
    };
    match result {
        _ if cancel.load(Ordering::SeqCst) => Outcome::Cancelled,
        Ok(Ok(v)) => Outcome::Done(v),
        Ok(Err(JobError::Cancelled)) => Outcome::Cancelled,
        Ok(Err(JobError::Failed(m))) => Outcome::Failed(m),
        Err(e) => {
            tracing::error!(job = job.id, error = %e, "job panicked");
            Outcome::Failed("internal error: the computation stopped unexpectedly".into())
        }
    }
}

async fn report_progress(state: &AppState, id: i64, fraction: f64, message: &str) {
    let r = sqlx::query(
        "UPDATE jobs SET progress = $1, message = $2
         WHERE id = $3 AND status = 'running' AND worker = $4",
    )
    .bind(fraction)
    .bind(message)
    .bind(id)
    .bind(&state.jobs.server)
    .execute(&state.db)
    .await;
    match r {
        Ok(_) => state.jobs.changed(id),
        Err(e) => tracing::warn!(job = id, error = %e, "cannot store progress"),
    }
}

/// Stores the end of a job. A cancel requested at any time before this point wins (the
/// database flag, not only this process's: the cancel may have come between the claim and
/// the registration of the flag, or from another server), and the result is dropped. Only
/// the server the row names may end it: one that was taken for lost (no heartbeat) and whose
/// job another server took meanwhile stores nothing.
async fn finish(db: &Db, server: &str, job: &Claimed, outcome: Outcome) -> Result<(), sqlx::Error> {
    let (status, error, result) = match outcome {
        Outcome::Done(result) => ("done", None, Some(result)),
        Outcome::Cancelled => ("cancelled", None, None),
        Outcome::Failed(error) => ("failed", Some(error), None),
    };
    let now = db::now();
    let mut tx = db.begin().await?;
    let ended: Option<(String,)> = sqlx::query_as(
        "UPDATE jobs SET
            status = CASE WHEN cancel_requested = 1 THEN 'cancelled' ELSE $1 END,
            message = CASE WHEN cancel_requested = 1 THEN 'cancelled' ELSE $1 END,
            error = CASE WHEN cancel_requested = 1 THEN NULL ELSE $2 END,
            progress = CASE WHEN cancel_requested = 0 AND $1 = 'done' THEN 1 ELSE progress END,
            finished_at = $3
         WHERE id = $4 AND status = 'running' AND worker = $5
         RETURNING status",
    )
    .bind(status)
    .bind(&error)
    .bind(&now)
    .bind(job.id)
    .bind(server)
    .fetch_optional(&mut *tx)
    .await?;
    // None: the campaign was deleted meanwhile, or a restart already failed the job.
    let ended = ended.map(|(s,)| s);
    if let (Some("done"), Some(result)) = (ended.as_deref(), &result) {
        sqlx::query(
            "INSERT INTO results (job_id, campaign_id, kind, data, created_at)
             VALUES ($1, $2, $3, $4, $5)",
        )
        .bind(job.id)
        .bind(job.campaign_id)
        .bind(&job.kind)
        .bind(result.get())
        .bind(&now)
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await?;
    match (ended.as_deref(), &error) {
        (Some("failed"), Some(e)) => tracing::info!(job = job.id, error = %e, "job failed"),
        (Some(s), _) => tracing::info!(job = job.id, status = s, "job ended"),
        (None, _) => tracing::info!(
            job = job.id,
            "job ended after its row was gone or another server took it"
        ),
    }
    Ok(())
}
