//! `paracal serve`: the lab's shared workbench. Campaigns, their measurement files and the jobs
//! run on them live in one SQLite database; scripts and the dashboard use the REST API under
//! `/api` (described at `/api/openapi.json`); `static/` is served at `/`.
//!
//! Layout, in the style of the axum examples: one [`AppState`], one router per resource
//! ([`campaigns`], [`measurements`], [`jobs`], [`models`]) merged by [`app`], one error type
//! ([`error::ApiError`]). Jobs run on blocking threads ([`runner`]), never on the async runtime,
//! so a long identification never delays a request.

use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use axum::extract::DefaultBodyLimit;
use axum::{Extension, Router};
use tokio::sync::watch;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;

use db::Db;

pub mod archive;
pub mod auth;
pub mod campaigns;
pub mod cluster;
pub mod config;
pub mod contract;
pub mod db;
pub mod demo;
pub mod error;
pub mod events;
pub mod exports;
pub mod job_context;
pub mod jobs;
pub mod kinds;
pub mod kinds_measure;
pub mod kinds_selfcal;
pub mod kinds_stiffness;
pub mod measurement_rows;
pub mod measurements;
pub mod models;
pub mod raw_files;
pub mod registry;
pub mod robots;
pub mod runner;
pub mod selfcal_tables;
pub mod session;
pub mod site;
pub mod store;
pub mod upload_formats;
pub mod uploads;
pub mod users;

pub use config::{Config, ServeArgs, Token};
pub use error::ApiError;

/// Largest JSON request body (campaigns, jobs): far above any real one.
pub const JSON_BODY_LIMIT: usize = 1 << 20;

/// What every handler can reach: the database, the settings and the job queue. Cheap to clone
/// (all shared behind `Arc`s), as axum clones it for each request.
#[derive(Clone)]
pub struct AppState {
    pub db: Db,
    pub config: Arc<Config>,
    pub jobs: Arc<runner::JobQueue>,
    /// Users known, tokens verified, failed sign-ins ([`auth`]).
    pub access: Arc<auth::Access>,
    /// The campaign list as last served; every write that changes it calls
    /// [`AppState::campaigns_changed`].
    pub campaign_list: Arc<campaigns::ListCache>,
    /// Turns `true` when the server is shutting down, so that open event streams end and the
    /// graceful shutdown does not wait for browsers that never close them.
    pub shutdown: watch::Receiver<bool>,
    shutdown_tx: Arc<watch::Sender<bool>>,
}

impl AppState {
    /// Opens (creating if needed) and migrates the database, queues again the jobs a stopped
    /// server left `running` ([`cluster::requeue_interrupted`]), starts the job workers and, on an empty database, adds the demo
    /// campaign. Needs a running tokio runtime.
    pub async fn new(config: Config) -> anyhow::Result<AppState> {
        let db = db::connect(&config.database_url, config.db_connections).await?;
        db::migrate(&db).await?;
        // SQLite: this is the file's one server, and every job left running was its
        // predecessor's. PostgreSQL: other servers may be running theirs; only the silent
        // ones are lost (and the sweep finds those that fall silent later).
        let cutoff = db::time_ago(config.job_timeout);
        let lost = match db::engine(&db) {
            db::Engine::Sqlite => cluster::Lost::All,
            db::Engine::Postgres => cluster::Lost::SilentSince(&cutoff),
        };
        let r = cluster::requeue_interrupted(&db, lost, false).await?;
        if r.requeued + r.cancelled + r.failed > 0 {
            tracing::warn!(
                requeued = r.requeued,
                cancelled = r.cancelled,
                failed = r.failed,
                "jobs were running when the server stopped"
            );
        }
        let (shutdown_tx, shutdown) = watch::channel(false);
        let shared = db::engine(&db) == db::Engine::Postgres;
        let state = AppState {
            db,
            config: Arc::new(config),
            jobs: Arc::new(runner::JobQueue::new()),
            access: Arc::new(auth::Access::default()),
            campaign_list: Arc::new(campaigns::ListCache::new(shared)),
            shutdown,
            shutdown_tx: Arc::new(shutdown_tx),
        };
        runner::start_workers(&state);
        cluster::start(&state);
        if state.config.demo {
            demo::seed_if_empty(&state)
                .await
                .context("creating the demo campaign")?;
        }
        Ok(state)
    }

    /// Call after a committed write that changes what `GET /api/campaigns` shows (a campaign,
    /// a measurement set, a job created or deleted).
    pub fn campaigns_changed(&self) {
        self.campaign_list.invalidate();
        self.jobs.campaigns_changed();
    }

    /// Stops the workers from taking new jobs and ends the event streams.
    pub fn begin_shutdown(&self) {
        let _ = self.shutdown_tx.send(true);
    }
}

/// The API described by `/api/openapi.json`; the paths are added by the resource routers.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "Paracal",
        description = "Robot-arm calibration workbench: campaigns, measurement files, \
                       identification and observability jobs. Once the server has users \
                       (or `--token`), requests bring `Authorization: Bearer <token>`: \
                       viewers read, engineers also write, admins also purge and manage \
                       users (`/api/session` tells who is signed in)."
    ),
    components(schemas(jobs::JobStatusName)),
    tags(
        (name = "campaigns", description = "Measurement campaigns and their history"),
        (name = "measurements", description = "Uploading and reading measurement files"),
        (name = "jobs", description = "Identification, observability and pose-selection jobs"),
        (name = "robots", description = "Serial robots of one's own, by name"),
        (name = "meta", description = "Models, job kinds, health, this document"),
        (name = "access", description = "Signing in, and the users of the server (admins)"),
    )
)]
pub struct ApiDoc;

/// The API routes with their OpenAPI document (the document is built from the same handler
/// attributes that register the routes, so the two cannot drift apart).
pub fn api(config: &Config) -> (Router<AppState>, utoipa::openapi::OpenApi) {
    let (router, doc) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(campaigns::router())
        .merge(archive::router())
        .merge(measurements::router(config.max_body_bytes))
        .merge(jobs::router())
        .merge(events::router())
        .merge(exports::router())
        .merge(models::router())
        .merge(robots::router())
        .merge(raw_files::router(config.max_body_bytes))
        .merge(session::router())
        .merge(users::router())
        .split_for_parts();
    (router, contract::completed(doc))
}

/// The whole application: API, OpenAPI document, static files and the JSON fallbacks. Tests
/// call this without a socket.
pub fn app(state: AppState) -> Router {
    let (api, doc) = api(&state.config);
    let doc_json = serde_json::to_string(&doc).unwrap_or_else(|_| "{}".into());
    api.merge(site::router(&doc, state.config.static_dir.clone()))
        .method_not_allowed_fallback(site::method_not_allowed)
        .layer(Extension(models::OpenApiJson(Arc::new(doc_json))))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::authenticate,
        ))
        // JSON bodies are small; the upload routes set the file limit themselves.
        .layer(DefaultBodyLimit::max(JSON_BODY_LIMIT))
        .layer(TraceLayer::new_for_http())
        .with_state(state)
}

/// Runs the server until Ctrl-C or SIGTERM: binds, prints `listening on http://ADDR` (the real
/// port when asked for port 0) once connections are accepted, and serves.
pub async fn serve(config: Config) -> anyhow::Result<()> {
    let bind = config.bind.clone();
    let listener = tokio::net::TcpListener::bind(&bind)
        .await
        .with_context(|| format!("cannot listen on {bind}"))?;
    let addr: SocketAddr = listener.local_addr()?;
    let state = AppState::new(config).await?;
    if !addr.ip().is_loopback()
        && !state.config.open
        && !auth::closed(&state)
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?
    {
        state.begin_shutdown();
        anyhow::bail!(
            "refusing to serve {addr} open: this server has no users and no --token, so anyone \
             who can reach it could change or purge the lab's history. Add a user first \
             (paracal user add NAME --role admin --database ...), or give --token, or pass \
             --open to serve it open anyway"
        );
    }
    let router = app(state.clone()).into_make_service_with_connect_info::<SocketAddr>();
    // Printed on stdout (logs go to stderr), exactly this, for scripts and tests to read.
    println!("listening on http://{addr}");
    tracing::info!(%addr, "serving");

    let mut stopping = state.shutdown.clone();
    let server = axum::serve(listener, router).with_graceful_shutdown(async move {
        let _ = stopping.wait_for(|s| *s).await;
    });
    let server = tokio::spawn(async move { server.await });
    shutdown_signal().await;
    tracing::info!("shutting down");
    state.begin_shutdown();
    // Requests in flight get a few seconds; running jobs are queued again for the next start.
    match tokio::time::timeout(Duration::from_secs(5), server).await {
        Ok(Ok(Ok(()))) => {}
        Ok(Ok(Err(e))) => tracing::error!(error = %e, "server error"),
        Ok(Err(e)) => tracing::error!(error = %e, "server task failed"),
        Err(_) => tracing::warn!("connections still open after 5 s; closing them"),
    }
    cluster::requeue_interrupted(&state.db, cluster::Lost::OfServer(&state.jobs.server), true)
        .await?;
    state.jobs.queued();
    state.db.close().await;
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// Starts the tracing subscriber (logs on stderr, `RUST_LOG` filter, `info` by default).
/// Does nothing when one is already installed (tests start several servers in one process).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

/// Where `static/` is when none is given: next to the working directory (`cargo run` from the
/// workspace root), else the workspace this binary was built from.
pub fn default_static_dir() -> PathBuf {
    let here = PathBuf::from("static");
    if here.is_dir() {
        return here;
    }
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../static"))
}
