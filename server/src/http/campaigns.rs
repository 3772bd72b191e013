//! `/api/campaigns`: a campaign is one calibration effort (its arms, its measurement files, the
//! jobs run on them). Its history lists every file and job, newest first, with who and when.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::archive::{self, ArchivedQuery, AuditEntry, DeleteQuery};
use super::auth::{Actor, Caller};
use super::db::{self, Db};
use super::error::{ApiJson, ApiPath, ApiQuery, ApiResult, ErrorBody};
use super::jobs::{self, JobView};
use super::measurements::{self, MeasurementSetInfo};
use super::store::{require_active_campaign, require_campaign, ArchiveMark};
use super::{ApiError, AppState};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_campaigns, create_campaign))
        .routes(routes!(get_campaign, update_campaign, delete_campaign))
        .routes(routes!(campaign_history))
        .routes(routes!(set_arm_model))
}

/// A campaign in the list.
#[derive(Debug, Serialize, ToSchema, sqlx::FromRow)]
pub struct CampaignSummary {
    pub id: i64,
    pub name: String,
    pub description: String,
    pub created_by: String,
    pub created_at: String,
    pub measurement_set_count: i64,
    pub row_count: i64,
    pub job_count: i64,
    /// Newest upload or job, or the creation time.
    pub updated_at: String,
    /// When and by whom it was archived (only in `?archived=true`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub archived_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub archived_by: Option<String>,
    #[sqlx(skip)]
    pub arms: Vec<String>,
}

/// An arm of a campaign, with the rows measured on it.
#[derive(Debug, Serialize, ToSchema, sqlx::FromRow)]
pub struct ArmInfo {
    pub label: String,
    /// `paragrip` (phi0_deg, phi1_deg, phi4_deg) or `serial:N` (q1_deg .. qN_deg).
    pub layout: String,
    /// The model the campaign names for this arm (jobs use it when they name none).
    pub model: Option<String>,
    pub rows: i64,
    pub identification_rows: i64,
    pub reference_rows: i64,
    pub poses: i64,
}

#[derive(Debug, Default, Serialize, ToSchema)]
pub struct JobCounts {
    pub queued: i64,
    pub running: i64,
    pub done: i64,
    pub failed: i64,
    pub cancelled: i64,
}

/// One campaign with its arms and measurement sets (without their raw text).
#[derive(Debug, Serialize, ToSchema)]
pub struct CampaignDetail {
    pub id: i64,
    pub name: String,
    pub description: String,
    pub created_by: String,
    pub created_at: String,
    pub row_count: i64,
    pub arms: Vec<ArmInfo>,
    /// The sets that are not archived (the history lists all).
    pub measurement_sets: Vec<MeasurementSetInfo>,
    pub job_counts: JobCounts,
    /// Set when the campaign is archived: it takes no uploads or jobs until restored.
    pub archived: Option<ArchiveMark>,
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewCampaign {
    pub name: String,
    #[serde(default)]
    pub description: String,
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CampaignUpdate {
    pub name: Option<String>,
    pub description: Option<String>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Created {
    pub id: i64,
}

fn check_name(name: &str) -> ApiResult<String> {
    let name = name.trim();
    if name.is_empty() {
        return Err(ApiError::unprocessable("name: a campaign needs a name"));
    }
    if name.chars().count() > 200 {
        return Err(ApiError::unprocessable("name: at most 200 characters"));
    }
    // A NUL or a line break in a name breaks the lists, the report's title and file names.
    if name.chars().any(char::is_control) {
        return Err(ApiError::unprocessable(
            "name: no control characters (tabs, line breaks, NUL)",
        ));
    }
    Ok(name.to_string())
}

fn check_description(d: &str) -> ApiResult<String> {
    if d.chars().count() > 10_000 {
        return Err(ApiError::unprocessable(
            "description: at most 10000 characters",
        ));
    }
    Ok(d.to_string())
}

/// The campaign list is what every dashboard and script polls, and building it takes several
/// queries; it is kept serialised until a write changes it. The generation counter is bumped
/// after each such write commits and read before each rebuild, so a list built from data
/// older than the newest write is never served. The age limit bounds how stale the list can
/// be should another server write to the same SQLite file. A cache made `shared` (the
/// database is PostgreSQL, where several servers are the point and their writes are not
/// seen here) keeps nothing: every list is built from the database.
#[derive(Default)]
pub struct ListCache {
    shared: bool,
    generation: AtomicU64,
    cached: Mutex<Option<(u64, Instant, Bytes)>>,
}

const LIST_MAX_AGE: Duration = Duration::from_secs(1);

impl ListCache {
    /// `shared`: other servers write to the database too (nothing is cached).
    pub fn new(shared: bool) -> ListCache {
        ListCache {
            shared,
            ..ListCache::default()
        }
    }

    pub fn invalidate(&self) {
        self.generation.fetch_add(1, Ordering::SeqCst);
    }

    fn get(&self) -> (u64, Option<Bytes>) {
        let generation = self.generation.load(Ordering::SeqCst);
        if self.shared {
            return (generation, None);
        }
        let hit = self.cached.lock().ok().and_then(|c| match c.as_ref() {
            Some((g, at, bytes)) if *g == generation && at.elapsed() < LIST_MAX_AGE => {
                Some(bytes.clone())
            }
            _ => None,
        });
        (generation, hit)
    }

    fn put(&self, generation: u64, bytes: Bytes) {
        if self.shared {
            return;
        }
        if let Ok(mut c) = self.cached.lock() {
            *c = Some((generation, Instant::now(), bytes));
        }
    }
}

/// List the campaigns, newest first.
#[utoipa::path(get, path = "/api/campaigns", tag = "campaigns", params(ArchivedQuery),
    responses((status = 200, body = Vec<CampaignSummary>)))]
async fn list_campaigns(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<ArchivedQuery>,
) -> ApiResult<Response> {
    if q.archived.unwrap_or(false) {
        // Rarely asked for: built each time, never cached.
        let list = build_campaign_list(&state.db, true).await?;
        return Ok(Json(list).into_response());
    }
    let (generation, hit) = state.campaign_list.get();
    let bytes = match hit {
        Some(b) => b,
        None => {
            let list = build_campaign_list(&state.db, false).await?;
            let bytes = Bytes::from(serde_json::to_vec(&list).map_err(ApiError::internal)?);
            state.campaign_list.put(generation, bytes.clone());
            bytes
        }
    };
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

/// The campaigns that are not archived (or, with `archived`, those that are).
async fn build_campaign_list(db: &Db, archived: bool) -> Result<Vec<CampaignSummary>, sqlx::Error> {
    let mut list: Vec<CampaignSummary> = sqlx::query_as(&format!(
        "SELECT c.id, c.name, c.description, c.created_by, c.created_at,
            (SELECT COUNT(*) FROM measurement_sets s WHERE s.campaign_id = c.id
                AND s.id NOT IN (SELECT set_id FROM archived_sets))
                AS measurement_set_count,
            (SELECT CAST(COALESCE(SUM(s.row_count), 0) AS BIGINT) FROM measurement_sets s
                WHERE s.campaign_id = c.id AND s.id NOT IN (SELECT set_id FROM archived_sets))
                AS row_count,
            (SELECT COUNT(*) FROM jobs j WHERE j.campaign_id = c.id) AS job_count,
            COALESCE((SELECT MAX(x.at) FROM (
                SELECT s.created_at AS at FROM measurement_sets s WHERE s.campaign_id = c.id
                UNION ALL
                SELECT j.created_at AS at FROM jobs j WHERE j.campaign_id = c.id) x),
                c.created_at) AS updated_at,
            ac.archived_at, ac.archived_by
         FROM campaigns c LEFT JOIN archived_campaigns ac ON ac.campaign_id = c.id
         WHERE ac.campaign_id IS {} NULL ORDER BY c.id DESC",
        if archived { "NOT" } else { "" }
    ))
    .fetch_all(db)
    .await?;
    let arms: Vec<(i64, String)> =
        // An arm whose rows are all in archived sets is not listed (its sets are hidden).
        sqlx::query_as(
            "SELECT a.campaign_id, a.label FROM arms a WHERE EXISTS (
                SELECT 1 FROM measurements m WHERE m.arm_id = a.id
                AND m.set_id NOT IN (SELECT set_id FROM archived_sets))
             ORDER BY a.id",
        )
            .fetch_all(db)
            .await?;
    for (campaign, label) in arms {
        if let Some(c) = list.iter_mut().find(|c| c.id == campaign) {
            c.arms.push(label);
        }
    }
    Ok(list)
}

/// Create a campaign.
#[utoipa::path(post, path = "/api/campaigns", tag = "campaigns", request_body = NewCampaign,
    responses((status = 201, body = Created), (status = 422, body = ErrorBody)))]
async fn create_campaign(
    State(state): State<AppState>,
    actor: Actor,
    ApiJson(body): ApiJson<NewCampaign>,
) -> ApiResult<impl IntoResponse> {
    let name = check_name(&body.name)?;
    let description = check_description(&body.description)?;
    let id = insert_campaign(&state.db, &name, &description, &actor.0).await?;
    state.campaigns_changed();
    Ok((StatusCode::CREATED, Json(Created { id })))
}

pub async fn insert_campaign(
    db: &Db,
    name: &str,
    description: &str,
    by: &str,
) -> Result<i64, sqlx::Error> {
    let (id_col, id_val) = db::new_id(db::engine(db), "campaigns");
    let (id,): (i64,) = sqlx::query_as(&format!(
        "INSERT INTO campaigns ({id_col}name, description, created_by, created_at)
         VALUES ({id_val}$1, $2, $3, $4) RETURNING id"
    ))
    .bind(name)
    .bind(description)
    .bind(by)
    .bind(db::now())
    .fetch_one(db)
    .await?;
    Ok(id)
}

/// One campaign: its arms, measurement sets (without the raw files) and job counts.
/// An archived campaign is not found (404, as after a delete) unless `?archived=true`, which
/// also lists the archived measurement sets, each with its mark.
#[utoipa::path(get, path = "/api/campaigns/{id}", tag = "campaigns",
    params(("id" = i64, Path, description = "campaign id"), ArchivedQuery),
    responses((status = 200, body = CampaignDetail), (status = 404, body = ErrorBody)))]
async fn get_campaign(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<ArchivedQuery>,
) -> ApiResult<Json<CampaignDetail>> {
    let row: Option<(String, String, String, String)> = sqlx::query_as(
        "SELECT name, description, created_by, created_at FROM campaigns WHERE id = $1",
    )
    .bind(id)
    .fetch_optional(&state.db)
    .await?;
    let Some((name, description, created_by, created_at)) = row else {
        return Err(ApiError::not_found(format!("no campaign {id}")));
    };
    let archived = super::store::campaign_mark(&state.db, id).await?;
    if let (Some(m), false) = (&archived, q.archived.unwrap_or(false)) {
        return Err(ApiError::not_found(format!(
            "campaign {id} was archived by {} at {}: GET /api/campaigns/{id}?archived=true \
             reads it, POST /api/campaigns/{id}/restore brings it back",
            m.archived_by, m.archived_at
        )));
    }
    let arms: Vec<ArmInfo> = sqlx::query_as(
        "SELECT a.label, a.layout, a.model,
            COUNT(m.id) AS rows,
            COALESCE(SUM(CASE WHEN m.role = 'identification' THEN 1 ELSE 0 END), 0)
                AS identification_rows,
            COALESCE(SUM(CASE WHEN m.role = 'reference' THEN 1 ELSE 0 END), 0)
                AS reference_rows,
            COUNT(DISTINCT m.pose) AS poses
         FROM arms a LEFT JOIN measurements m ON m.arm_id = a.id
            AND m.set_id NOT IN (SELECT set_id FROM archived_sets)
         WHERE a.campaign_id = $1 GROUP BY a.id, a.label, a.layout, a.model
         HAVING COUNT(m.id) > 0 ORDER BY a.id",
    )
    .bind(id)
    .fetch_all(&state.db)
    .await?;
    let sets = measurements::list_sets(&state.db, id, q.archived.unwrap_or(false)).await?;
    let counts: Vec<(String, i64)> =
        sqlx::query_as("SELECT status, COUNT(*) FROM jobs WHERE campaign_id = $1 GROUP BY status")
            .bind(id)
            .fetch_all(&state.db)
            .await?;
    let mut job_counts = JobCounts::default();
    for (status, n) in counts {
        match status.as_str() {
            "queued" => job_counts.queued = n,
            "running" => job_counts.running = n,
            "done" => job_counts.done = n,
            "failed" => job_counts.failed = n,
            _ => job_counts.cancelled += n,
        }
    }
    Ok(Json(CampaignDetail {
        id,
        name,
        description,
        created_by,
        created_at,
        row_count: sets
            .iter()
            .filter(|s| s.archived.is_none())
            .map(|s| s.rows)
            .sum(),
        arms,
        measurement_sets: sets,
        job_counts,
        archived,
    }))
}

/// Rename a campaign or change its description.
#[utoipa::path(put, path = "/api/campaigns/{id}", tag = "campaigns",
    params(("id" = i64, Path, description = "campaign id")), request_body = CampaignUpdate,
    responses((status = 200, body = Created), (status = 404, body = ErrorBody),
        (status = 422, body = ErrorBody)))]
async fn update_campaign(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<CampaignUpdate>,
) -> ApiResult<Json<Created>> {
    require_active_campaign(&state.db, id).await?;
    let name = body.name.as_deref().map(check_name).transpose()?;
    let description = body
        .description
        .as_deref()
        .map(check_description)
        .transpose()?;
    sqlx::query(
        "UPDATE campaigns SET name = COALESCE($1, name),
            description = COALESCE($2, description) WHERE id = $3",
    )
    .bind(name)
    .bind(description)
    .bind(id)
    .execute(&state.db)
    .await?;
    state.campaigns_changed();
    Ok(Json(Created { id }))
}

/// Delete a campaign: it is archived (hidden from the list, restorable with `POST
/// /api/campaigns/{id}/restore`); with `?purge=true` an admin deletes it for good with its
/// files, jobs and results. Both are refused (409) while a job of the campaign is queued or
/// running: cancel it first.
#[utoipa::path(delete, path = "/api/campaigns/{id}", tag = "campaigns",
    params(("id" = i64, Path, description = "campaign id"), DeleteQuery),
    responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody),
        (status = 409, body = ErrorBody)))]
async fn delete_campaign(
    State(state): State<AppState>,
    caller: Caller,
    actor: Actor,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<DeleteQuery>,
) -> ApiResult<StatusCode> {
    let purge = q.purge.unwrap_or(false);
    if purge {
        archive::require_purge_right(&caller)?;
    }
    let name = require_campaign(&state.db, id).await?;
    let (active,): (i64,) = sqlx::query_as(
        "SELECT COUNT(*) FROM jobs WHERE campaign_id = $1 AND status IN ('queued', 'running')",
    )
    .bind(id)
    .fetch_one(&state.db)
    .await?;
    if active > 0 {
        return Err(ApiError::conflict(format!(
            "campaign {id} has {active} queued or running job(s); cancel them first"
        )));
    }
    if purge {
        let mut tx = state.db.begin().await?;
        // The jobs' links to their inputs first: those keys do not cascade (a set a job used
        // is not deleted on its own), and PostgreSQL checks them before the cascade from
        // the jobs has removed the links (SQLite only at the end of the statement).
        for links in ["job_inputs", "job_raw_inputs"] {
            sqlx::query(&format!(
                "DELETE FROM {links} WHERE job_id IN (SELECT id FROM jobs WHERE campaign_id = $1)"
            ))
            .bind(id)
            .execute(&mut *tx)
            .await?;
        }
        sqlx::query("DELETE FROM campaigns WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        archive::record(&mut tx, &actor.0, "purge", "campaign", id, id, &name).await?;
        tx.commit().await?;
    } else {
        archive::archive_campaign(&state.db, id, &name, &actor.0).await?;
    }
    state.campaigns_changed();
    Ok(StatusCode::NO_CONTENT)
}

/// One entry of a campaign's history.
#[derive(Debug, Serialize, ToSchema)]
pub struct HistoryItem {
    /// `measurement_set`, `job`, `archive`, `restore` or `purge`
    #[serde(rename = "type")]
    pub kind: String,
    /// When it was uploaded or submitted.
    pub at: String,
    /// Who uploaded or submitted it.
    pub by: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measurement_set: Option<MeasurementSetInfo>,
    /// The job with its parameters and, when done, its result.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job: Option<JobView>,
    /// An archive, restore or purge (of the campaign or one of its sets).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub event: Option<AuditEntry>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct History {
    pub campaign_id: i64,
    pub name: String,
    pub items: Vec<HistoryItem>,
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct HistoryQuery {
    /// Most entries returned (default 500, at most 100000).
    #[param(maximum = 100_000)]
    pub limit: Option<usize>,
}

/// Every measurement set and job of the campaign (each job with its result) and its archive,
/// restore and purge entries, newest first; of a purged campaign, those entries alone.
#[utoipa::path(get, path = "/api/campaigns/{id}/history", tag = "campaigns",
    params(("id" = i64, Path, description = "campaign id"), HistoryQuery),
    responses((status = 200, body = History), (status = 404, body = ErrorBody)))]
async fn campaign_history(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<HistoryQuery>,
) -> ApiResult<Json<History>> {
    jobs::check_limit(q.limit)?;
    let audit = archive::campaign_audit(&state.db, id).await?;
    // A purged campaign's history is its audit entries, which outlive it.
    let (name, live) = match require_campaign(&state.db, id).await {
        Ok(name) => (name, true),
        Err(not_found) => match audit
            .iter()
            .find(|e| e.action == "purge" && e.object == "campaign")
        {
            Some(purge) => (purge.detail.clone(), false),
            None => return Err(not_found),
        },
    };
    let mut items: Vec<HistoryItem> = Vec::new();
    if live {
        items.extend(
            measurements::list_sets(&state.db, id, true)
                .await?
                .into_iter()
                .map(|s| HistoryItem {
                    kind: "measurement_set".into(),
                    at: s.created_at.clone(),
                    by: s.uploaded_by.clone(),
                    measurement_set: Some(s),
                    job: None,
                    event: None,
                }),
        );
        items.extend(
            jobs::list_jobs(&state.db, Some(id), None, usize::MAX)
                .await?
                .into_iter()
                .map(|j| HistoryItem {
                    kind: "job".into(),
                    at: j.created_at.clone(),
                    by: j.created_by.clone(),
                    measurement_set: None,
                    job: Some(j),
                    event: None,
                }),
        );
    }
    items.extend(audit.into_iter().map(|e| HistoryItem {
        kind: e.action.clone(),
        at: e.at.clone(),
        by: e.actor.clone(),
        measurement_set: None,
        job: None,
        event: Some(e),
    }));
    // Newest first; at equal times a job before the upload it was run on ("job" sorts
    // before "measurement_set").
    items.sort_by(|a, b| {
        b.at.cmp(&a.at)
            .then_with(|| a.kind.cmp(&b.kind))
            .then_with(|| item_id(b).cmp(&item_id(a)))
    });
    items.truncate(q.limit.unwrap_or(500));
    Ok(Json(History {
        campaign_id: id,
        name,
        items,
    }))
}

fn item_id(i: &HistoryItem) -> i64 {
    i.job
        .as_ref()
        .map(|j| j.id)
        .or(i.measurement_set.as_ref().map(|s| s.id))
        .or(i.event.as_ref().map(|e| e.id))
        .unwrap_or(0)
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmModel {
    /// A model name from `/api/models`, or null to clear it.
    pub model: Option<String>,
}

/// Name the kinematic model of an arm (files never name it); jobs that name no model use it.
#[utoipa::path(put, path = "/api/campaigns/{id}/arms/{arm}", tag = "campaigns",
    params(("id" = i64, Path, description = "campaign id"),
        ("arm" = String, Path, description = "arm label")),
    request_body = ArmModel,
    responses((status = 200, body = ArmInfo), (status = 404, body = ErrorBody),
        (status = 422, body = ErrorBody)))]
async fn set_arm_model(
    State(state): State<AppState>,
    ApiPath((id, arm)): ApiPath<(i64, String)>,
    ApiJson(body): ApiJson<ArmModel>,
) -> ApiResult<Json<ArmInfo>> {
    require_active_campaign(&state.db, id).await?;
    let layout: Option<(String,)> =
        sqlx::query_as("SELECT layout FROM arms WHERE campaign_id = $1 AND label = $2")
            .bind(id)
            .bind(&arm)
            .fetch_optional(&state.db)
            .await?;
    let Some((layout,)) = layout else {
        return Err(ApiError::not_found(format!(
            "campaign {id} has no arm '{arm}'"
        )));
    };
    if let Some(name) = &body.model {
        let model: Box<dyn kinematics::Model> = match super::kinds::model(name) {
            Ok(m) => m,
            Err(e) => match super::robots::stored_robot(&state.db, name).await? {
                Some(desc) => Box::new(
                    kinematics::mdh::MdhModel::new(desc)
                        .map_err(|e| ApiError::internal(e.to_string()))?,
                ),
                None => {
                    return Err(ApiError::unprocessable(format!(
                        "{e}, or a robot stored with POST /api/robots"
                    )))
                }
            },
        };
        if let Some(problem) = super::kinds::layout_mismatch(&layout, model.as_ref()) {
            return Err(ApiError::unprocessable(problem));
        }
    }
    sqlx::query("UPDATE arms SET model = $1 WHERE campaign_id = $2 AND label = $3")
        .bind(&body.model)
        .bind(id)
        .bind(&arm)
        .execute(&state.db)
        .await?;
    state.campaigns_changed();
    let info: ArmInfo = sqlx::query_as(
        "SELECT a.label, a.layout, a.model,
            COUNT(m.id) AS rows,
            COALESCE(SUM(CASE WHEN m.role = 'identification' THEN 1 ELSE 0 END), 0)
                AS identification_rows,
            COALESCE(SUM(CASE WHEN m.role = 'reference' THEN 1 ELSE 0 END), 0)
                AS reference_rows,
            COUNT(DISTINCT m.pose) AS poses
         FROM arms a LEFT JOIN measurements m ON m.arm_id = a.id
         WHERE a.campaign_id = $1 AND a.label = $2 GROUP BY a.id, a.label, a.layout, a.model",
    )
    .bind(id)
    .bind(&arm)
    .fetch_one(&state.db)
    .await?;
    Ok(Json(info))
}
