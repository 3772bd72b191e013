//! `/api/jobs` and `/api/campaigns/{id}/jobs`: submitting, watching and cancelling jobs.

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::IntoResponse;
use axum::Json;
use futures_util::stream::{self, Stream};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use serde_json::{Map, Value};
use tokio::sync::broadcast::error::RecvError;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::Actor;
use super::db::{self, Db, Violation};
use super::error::{ApiJson, ApiPath, ApiQuery, ApiResult, ErrorBody};
use super::kinds::{self, ArmSummary, CampaignInfo};
use super::registry;
use super::{ApiError, AppState};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_job))
        .routes(routes!(list_jobs_route))
        .routes(routes!(get_job))
        .routes(routes!(cancel_job))
        .routes(routes!(job_events))
        .routes(routes!(job_kinds))
}

/// A job as the API shows it. `result` is the same JSON as the command line's `--json`
/// output for that kind; `error` says why a failed job failed.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobView {
    pub id: i64,
    pub campaign_id: i64,
    pub kind: String,
    /// The parameters with the defaults filled in.
    #[schema(value_type = Object)]
    pub params: Box<RawValue>,
    /// queued, running, done, failed or cancelled
    pub status: String,
    /// 0 to 1
    pub progress: f64,
    pub message: String,
    #[schema(value_type = Option<Object>)]
    pub result: Option<Box<RawValue>>,
    pub error: Option<String>,
    pub cancel_requested: bool,
    /// Times the job was started: more than 1 when the server stopped while it ran and it
    /// was queued again.
    pub attempts: i64,
    /// The measurement sets the job read.
    pub measurement_sets: Vec<i64>,
    pub created_by: String,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

impl JobView {
    pub fn is_finished(&self) -> bool {
        matches!(self.status.as_str(), "done" | "failed" | "cancelled")
    }
}

#[derive(sqlx::FromRow)]
struct JobRow {
    id: i64,
    campaign_id: i64,
    kind: String,
    params: String,
    status: String,
    progress: f64,
    message: String,
    error: Option<String>,
    cancel_requested: i64,
    attempts: i64,
    created_by: String,
    created_at: String,
    started_at: Option<String>,
    finished_at: Option<String>,
    result: Option<String>,
}

const JOB_SELECT: &str = "SELECT j.id, j.campaign_id, j.kind, j.params, j.status, j.progress,
    j.message, j.error, j.cancel_requested, j.attempts, j.created_by, j.created_at, j.started_at,
    j.finished_at, r.data AS result
    FROM jobs j LEFT JOIN results r ON r.job_id = j.id";

fn raw(text: String) -> Result<Box<RawValue>, ApiError> {
    RawValue::from_string(text).map_err(|e| ApiError::internal(format!("stored JSON: {e}")))
}

fn view(row: JobRow, measurement_sets: Vec<i64>) -> ApiResult<JobView> {
    Ok(JobView {
        id: row.id,
        campaign_id: row.campaign_id,
        kind: row.kind,
        params: raw(row.params)?,
        status: row.status,
        progress: row.progress,
        message: row.message,
        result: row.result.map(raw).transpose()?,
        error: row.error,
        cancel_requested: row.cancel_requested != 0,
        attempts: row.attempts,
        measurement_sets,
        created_by: row.created_by,
        created_at: row.created_at,
        started_at: row.started_at,
        finished_at: row.finished_at,
    })
}

pub async fn fetch_job(db: &Db, id: i64) -> ApiResult<Option<JobView>> {
    let row: Option<JobRow> = sqlx::query_as(&format!("{JOB_SELECT} WHERE j.id = $1"))
        .bind(id)
        .fetch_optional(db)
        .await?;
    let Some(row) = row else { return Ok(None) };
    let sets: Vec<(i64,)> =
        sqlx::query_as("SELECT measurement_set_id FROM job_inputs WHERE job_id = $1 ORDER BY 1")
            .bind(id)
            .fetch_all(db)
            .await?;
    Ok(Some(view(row, sets.into_iter().map(|(s,)| s).collect())?))
}

pub async fn require_job(db: &Db, id: i64) -> ApiResult<JobView> {
    fetch_job(db, id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no job {id}")))
}

/// Jobs, newest first, optionally of one campaign and one status.
pub async fn list_jobs(
    db: &Db,
    campaign: Option<i64>,
    status: Option<&str>,
    limit: usize,
) -> ApiResult<Vec<JobView>> {
    let limit = i64::try_from(limit).unwrap_or(i64::MAX);
    let rows: Vec<JobRow> = sqlx::query_as(&format!(
        "{JOB_SELECT} WHERE ($1 IS NULL OR j.campaign_id = $1)
            AND ($2 IS NULL OR j.status = $2)
         ORDER BY j.id DESC LIMIT $3"
    ))
    .bind(campaign)
    .bind(status)
    .bind(limit)
    .fetch_all(db)
    .await?;
    let inputs: Vec<(i64, i64)> = sqlx::query_as(
        "SELECT i.job_id, i.measurement_set_id FROM job_inputs i JOIN jobs j ON j.id = i.job_id
         WHERE ($1 IS NULL OR j.campaign_id = $1) ORDER BY 1, 2",
    )
    .bind(campaign)
    .fetch_all(db)
    .await?;
    rows.into_iter()
        .map(|r| {
            let sets = inputs
                .iter()
                .filter(|(j, _)| *j == r.id)
                .map(|(_, s)| *s)
                .collect();
            view(r, sets)
        })
        .collect()
}

/// What a job submission needs of its campaign; 409 when the campaign is archived.
async fn campaign_info(db: &Db, id: i64) -> ApiResult<CampaignInfo> {
    let name = super::store::require_active_campaign(db, id).await?;
    let arms: Vec<(String, String, Option<String>, i64)> = sqlx::query_as(
        "SELECT a.label, a.layout, a.model,
            (SELECT COUNT(*) FROM measurements m
             WHERE m.arm_id = a.id AND m.role = 'identification'
             AND m.set_id NOT IN (SELECT set_id FROM archived_sets))
         FROM arms a WHERE a.campaign_id = $1 ORDER BY a.id",
    )
    .bind(id)
    .fetch_all(db)
    .await?;
    let sets: Vec<(i64,)> = sqlx::query_as(
        "SELECT id FROM measurement_sets WHERE campaign_id = $1
             AND id NOT IN (SELECT set_id FROM archived_sets) ORDER BY id",
    )
    .bind(id)
    .fetch_all(db)
    .await?;
    Ok(CampaignInfo {
        id,
        name,
        arms: arms
            .into_iter()
            .map(|(label, layout, model, identification_rows)| ArmSummary {
                label,
                layout,
                model,
                identification_rows,
            })
            .collect(),
        sets: sets.into_iter().map(|(s,)| s).collect(),
        raw_files: super::raw_files::kinds_of(db, id).await?,
    })
}

/// A job whose result is a calibration: it exists, is done, and is of a kind that makes one.
async fn check_calibration_job(db: &Db, id: i64) -> ApiResult<()> {
    let row: Option<(String, String)> =
        sqlx::query_as("SELECT kind, status FROM jobs WHERE id = $1")
            .bind(id)
            .fetch_optional(db)
            .await?;
    match row {
        None => Err(ApiError::unprocessable(format!("calibration: no job {id}"))),
        Some((kind, _)) if !kinds::CALIBRATION_KINDS.contains(&kind.as_str()) => {
            Err(ApiError::unprocessable(format!(
                "calibration: job {id} is of kind {kind}; a calibration comes from an {} job",
                kinds::CALIBRATION_KINDS.join(" or ")
            )))
        }
        Some((_, status)) if status != "done" => Err(ApiError::unprocessable(format!(
            "calibration: job {id} is {status}; evaluate a finished job"
        ))),
        Some(_) => Ok(()),
    }
}

/// Checks a job request and queues it; returns the new job's id.
pub async fn submit(
    state: &AppState,
    campaign_id: i64,
    mut body: Map<String, Value>,
    by: &str,
) -> ApiResult<i64> {
    let kind_name = match body.remove("kind") {
        Some(Value::String(k)) => k,
        Some(_) => return Err(ApiError::unprocessable("kind: must be a string")),
        None => {
            return Err(ApiError::unprocessable(format!(
                "kind: missing; available kinds: {}",
                registry::available_names().join(", ")
            )))
        }
    };
    // The request may also nest the parameters: {"kind": .., "params": {..}}.
    match body.remove("params") {
        Some(Value::Object(nested)) => {
            for (k, v) in nested {
                body.entry(k).or_insert(v);
            }
        }
        None => {}
        Some(_) => {
            return Err(ApiError::unprocessable(
                "params: must be an object of job parameters (or give them at the top level)",
            ))
        }
    }
    let Some(kind) = registry::kind(&kind_name) else {
        let available = registry::available_names().join(", ");
        return Err(ApiError::unprocessable(format!(
            "unknown kind '{kind_name}'; available kinds: {available}"
        )));
    };
    let info = campaign_info(&state.db, campaign_id).await?;
    // A stored robot named by the request or by its arm travels in the job's parameters.
    let arm_model = body
        .get("arm")
        .and_then(Value::as_str)
        .map(str::to_string)
        .or_else(|| (info.arms.len() == 1).then(|| info.arms[0].label.clone()))
        .and_then(|a| info.arms.iter().find(|x| x.label == a))
        .and_then(|x| x.model.clone());
    super::robots::resolve_stored_robot(&state.db, kind, &mut body, arm_model.as_deref()).await?;
    let params = kind.prepare(body, &info).map_err(ApiError::unprocessable)?;
    if let Some(source) = kind.calibration_job(&params) {
        check_calibration_job(&state.db, source).await?;
    }
    if let Some(other) = kind.validation_campaign(&params) {
        let found: Option<(i64,)> = sqlx::query_as(
            "SELECT COUNT(*) FROM measurement_sets WHERE campaign_id = $1
             AND id NOT IN (SELECT set_id FROM archived_sets) HAVING COUNT(*) > 0",
        )
        .bind(other)
        .fetch_optional(&state.db)
        .await?;
        if found.is_none() {
            return Err(ApiError::unprocessable(format!(
                "validate: campaign {other} does not exist or has no measurements"
            )));
        }
    }
    let mut tx = state.db.begin().await?;
    let (id_col, id_val) = db::new_id(db::engine(&state.db), "jobs");
    let (id,): (i64,) = sqlx::query_as(&format!(
        "INSERT INTO jobs ({id_col}campaign_id, kind, params, status, created_by, created_at)
         VALUES ({id_val}$1, $2, $3, 'queued', $4, $5) RETURNING id"
    ))
    .bind(campaign_id)
    .bind(kind.name())
    .bind(params.to_string())
    .bind(by)
    .bind(db::now())
    .fetch_one(&mut *tx)
    .await
    .map_err(ApiError::on_violation(Violation::ForeignKey, || {
        ApiError::not_found(format!("no campaign {campaign_id}"))
    }))?;
    let sets: &[i64] = if kind.reads_measurements() {
        &info.sets
    } else {
        &[]
    };
    for set in sets {
        sqlx::query("INSERT INTO job_inputs (job_id, measurement_set_id) VALUES ($1, $2)")
            .bind(id)
            .bind(set)
            .execute(&mut *tx)
            .await
            .map_err(ApiError::on_violation(Violation::ForeignKey, || {
                ApiError::conflict(format!(
                    "measurement set {set} was deleted meanwhile; submit again"
                ))
            }))?;
    }
    for file in kind.raw_inputs(&params) {
        sqlx::query("INSERT INTO job_raw_inputs (job_id, raw_file_id) VALUES ($1, $2)")
            .bind(id)
            .bind(file)
            .execute(&mut *tx)
            .await
            .map_err(ApiError::on_violation(Violation::ForeignKey, || {
                ApiError::conflict(format!(
                    "raw file {file} was deleted meanwhile; submit again"
                ))
            }))?;
    }
    tx.commit().await?;
    state.campaigns_changed();
    state.jobs.queued();
    state.jobs.changed(id);
    tracing::info!(
        job = id,
        campaign = campaign_id,
        kind = kind.name(),
        by,
        "job queued"
    );
    Ok(id)
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Submitted {
    pub id: i64,
    pub status: String,
}

/// Submit a job on the campaign's measurements: `{"kind": "identify", "arm": "1", "model":
/// "hybrid", "level": 2, "residual": "l2"}`. `/api/job_kinds` lists the kinds and their
/// parameters; a kind that is unknown or not available yet is a 422.
/// A job request as documented; the handler reads it as a JSON object (`kind`, and the
/// kind's parameters at the top level or under `params`).
#[derive(Serialize, ToSchema)]
pub struct JobRequest {
    /// The job kind (`GET /api/job_kinds` lists each with its parameters).
    pub kind: JobKindName,
    /// The kind's parameters; they may also be given at the top level.
    #[schema(value_type = Option<Object>)]
    pub params: Option<Value>,
}

/// The registered job kinds ([`registry::available_names`]; a test keeps the two equal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobKindName {
    Identify,
    Diagnose,
    Evaluate,
    Observability,
    SelectPoses,
    SelfcalIdentify,
    SelfcalSimulate,
    SphereFit,
    Register,
    Reduce,
    Drift,
    GravityMap,
    Influence,
    Loadcases,
    StiffnessIdentify,
}

impl JobKindName {
    pub const ALL: [JobKindName; 15] = [
        JobKindName::Identify,
        JobKindName::Diagnose,
        JobKindName::Evaluate,
        JobKindName::Observability,
        JobKindName::SelectPoses,
        JobKindName::SelfcalIdentify,
        JobKindName::SelfcalSimulate,
        JobKindName::SphereFit,
        JobKindName::Register,
        JobKindName::Reduce,
        JobKindName::Drift,
        JobKindName::GravityMap,
        JobKindName::Influence,
        JobKindName::Loadcases,
        JobKindName::StiffnessIdentify,
    ];
}

#[utoipa::path(post, path = "/api/campaigns/{id}/jobs", tag = "jobs",
    params(("id" = i64, Path, description = "campaign id")),
    request_body(content = JobRequest, description = "kind and its parameters"),
    responses((status = 202, body = Submitted), (status = 404, body = ErrorBody),
        (status = 422, body = ErrorBody)))]
async fn create_job(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    actor: Actor,
    ApiJson(body): ApiJson<Map<String, Value>>,
) -> ApiResult<impl IntoResponse> {
    let job = submit(&state, id, body, &actor.0).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(Submitted {
            id: job,
            status: "queued".into(),
        }),
    ))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobsQuery {
    /// Only the jobs of this campaign.
    pub campaign: Option<i64>,
    /// Only jobs with this status.
    #[param(value_type = Option<JobStatusName>)]
    pub status: Option<String>,
    /// Most jobs returned (default 100, at most 100000).
    #[param(maximum = 100_000)]
    pub limit: Option<usize>,
}

/// The states of a job (documentation of `?status=`).
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobStatusName {
    Queued,
    Running,
    Done,
    Failed,
    Cancelled,
}

/// The largest `?limit=` of the lists (jobs, history).
pub const MAX_LIMIT: usize = 100_000;

/// 400 for a `?limit=` above [`MAX_LIMIT`].
pub fn check_limit(limit: Option<usize>) -> ApiResult<()> {
    match limit {
        Some(n) if n > MAX_LIMIT => Err(ApiError::bad_request(format!(
            "limit: {n} is more than {MAX_LIMIT}"
        ))),
        _ => Ok(()),
    }
}

/// Jobs, newest first (the queue: `?status=queued`).
#[utoipa::path(get, path = "/api/jobs", tag = "jobs", params(JobsQuery),
    responses((status = 200, body = Vec<JobView>)))]
async fn list_jobs_route(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<JobsQuery>,
) -> ApiResult<Json<Vec<JobView>>> {
    check_limit(q.limit)?;
    if let Some(s) = &q.status {
        if !matches!(
            s.as_str(),
            "queued" | "running" | "done" | "failed" | "cancelled"
        ) {
            return Err(ApiError::bad_request(format!(
                "status '{s}': one of queued, running, done, failed, cancelled"
            )));
        }
    }
    Ok(Json(
        list_jobs(
            &state.db,
            q.campaign,
            q.status.as_deref(),
            q.limit.unwrap_or(100),
        )
        .await?,
    ))
}

/// One job with its progress and, when done, its result.
#[utoipa::path(get, path = "/api/jobs/{id}", tag = "jobs",
    params(("id" = i64, Path, description = "job id")),
    responses((status = 200, body = JobView), (status = 404, body = ErrorBody)))]
async fn get_job(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<JobView>> {
    Ok(Json(require_job(&state.db, id).await?))
}

/// Cancel a job: a queued job is cancelled at once (200); a running one at its next
/// progress point, its result discarded (202); a finished one cannot be (409).
#[utoipa::path(post, path = "/api/jobs/{id}/cancel", tag = "jobs",
    params(("id" = i64, Path, description = "job id")),
    responses((status = 200, body = JobView), (status = 202, body = JobView),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
async fn cancel_job(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<impl IntoResponse> {
    require_job(&state.db, id).await?;
    let now = db::now();
    let queued = sqlx::query(
        "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, message = 'cancelled',
            finished_at = $1
         WHERE id = $2 AND status = 'queued'",
    )
    .bind(&now)
    .bind(id)
    .execute(&state.db)
    .await?;
    if queued.rows_affected() == 1 {
        state.jobs.changed(id);
        return Ok((StatusCode::OK, Json(require_job(&state.db, id).await?)));
    }
    let running = sqlx::query(
        "UPDATE jobs SET cancel_requested = 1, message = 'cancelling'
         WHERE id = $1 AND status = 'running'",
    )
    .bind(id)
    .execute(&state.db)
    .await?;
    if running.rows_affected() == 1 {
        // Here, or on the server that runs it (the heartbeat also reads the flag).
        state.jobs.cancel_anywhere(id);
        state.jobs.changed(id);
        return Ok((
            StatusCode::ACCEPTED,
            Json(require_job(&state.db, id).await?),
        ));
    }
    let job = require_job(&state.db, id).await?;
    Err(ApiError::conflict(format!(
        "job {id} is already {}; only queued or running jobs can be cancelled",
        job.status
    )))
}

/// Progress as Server-Sent Events: an event `progress` with the job JSON now and on each
/// change, and a last event `end` (the job done, failed or cancelled, with its result).
#[utoipa::path(get, path = "/api/jobs/{id}/events", tag = "jobs",
    params(("id" = i64, Path, description = "job id")),
    responses((status = 200, content_type = "text/event-stream",
        description = "events `progress` and a final `end`, data: the job JSON"),
        (status = 404, body = ErrorBody)))]
async fn job_events(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    // Subscribe before the first read, so no change between the two is missed.
    let changes = state.jobs.subscribe();
    let first = require_job(&state.db, id).await?;
    let stopping = state.shutdown.clone();
    struct S {
        state: AppState,
        changes: tokio::sync::broadcast::Receiver<i64>,
        stopping: tokio::sync::watch::Receiver<bool>,
        pending: Option<JobView>,
        last: Option<(String, f64, String)>,
        ended: bool,
    }
    let s = S {
        state,
        changes,
        stopping,
        pending: Some(first),
        last: None,
        ended: false,
    };
    let stream = stream::unfold(s, move |mut s| async move {
        loop {
            if s.ended {
                return None;
            }
            if let Some(job) = s.pending.take() {
                let key = (job.status.clone(), job.progress, job.message.clone());
                if s.last.as_ref() != Some(&key) {
                    s.last = Some(key);
                    let end = job.is_finished();
                    s.ended = end;
                    let data = serde_json::to_string(&job).unwrap_or_else(|_| "{}".into());
                    let event = Event::default()
                        .event(if end { "end" } else { "progress" })
                        .data(data);
                    return Some((Ok(event), s));
                }
            }
            // Wait for a change of this job (or a periodic re-read: a change may come from
            // another server on the same database).
            let woke = tokio::select! {
                r = s.changes.recv() => match r {
                    Ok(changed) => changed == id,
                    Err(RecvError::Lagged(_)) => true,
                    Err(RecvError::Closed) => return None,
                },
                _ = tokio::time::sleep(Duration::from_secs(5)) => true,
                _ = s.stopping.wait_for(|v| *v) => return None,
            };
            if woke {
                match fetch_job(&s.state.db, id).await {
                    Ok(Some(job)) => s.pending = Some(job),
                    // Deleted with its campaign, or the database is gone: end the stream.
                    _ => return None,
                }
            }
        }
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

#[derive(Debug, Serialize, ToSchema)]
pub struct KindInfo {
    pub name: String,
    pub description: String,
    /// True for every kind listed: a kind this server does not run is not listed (the
    /// dashboard greys out a view whose kind is missing).
    pub available: bool,
    /// (name, meaning) of each parameter.
    pub parameters: Vec<(String, String)>,
}

/// The job kinds this server runs.
#[utoipa::path(get, path = "/api/job_kinds", tag = "meta",
    responses((status = 200, body = Vec<KindInfo>)))]
async fn job_kinds() -> Json<Vec<KindInfo>> {
    let out: Vec<KindInfo> = registry::KINDS
        .iter()
        .map(|k| KindInfo {
            name: k.name().into(),
            description: k.description().into(),
            available: true,
            parameters: k
                .parameters()
                .iter()
                .map(|(n, d)| (n.to_string(), d.to_string()))
                .collect(),
        })
        .collect();
    Json(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_documented_kinds_are_the_registered_ones() {
        let documented: Vec<String> = super::JobKindName::ALL
            .iter()
            .map(|k| {
                serde_json::to_value(k)
                    .unwrap()
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect();
        assert_eq!(documented, super::registry::available_names());
    }
}
