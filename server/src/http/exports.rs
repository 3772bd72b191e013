//! `/api/jobs/{id}/export/{format}` and `/api/jobs/{id}/report`: the calibration a finished identify or diagnose job
//! made, in a file a controller, ROS or a quality record reads (`kinematics::export`), the
//! same text as `paracal export` on that job's calibration.

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use kinematics::export::{export, ExportFormat, FORMAT_NAMES};

use super::error::{ApiPath, ApiQuery, ApiResult, ErrorBody};
use super::{ApiError, AppState};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(export_job))
        .routes(routes!(job_report))
}

/// Export a job's calibration: `urdf`, `ur-kinematics` (Universal Robots' kinematics
/// YAML), `table-csv` (`table`) or `table-json`. The file names the job it came from; what
/// the format cannot express is written into it as comments and counted in the
/// `X-Paracal-Warnings` header.
#[utoipa::path(get, path = "/api/jobs/{id}/export/{format}", tag = "jobs",
    params(("id" = i64, Path, description = "job id"),
        ("format" = String, Path, description = "urdf, ur-kinematics, table-csv or table-json")),
    responses((status = 200, description = "the exported file", content_type = "text/plain"),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody),
        (status = 422, body = ErrorBody)))]
async fn export_job(
    State(state): State<AppState>,
    ApiPath((id, format)): ApiPath<(i64, String)>,
) -> ApiResult<impl IntoResponse> {
    let format = ExportFormat::from_name(&format).map_err(|_| {
        ApiError::not_found(format!(
            "no export format '{format}': {}",
            FORMAT_NAMES.join(", ")
        ))
    })?;
    let (job, campaign) = finished_job(
        &state,
        id,
        super::kinds::CALIBRATION_KINDS,
        &format!(
            "a calibration comes from an {} job",
            super::kinds::CALIBRATION_KINDS.join(" or ")
        ),
    )
    .await?;
    let params: serde_json::Value = serde_json::from_str(job.params.get())
        .map_err(|e| ApiError::internal(format!("job {id} parameters: {e}")))?;
    let result = job.result.as_ref().map(|r| r.get()).unwrap_or("null");
    let calib = super::kinds::calibration_of(&job.kind, &params, result)
        .map_err(|e| ApiError::internal(format!("job {id}: {e}")))?;
    let (kind, finished) = (&job.kind, job.finished_at.clone());
    let source = format!(
        "job {id} ({kind}) of campaign '{campaign}'{}",
        finished
            .map(|f| format!(", finished {f}"))
            .unwrap_or_default()
    );
    let out = export(&calib, format, &source)
        .map_err(|e| ApiError::unprocessable(format!("job {id}: {e}")))?;
    let file_name = format!("paracal-job-{id}-{}.{}", calib.model, format.extension()).replace(
        |c: char| !(c.is_ascii_alphanumeric() || "-_.".contains(c)),
        "_",
    );
    Ok((
        [
            (
                header::CONTENT_TYPE,
                format!("{}; charset=utf-8", format.content_type()),
            ),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{file_name}\""),
            ),
            (
                header::HeaderName::from_static("x-paracal-warnings"),
                out.warnings.len().to_string(),
            ),
        ],
        out.text,
    ))
}

#[derive(Debug, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ReportQuery {
    /// `html` (the default) or `pdf` (printed by headless Chromium on the server).
    pub format: Option<String>,
}

/// The report of a finished identify, diagnose or evaluate job: one self-contained HTML
/// page (no script, no network), or `?format=pdf` printed by headless Chromium. The same
/// page as `paracal report` on the job's JSON.
#[utoipa::path(get, path = "/api/jobs/{id}/report", tag = "jobs",
    params(("id" = i64, Path, description = "job id"), ReportQuery),
    responses((status = 200, description = "the report", content_type = "text/html"),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody),
        (status = 422, body = ErrorBody), (status = 503, body = ErrorBody)))]
async fn job_report(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<ReportQuery>,
) -> ApiResult<axum::response::Response> {
    let pdf = match q.format.as_deref() {
        None | Some("html") => false,
        Some("pdf") => true,
        Some(other) => {
            return Err(ApiError::unprocessable(format!(
                "format: '{other}'; html or pdf"
            )))
        }
    };
    let (job, campaign) = finished_job(
        &state,
        id,
        &["identify", "diagnose", "evaluate"],
        "a run report is made for identify, diagnose and evaluate jobs",
    )
    .await?;
    let mut v = serde_json::to_value(&job).map_err(ApiError::internal)?;
    if let Some(o) = v.as_object_mut() {
        o.insert("campaign".into(), serde_json::Value::String(campaign));
    }
    let mut run =
        crate::report::Run::from_json(&v, &format!("job {id}")).map_err(ApiError::internal)?;
    // O1..O5 of the poses: the latest observability job on the same campaign and arm.
    let arm = v["params"].get("arm").cloned();
    let obs: Vec<(i64, String, Option<String>)> = sqlx::query_as(
        "SELECT j.id, j.params, r.data FROM jobs j LEFT JOIN results r ON r.job_id = j.id
         WHERE j.campaign_id = $1 AND j.kind = 'observability' AND j.status = 'done'
         ORDER BY j.id DESC",
    )
    .bind(job.campaign_id)
    .fetch_all(&state.db)
    .await?;
    run.provenance.observability = obs.into_iter().find_map(|(oid, params, data)| {
        let params: serde_json::Value = serde_json::from_str(&params).ok()?;
        (params.get("arm").cloned() == arm).then_some(())?;
        Some((oid, serde_json::from_str(&data?).ok()?))
    });
    let page = crate::report::html(&run, &super::db::now());
    if !pdf {
        return Ok((
            [(header::CONTENT_TYPE, "text/html; charset=utf-8".to_string())],
            page,
        )
            .into_response());
    }
    let bytes = tokio::task::spawn_blocking(move || crate::report::pdf(&page))
        .await
        .map_err(ApiError::internal)?
        .map_err(|e| ApiError::new(axum::http::StatusCode::SERVICE_UNAVAILABLE, e))?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/pdf".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"paracal-job-{id}-report.pdf\""),
            ),
        ],
        bytes,
    )
        .into_response())
}

/// A finished job of one of `kinds` and its campaign's name: 404 when there is no such
/// job, 422 for another kind (`why` says which kinds it takes), 409 while unfinished.
async fn finished_job(
    state: &AppState,
    id: i64,
    kinds: &[&str],
    why: &str,
) -> ApiResult<(super::jobs::JobView, String)> {
    let job = super::jobs::require_job(&state.db, id).await?;
    if !kinds.contains(&job.kind.as_str()) {
        // No such thing exists for this job: 404, as for a job that does not exist.
        return Err(ApiError::not_found(format!(
            "job {id} is of kind {}; {why}",
            job.kind
        )));
    }
    if job.status != "done" || job.result.is_none() {
        return Err(ApiError::conflict(format!(
            "job {id} is {}; only a finished job has one",
            job.status
        )));
    }
    let (campaign,): (String,) = sqlx::query_as("SELECT name FROM campaigns WHERE id = $1")
        .bind(job.campaign_id)
        .fetch_one(&state.db)
        .await?;
    Ok((job, campaign))
}
