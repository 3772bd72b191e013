//! `/api/campaigns/{id}/raw_files` and `/api/raw_files/{id}`: the raw CMM files of a campaign
//! (issue 9), input of the preprocessing jobs `sphere_fit`, `register`, `reduce` and `drift`
//! (`kinds_measure.rs`).
//!
//! A file is read whole and checked with the `kinematics::measure` reader of its kind (the
//! same reader as `paracal measure`) before anything is written: a file with a problem is a
//! 422 with every problem (line, column, message) and nothing is stored. The text is kept
//! verbatim, so a job reads exactly what the command line would read in that file.

use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use kinematics::measure::{parse_bursts, parse_drift, parse_led_paths, parse_marks, NominalFrame};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::Actor;
use super::db::{self, Db, Violation};
use super::error::{ApiPath, ApiQuery, ApiResult, ErrorBody, ErrorDetail};
use super::store::require_campaign;
use super::uploads::read_upload;
use super::{ApiError, AppState};

pub fn router(max_body_bytes: usize) -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(upload_raw_file, list_raw_files))
        .routes(routes!(get_raw_file, delete_raw_file))
        // Multipart reads its limit from here; plain bodies are read with the same limit.
        .layer(axum::extract::DefaultBodyLimit::max(max_body_bytes))
}

/// What a raw file holds (`docs/measurement.md` has the columns of each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum RawKind {
    /// LED paths of the adapter: `led, [t_s], x_mm, y_mm, z_mm` (sphere_fit).
    Leds,
    /// Probed reference marks, camera frame: `mark, x_mm, y_mm, z_mm` (register).
    Marks,
    /// 50 Hz bursts: the campaign columns plus `sample` (reduce).
    Raw,
    /// The fixed reference LED over time: `t_s, x_mm, y_mm, z_mm` (drift).
    Reference,
    /// Nominal frame JSON: `{"marks": [{"mark", "position_mm"}]}` (register).
    Frame,
}

pub const RAW_KINDS: &[RawKind] = &[
    RawKind::Leds,
    RawKind::Marks,
    RawKind::Raw,
    RawKind::Reference,
    RawKind::Frame,
];

impl RawKind {
    pub fn as_str(self) -> &'static str {
        match self {
            RawKind::Leds => "leds",
            RawKind::Marks => "marks",
            RawKind::Raw => "raw",
            RawKind::Reference => "reference",
            RawKind::Frame => "frame",
        }
    }

    pub fn parse(name: &str) -> Option<RawKind> {
        RAW_KINDS.iter().copied().find(|k| k.as_str() == name)
    }

    fn what(self) -> &'static str {
        match self {
            RawKind::Leds => "LED path file",
            RawKind::Marks => "marks file",
            RawKind::Raw => "raw burst file",
            RawKind::Reference => "reference LED file",
            RawKind::Frame => "nominal frame",
        }
    }
}

/// Checks a raw file with the reader of its kind; the number of records it holds (points,
/// marks, samples, readings or nominal marks), or every problem with its line and column.
pub fn check(kind: RawKind, text: &str) -> Result<usize, Vec<ErrorDetail>> {
    let csv = |errors: Vec<kinematics::campaign::CsvError>| -> Vec<ErrorDetail> {
        errors.iter().map(ErrorDetail::from).collect()
    };
    match kind {
        RawKind::Leds => parse_led_paths(text)
            .map(|p| p.iter().map(|l| l.points_mm.len()).sum())
            .map_err(csv),
        RawKind::Marks => parse_marks(text).map(|m| m.len()).map_err(csv),
        RawKind::Raw => parse_bursts(text).map(|b| b.samples.len()).map_err(csv),
        RawKind::Reference => parse_drift(text).map(|s| s.len()).map_err(csv),
        RawKind::Frame => parse_frame(text)
            .map(|f| f.marks.len())
            .map_err(|e| vec![e]),
    }
}

/// The nominal frame JSON; an error carries the line and the character column.
pub fn parse_frame(text: &str) -> Result<NominalFrame, ErrorDetail> {
    serde_json::from_str(text.trim_start_matches('\u{feff}')).map_err(|e| ErrorDetail {
        line: Some(e.line()),
        column: Some(e.column().to_string()),
        message: format!("not a nominal frame: {e}"),
    })
}

/// A stored raw file, without its text.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RawFileInfo {
    pub id: i64,
    pub campaign_id: i64,
    pub kind: RawKind,
    pub filename: Option<String>,
    /// Points (leds), marks, samples (raw), readings (reference) or nominal marks (frame).
    pub records: i64,
    pub size_bytes: i64,
    pub uploaded_by: String,
    pub created_at: String,
}

/// A raw file with its text, as uploaded.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RawFile {
    #[serde(flatten)]
    pub info: RawFileInfo,
    pub text: String,
}

type InfoRow = (i64, i64, String, Option<String>, i64, i64, String, String);

const INFO_COLUMNS: &str =
    "id, campaign_id, kind, filename, records, size_bytes, uploaded_by, created_at";

fn info(r: InfoRow) -> ApiResult<RawFileInfo> {
    Ok(RawFileInfo {
        id: r.0,
        campaign_id: r.1,
        kind: RawKind::parse(&r.2).ok_or_else(|| {
            ApiError::internal(format!("raw file {}: stored kind {:?}", r.0, r.2))
        })?,
        filename: r.3,
        records: r.4,
        size_bytes: r.5,
        uploaded_by: r.6,
        created_at: r.7,
    })
}

/// (id, kind) of the campaign's raw files, for checking job parameters.
pub async fn kinds_of(db: &Db, campaign_id: i64) -> Result<Vec<(i64, String)>, sqlx::Error> {
    sqlx::query_as("SELECT id, kind FROM raw_files WHERE campaign_id = $1 ORDER BY id")
        .bind(campaign_id)
        .fetch_all(db)
        .await
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct RawUploadQuery {
    /// leds, marks, raw, reference or frame.
    pub kind: Option<String>,
    /// File name to record (multipart uploads bring their own).
    pub filename: Option<String>,
}

/// Upload a raw measurement file to a campaign: `?kind=leds|marks|raw|reference|frame`,
/// body `text/csv` (a frame also as `application/json`) or a multipart form with a field
/// `file`. The whole file is checked with the reader of its kind first; a file with any
/// problem is a 422 with every problem (line, column) and nothing is stored.
#[utoipa::path(post, path = "/api/campaigns/{id}/raw_files", tag = "measurements",
    params(("id" = i64, Path, description = "campaign id"), RawUploadQuery),
    request_body(content = String, content_type = "text/csv",
        description = "the file (or multipart/form-data with a field 'file')"),
    responses(
        (status = 201, description = "stored", body = RawFileInfo),
        (status = 400, description = "empty body, not UTF-8", body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 413, description = "too large", body = ErrorBody),
        (status = 415, description = "not text/csv, JSON or multipart", body = ErrorBody),
        (status = 422, description = "unknown kind, or every problem of the file", body = ErrorBody)))]
async fn upload_raw_file(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<RawUploadQuery>,
    actor: Actor,
    mut req: Request,
) -> ApiResult<(StatusCode, Json<RawFileInfo>)> {
    let names: Vec<&str> = RAW_KINDS.iter().map(|k| k.as_str()).collect();
    let kind = match q.kind.as_deref() {
        None => {
            return Err(ApiError::unprocessable(format!(
                "kind: missing; add ?kind= one of {}",
                names.join(", ")
            )))
        }
        Some(k) => RawKind::parse(k).ok_or_else(|| {
            ApiError::unprocessable(format!("kind: '{k}' is not one of {}", names.join(", ")))
        })?,
    };
    super::store::require_active_campaign(&state.db, id).await?;
    // A nominal frame is JSON: accept it as such (the upload reader takes text types).
    let is_json = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.trim()
                .to_ascii_lowercase()
                .starts_with("application/json")
        });
    if is_json && kind == RawKind::Frame {
        req.headers_mut()
            .insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain"));
    }
    let upload = read_upload(req, state.config.max_body_bytes, q.filename).await?;
    let text = upload.text;
    let (text, checked) = tokio::task::spawn_blocking(move || {
        let r = check(kind, &text);
        (text, r)
    })
    .await?;
    let records = checked.map_err(|details| {
        let n = details.len();
        ApiError::unprocessable(format!(
            "the {}: {n} problem{} found, nothing was stored",
            kind.what(),
            if n == 1 { "" } else { "s" }
        ))
        .with_details(details)
    })?;
    let records = i64::try_from(records).unwrap_or(i64::MAX);
    let size = i64::try_from(upload.size_bytes).unwrap_or(i64::MAX);
    let now = db::now();
    let (id_col, id_val) = db::new_id(db::engine(&state.db), "raw_files");
    let (file_id,): (i64,) = sqlx::query_as(&format!(
        "INSERT INTO raw_files
            ({id_col}campaign_id, kind, filename, records, size_bytes, uploaded_by, created_at, raw)
         VALUES ({id_val}$1, $2, $3, $4, $5, $6, $7, $8) RETURNING id"
    ))
    .bind(id)
    .bind(kind.as_str())
    .bind(&upload.filename)
    .bind(records)
    .bind(size)
    .bind(&actor.0)
    .bind(&now)
    .bind(&text)
    .fetch_one(&state.db)
    .await
    .map_err(ApiError::on_violation(Violation::ForeignKey, || {
        ApiError::not_found(format!("no campaign {id}"))
    }))?;
    tracing::info!(campaign = id, raw_file = file_id, kind = kind.as_str(), records, by = %actor.0,
        "raw file stored");
    Ok((
        StatusCode::CREATED,
        Json(RawFileInfo {
            id: file_id,
            campaign_id: id,
            kind,
            filename: upload.filename,
            records,
            size_bytes: size,
            uploaded_by: actor.0,
            created_at: now,
        }),
    ))
}

/// The raw files of a campaign, oldest first, without their text.
#[utoipa::path(get, path = "/api/campaigns/{id}/raw_files", tag = "measurements",
    params(("id" = i64, Path, description = "campaign id")),
    responses((status = 200, body = Vec<RawFileInfo>), (status = 404, body = ErrorBody)))]
async fn list_raw_files(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<Vec<RawFileInfo>>> {
    require_campaign(&state.db, id).await?;
    let rows: Vec<InfoRow> = sqlx::query_as(&format!(
        "SELECT {INFO_COLUMNS} FROM raw_files WHERE campaign_id = $1 ORDER BY id"
    ))
    .bind(id)
    .fetch_all(&state.db)
    .await?;
    Ok(Json(rows.into_iter().map(info).collect::<ApiResult<_>>()?))
}

/// One raw file with its text, byte for byte as uploaded.
#[utoipa::path(get, path = "/api/raw_files/{id}", tag = "measurements",
    params(("id" = i64, Path, description = "raw file id")),
    responses((status = 200, body = RawFile), (status = 404, body = ErrorBody)))]
async fn get_raw_file(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<RawFile>> {
    #[derive(sqlx::FromRow)]
    struct Row {
        id: i64,
        campaign_id: i64,
        kind: String,
        filename: Option<String>,
        records: i64,
        size_bytes: i64,
        uploaded_by: String,
        created_at: String,
        raw: String,
    }
    let row: Option<Row> = sqlx::query_as(&format!(
        "SELECT {INFO_COLUMNS}, raw FROM raw_files WHERE id = $1"
    ))
    .bind(id)
    .fetch_optional(&state.db)
    .await?;
    let Some(r) = row else {
        return Err(ApiError::not_found(format!("no raw file {id}")));
    };
    Ok(Json(RawFile {
        info: info((
            r.id,
            r.campaign_id,
            r.kind,
            r.filename,
            r.records,
            r.size_bytes,
            r.uploaded_by,
            r.created_at,
        ))?,
        text: r.raw,
    }))
}

/// Delete a raw file that no job has read, for good: an admin's purge, like `?purge=true` on
/// a measurement set (a used one is part of a result's history: 409; purge the campaign to
/// remove everything).
#[utoipa::path(delete, path = "/api/raw_files/{id}", tag = "measurements",
    params(("id" = i64, Path, description = "raw file id")),
    responses((status = 204), (status = 401, body = ErrorBody), (status = 403, body = ErrorBody),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
async fn delete_raw_file(
    State(state): State<AppState>,
    caller: super::auth::Caller,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<impl IntoResponse> {
    caller.require(
        crate::users::Role::Admin,
        "deleting a raw file (it is deleted for good)",
    )?;
    let r = sqlx::query("DELETE FROM raw_files WHERE id = $1")
        .bind(id)
        .execute(&state.db)
        .await;
    match r {
        Ok(done) if done.rows_affected() == 1 => Ok(StatusCode::NO_CONTENT),
        Ok(_) => Err(ApiError::not_found(format!("no raw file {id}"))),
        Err(e) if db::violates(&e, Violation::ForeignKey) => {
            let jobs: Vec<(i64,)> = sqlx::query_as(
                "SELECT job_id FROM job_raw_inputs WHERE raw_file_id = $1 ORDER BY job_id",
            )
            .bind(id)
            .fetch_all(&state.db)
            .await?;
            let list: Vec<String> = jobs.iter().map(|(j,)| j.to_string()).collect();
            Err(ApiError::conflict(format!(
                "raw file {id} was read by job(s) {}; their results keep it",
                list.join(", ")
            )))
        }
        Err(e) => Err(e.into()),
    }
}
