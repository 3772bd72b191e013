//! Uploading measurement files and reading them back.
//!
//! A file is read whole and validated by `kinematics::campaign::parse_campaign` (the same
//! reader as the command line) before anything is written; then the file (verbatim) and its
//! rows are stored in one transaction. A file with any problem is answered with every
//! problem (line, column, message) and nothing is stored: an identification run on half a
//! file would silently give wrong parameters.

use std::collections::{HashMap, HashSet};

use axum::body::Body;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use kinematics::campaign::{parse_campaign, Campaign, JointLayout, Measurement, Role};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use sqlx::AnyConnection;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::Actor;
use super::db::{self, Db, Violation};
use super::error::{ApiPath, ApiQuery, ApiResult, ErrorBody, ErrorDetail};
use super::selfcal_tables::{selfcal_preview, selfcal_rows, store_selfcal, validate_selfcal};
use super::store::json_text;
use super::store::{is_selfcal_table, layout_name, parse_layout, SELFCAL_LAYOUT};
use super::uploads::{read_uploads, ArmCounts, Preview, Uploaded};
use super::{ApiError, AppState};

/// Rows shown by a validation preview.
const PREVIEW_ROWS: usize = 20;

pub fn router(max_body_bytes: usize) -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(upload_measurements))
        .routes(routes!(validate_file))
        .routes(routes!(get_measurement_set, delete_measurement_set))
        .routes(routes!(get_measurement_set_raw))
        // Multipart reads its limit from here; plain bodies are read with the same limit.
        .layer(DefaultBodyLimit::max(max_body_bytes))
}

/// A stored measurement file, without its raw text.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct MeasurementSetInfo {
    pub id: i64,
    pub campaign_id: i64,
    pub filename: Option<String>,
    pub layout: String,
    pub rows: i64,
    pub arms: Vec<String>,
    pub columns: Vec<String>,
    pub extra_columns: Vec<String>,
    pub size_bytes: i64,
    pub uploaded_by: String,
    pub created_at: String,
    /// Set when the set is archived (new jobs do not read it; restorable).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub archived: Option<super::store::ArchiveMark>,
}

type SetRow = (
    i64,
    i64,
    Option<String>,
    String,
    i64,
    String,
    String,
    String,
    i64,
    String,
    String,
    Option<String>,
    Option<String>,
);

/// The columns of [`SetRow`] from `measurement_sets s LEFT JOIN archived_sets a`.
const SET_COLUMNS: &str = "s.id, s.campaign_id, s.filename, s.layout, s.row_count, s.arms, \
                           s.columns, s.extra_columns, s.size_bytes, s.uploaded_by, \
                           s.created_at, a.archived_at, a.archived_by";
const SET_FROM: &str = "measurement_sets s LEFT JOIN archived_sets a ON a.set_id = s.id";

fn json_list(text: &str) -> Vec<String> {
    serde_json::from_str(text).unwrap_or_default()
}

fn set_info(r: SetRow) -> MeasurementSetInfo {
    MeasurementSetInfo {
        id: r.0,
        campaign_id: r.1,
        filename: r.2,
        layout: r.3,
        rows: r.4,
        arms: json_list(&r.5),
        columns: json_list(&r.6),
        extra_columns: json_list(&r.7),
        size_bytes: r.8,
        uploaded_by: r.9,
        created_at: r.10,
        archived: match (r.11, r.12) {
            (Some(archived_at), Some(archived_by)) => Some(super::store::ArchiveMark {
                archived_at,
                archived_by,
            }),
            _ => None,
        },
    }
}

/// The measurement sets of a campaign; the archived ones only `with_archived`.
pub async fn list_sets(
    db: &Db,
    campaign_id: i64,
    with_archived: bool,
) -> Result<Vec<MeasurementSetInfo>, sqlx::Error> {
    let rows: Vec<SetRow> = sqlx::query_as(&format!(
        "SELECT {SET_COLUMNS} FROM {SET_FROM} WHERE s.campaign_id = $1{} ORDER BY s.id",
        if with_archived {
            ""
        } else {
            " AND a.set_id IS NULL"
        }
    ))
    .bind(campaign_id)
    .fetch_all(db)
    .await?;
    Ok(rows.into_iter().map(set_info).collect())
}

async fn find_set(db: &Db, id: i64) -> ApiResult<MeasurementSetInfo> {
    let row: Option<SetRow> = sqlx::query_as(&format!(
        "SELECT {SET_COLUMNS} FROM {SET_FROM} WHERE s.id = $1"
    ))
    .bind(id)
    .fetch_optional(db)
    .await?;
    row.map(set_info)
        .ok_or_else(|| ApiError::not_found(format!("no measurement set {id}")))
}

/// Parses and checks a whole file off the async runtime (a 200,000-row file takes a while).
pub async fn validate(text: String, max_rows: usize) -> ApiResult<(String, Campaign)> {
    tokio::task::spawn_blocking(move || {
        let parsed = parse_campaign(&text);
        (text, parsed)
    })
    .await
    .map_err(ApiError::from)
    .and_then(|(text, parsed)| match parsed {
        Ok(c) if c.rows.len() > max_rows => Err(ApiError::too_large(format!(
            "the file has {} rows; the server takes at most {max_rows} in one file",
            c.rows.len()
        ))),
        Ok(c) => Ok((text, c)),
        Err(errors) => Err(ApiError::csv(
            StatusCode::UNPROCESSABLE_ENTITY,
            "the file",
            &errors,
        )),
    })
}

fn arm_counts(c: &Campaign) -> Vec<ArmCounts> {
    c.arms()
        .into_iter()
        .map(|label| {
            let rows: Vec<&Measurement> = c.rows.iter().filter(|r| r.arm == label).collect();
            let poses: HashSet<&str> = rows.iter().map(|r| r.pose.as_str()).collect();
            ArmCounts {
                rows: rows.len(),
                identification_rows: rows
                    .iter()
                    .filter(|r| r.role == Role::Identification)
                    .count(),
                reference_rows: rows.iter().filter(|r| r.role == Role::Reference).count(),
                poses: poses.len(),
                label,
            }
        })
        .collect()
}

/// One row as JSON with the spec's column names (absent optional values left out).
pub fn row_json(layout: &JointLayout, extra_columns: &[String], m: &Measurement) -> Value {
    let mut o = Map::new();
    o.insert("line".into(), m.line.into());
    o.insert("arm".into(), m.arm.clone().into());
    o.insert("pose".into(), m.pose.clone().into());
    o.insert("cycle".into(), m.cycle.into());
    o.insert("role".into(), m.role.as_str().into());
    let (joints, dirs): (Vec<String>, Vec<String>) = match layout {
        JointLayout::Paragrip => (
            vec!["phi0_deg".into(), "phi1_deg".into(), "phi4_deg".into()],
            vec!["dir_phi0".into(), "dir_phi1".into(), "dir_phi4".into()],
        ),
        JointLayout::Serial { joints } => (
            (1..=*joints).map(|k| format!("q{k}_deg")).collect(),
            (1..=*joints).map(|k| format!("dir_q{k}")).collect(),
        ),
    };
    for (name, v) in joints.iter().zip(&m.joints_deg) {
        o.insert(name.clone(), (*v).into());
    }
    for (name, v) in ["x_mm", "y_mm", "z_mm"].iter().zip(m.position_mm) {
        o.insert((*name).into(), v.into());
    }
    if let Some(r) = m.orientation_deg {
        for (name, v) in ["rx_deg", "ry_deg", "rz_deg"].iter().zip(r) {
            o.insert((*name).into(), v.into());
        }
    }
    for (name, v) in [
        ("t_s", m.t_s),
        ("payload_kg", m.payload_kg),
        ("temp_c", m.temp_c),
    ] {
        if let Some(v) = v {
            o.insert(name.into(), v.into());
        }
    }
    for (name, d) in dirs.iter().zip(&m.dir) {
        if let Some(d) = d {
            o.insert(name.clone(), (*d).into());
        }
    }
    if !m.setup.is_empty() {
        o.insert("setup".into(), m.setup.clone().into());
    }
    for (name, v) in ["sx_mm", "sy_mm", "sz_mm"].iter().zip(m.std_mm) {
        if let Some(v) = v {
            o.insert((*name).into(), v.into());
        }
    }
    if !extra_columns.is_empty() {
        let extra: Map<String, Value> = extra_columns
            .iter()
            .zip(&m.extra)
            .map(|(k, v)| (k.clone(), Value::String(v.clone())))
            .collect();
        o.insert("extra".into(), Value::Object(extra));
    }
    Value::Object(o)
}

fn preview(c: &Campaign, size_bytes: usize) -> Preview {
    Preview {
        rows: c.rows.len(),
        arms: c.arms(),
        arm_counts: arm_counts(c),
        layout: layout_name(&c.layout),
        columns: c.columns.clone(),
        extra_columns: c.extra_columns.clone(),
        preview: c
            .rows
            .iter()
            .take(PREVIEW_ROWS)
            .map(|m| row_json(&c.layout, &c.extra_columns, m))
            .collect(),
        size_bytes,
        stored: false,
    }
}

// ---------------------------------------------------------------------------------------
// Storing
// ---------------------------------------------------------------------------------------

/// The checks against what the campaign already holds: one joint layout per campaign (its
/// files are merged for the jobs) and no (arm, pose, cycle) twice across its files.
async fn check_against_campaign(
    conn: &mut AnyConnection,
    campaign_id: i64,
    c: &Campaign,
) -> ApiResult<()> {
    let layouts: Vec<(String, String)> =
        sqlx::query_as("SELECT label, layout FROM arms WHERE campaign_id = $1")
            .bind(campaign_id)
            .fetch_all(&mut *conn)
            .await?;
    let layout = layout_name(&c.layout);
    if let Some((label, other)) = layouts.iter().find(|(_, l)| *l != layout) {
        return Err(ApiError::conflict(format!(
            "the campaign's files have the {other} joint columns (arm {label}); this file has \
             {layout}: put it in its own campaign"
        )));
    }
    if layouts.is_empty() {
        return Ok(());
    }
    let existing: Vec<(String, String, i64, i64, i64, i64)> = sqlx::query_as(
        "SELECT a.label, m.pose, m.cycle, m.set_id, m.line,
            CASE WHEN m.set_id IN (SELECT set_id FROM archived_sets) THEN 1 ELSE 0 END
         FROM measurements m JOIN arms a ON a.id = m.arm_id WHERE a.campaign_id = $1",
    )
    .bind(campaign_id)
    .fetch_all(&mut *conn)
    .await?;
    let mut seen: HashMap<(&str, &str, i64), (i64, i64, bool)> = HashMap::new();
    for (arm, pose, cycle, set, line, archived) in &existing {
        seen.insert((arm, pose, *cycle), (*set, *line, *archived != 0));
    }
    let clashes: Vec<ErrorDetail> = c
        .rows
        .iter()
        .filter_map(|m| {
            seen.get(&(m.arm.as_str(), m.pose.as_str(), i64::from(m.cycle)))
                .map(|(set, line, archived)| ErrorDetail {
                    line: Some(m.line),
                    column: Some("pose".into()),
                    message: format!(
                        "arm {:?}, pose {:?}, cycle {} is already in measurement set {set} \
                         (line {line}){}",
                        m.arm,
                        m.pose,
                        m.cycle,
                        if *archived {
                            "; that set is archived, and its rows still hold their poses \
                             until it is purged: number the new cycles on, or purge it"
                        } else {
                            ""
                        }
                    ),
                })
        })
        .take(1000)
        .collect();
    if !clashes.is_empty() {
        return Err(ApiError::conflict(format!(
            "{} row(s) repeat an (arm, pose, cycle) the campaign already has; nothing was \
             stored",
            clashes.len()
        ))
        .with_details(clashes));
    }
    Ok(())
}

/// Stores a validated file and its rows in one transaction.
pub async fn store(
    db: &Db,
    campaign_id: i64,
    filename: Option<&str>,
    text: &str,
    c: &Campaign,
    by: &str,
) -> ApiResult<Uploaded> {
    let mut tx = db.begin().await?;
    let arms = c.arms();
    let layout = layout_name(&c.layout);
    let now = db::now();
    // The write comes first: SQLite then holds the write lock for the whole transaction, and
    // the reads below cannot be overtaken by another upload (a deferred transaction that reads
    // first fails with SQLITE_BUSY when another writer commits in between).
    let (id_col, id_val) = db::new_id(db::engine(db), "measurement_sets");
    let inserted: Result<(i64,), sqlx::Error> = sqlx::query_as(&format!(
        "INSERT INTO measurement_sets ({id_col}campaign_id, filename, layout, columns,
            extra_columns, arms, row_count, size_bytes, uploaded_by, created_at, raw)
         VALUES ({id_val}$1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) RETURNING id"
    ))
    .bind(campaign_id)
    .bind(filename)
    .bind(&layout)
    .bind(json_text(&c.columns)?)
    .bind(json_text(&c.extra_columns)?)
    .bind(json_text(&arms)?)
    .bind(c.rows.len() as i64)
    .bind(text.len() as i64)
    .bind(by)
    .bind(&now)
    .bind(text)
    .fetch_one(&mut *tx)
    .await;
    let (set_id,) = inserted.map_err(ApiError::on_violation(Violation::ForeignKey, || {
        ApiError::not_found(format!("no campaign {campaign_id}"))
    }))?;
    check_against_campaign(&mut tx, campaign_id, c).await?;
    for label in &arms {
        sqlx::query(
            "INSERT INTO arms (campaign_id, label, layout, created_at) VALUES ($1, $2, $3, $4)
             ON CONFLICT (campaign_id, label) DO NOTHING",
        )
        .bind(campaign_id)
        .bind(label)
        .bind(&layout)
        .bind(&now)
        .execute(&mut *tx)
        .await?;
    }
    let ids: Vec<(i64, String)> =
        sqlx::query_as("SELECT id, label FROM arms WHERE campaign_id = $1")
            .bind(campaign_id)
            .fetch_all(&mut *tx)
            .await?;
    let arm_ids: HashMap<String, i64> = ids.into_iter().map(|(id, l)| (l, id)).collect();
    super::measurement_rows::insert(&mut tx, c, set_id, &arm_ids)
        .await
        .map_err(ApiError::on_violation(Violation::Unique, || {
            ApiError::conflict(
                "another upload stored some of these (arm, pose, cycle) rows at the same time; \
                 nothing was stored",
            )
        }))?;
    let t = std::time::Instant::now();
    tx.commit().await?;
    tracing::debug!(commit_ms = t.elapsed().as_millis(), "upload committed");
    Ok(Uploaded {
        measurement_set: set_id,
        campaign_id,
        rows: c.rows.len(),
        arms,
        layout,
        columns: c.columns.clone(),
        extra_columns: c.extra_columns.clone(),
    })
}

// ---------------------------------------------------------------------------------------
// Handlers
// ---------------------------------------------------------------------------------------

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UploadQuery {
    /// Validate and preview only: nothing is stored.
    #[serde(default)]
    pub dry_run: bool,
    /// File name to record (multipart uploads bring their own).
    pub filename: Option<String>,
    /// The file's layout: `campaign` (the default, DATA.md), `jacobi` (the Jacobi
    /// `grid.csv`) or `landgraf` (a Landgraf measurement file), converted as
    /// `paracal import` converts it.
    pub format: Option<String>,
    /// The robot of a jacobi (ur5, wam) or landgraf (ur10, ur5) file; default ur5 / ur10.
    pub robot: Option<String>,
    /// jacobi: target-minus-measured (the default) or measured-minus-target.
    pub dif: Option<String>,
}

impl UploadQuery {
    fn format_choice(&self) -> super::upload_formats::FormatChoice<'_> {
        super::upload_formats::FormatChoice {
            format: self.format.as_deref(),
            robot: self.robot.as_deref(),
            dif: self.dif.as_deref(),
        }
    }
}

/// Upload a measurement file (DATA.md) to a campaign: `text/csv` body, or a multipart form
/// with a field `file`. The whole file is validated first and stored in one transaction, or
/// rejected with every problem. `?dry_run=true` gives the preview without storing. With
/// `?format=landgraf` a form may hold several files: one campaign of several instrument
/// setups, each file its own `setup` (labelled by its file name).
#[utoipa::path(post, path = "/api/campaigns/{id}/measurements", tag = "measurements",
    params(("id" = i64, Path, description = "campaign id"), UploadQuery),
    request_body(content = String, content_type = "text/csv",
        description = "the campaign CSV (or multipart/form-data with a field 'file'; with \
                       format=landgraf several 'file' fields, one instrument setup each)"),
    responses(
        (status = 201, description = "stored", body = Uploaded),
        (status = 200, description = "dry run: what would be stored", body = Preview),
        (status = 400, description = "empty body, not UTF-8", body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 409, description = "rows the campaign already has", body = ErrorBody),
        (status = 413, description = "too large or too many rows", body = ErrorBody),
        (status = 415, description = "not text/csv or multipart", body = ErrorBody),
        (status = 422, description = "every problem of the file", body = ErrorBody)))]
async fn upload_measurements(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<UploadQuery>,
    actor: Actor,
    req: Request,
) -> ApiResult<Response> {
    super::store::require_active_campaign(&state.db, id).await?;
    let t = std::time::Instant::now();
    let choice = q.format_choice();
    let uploads = read_uploads(req, state.config.max_body_bytes, q.filename.clone()).await?;
    let upload = super::upload_formats::to_campaign(uploads, choice).await?;
    let size = upload.size_bytes;
    let read_ms = t.elapsed().as_millis();
    if is_selfcal_table(&upload.text) {
        let (text, rows) = validate_selfcal(upload.text, state.config.max_rows).await?;
        if q.dry_run {
            return Ok(Json(selfcal_preview(&text, &rows, size)).into_response());
        }
        let stored = store_selfcal(
            &state.db,
            id,
            upload.filename.as_deref(),
            &text,
            &rows,
            &actor.0,
        )
        .await?;
        state.campaigns_changed();
        return Ok((StatusCode::CREATED, Json(stored)).into_response());
    }
    let (text, campaign) = validate(upload.text, state.config.max_rows).await?;
    let validate_ms = t.elapsed().as_millis() - read_ms;
    if q.dry_run {
        let mut conn = state.db.acquire().await?;
        check_against_campaign(&mut conn, id, &campaign).await?;
        return Ok(Json(preview(&campaign, size)).into_response());
    }
    let stored = store(
        &state.db,
        id,
        upload.filename.as_deref(),
        &text,
        &campaign,
        &actor.0,
    )
    .await?;
    state.campaigns_changed();
    tracing::info!(
        campaign = id,
        set = stored.measurement_set,
        rows = stored.rows,
        by = %actor.0,
        read_ms,
        validate_ms,
        store_ms = t.elapsed().as_millis() - read_ms - validate_ms,
        "measurement set stored"
    );
    Ok((StatusCode::CREATED, Json(stored)).into_response())
}

/// Validate a measurement file without a campaign: the preview (first rows, arms, row
/// count) or every problem, nothing stored. Same body as an upload.
#[utoipa::path(post, path = "/api/validate", tag = "measurements",
    request_body(content = String, content_type = "text/csv"),
    responses((status = 200, body = Preview), (status = 400, body = ErrorBody),
        (status = 413, body = ErrorBody), (status = 415, body = ErrorBody),
        (status = 422, body = ErrorBody)))]
async fn validate_file(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<UploadQuery>,
    req: Request,
) -> ApiResult<Json<Preview>> {
    let choice = q.format_choice();
    let uploads = read_uploads(req, state.config.max_body_bytes, q.filename.clone()).await?;
    let upload = super::upload_formats::to_campaign(uploads, choice).await?;
    let size = upload.size_bytes;
    if is_selfcal_table(&upload.text) {
        let (text, rows) = validate_selfcal(upload.text, state.config.max_rows).await?;
        return Ok(Json(selfcal_preview(&text, &rows, size)));
    }
    let (_, campaign) = validate(upload.text, state.config.max_rows).await?;
    Ok(Json(preview(&campaign, size)))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct RowsQuery {
    /// First row (0-based, in file order).
    pub offset: Option<i64>,
    /// Rows returned (default 1000, at most 200000).
    pub limit: Option<i64>,
}

/// A measurement set and its rows.
#[derive(Debug, Serialize, ToSchema)]
pub struct MeasurementSetRows {
    #[serde(flatten)]
    pub set: MeasurementSetInfo,
    pub offset: i64,
    #[schema(value_type = Vec<Object>)]
    pub measurements: Vec<Value>,
}

type MeasurementRow = (
    i64,
    String,
    String,
    i64,
    String,
    Option<f64>,
    Option<f64>,
    Option<f64>,
    Option<String>,
    f64,
    f64,
    f64,
    Option<f64>,
    Option<f64>,
    Option<f64>,
    Option<f64>,
);
type MeasurementRowRest = (
    Option<f64>,
    Option<i64>,
    Option<i64>,
    Option<i64>,
    Option<String>,
    Option<f64>,
    Option<String>,
    Option<String>,
    Option<f64>,
    Option<f64>,
    Option<f64>,
);

/// One measurement set with its rows (paged), as stored.
#[utoipa::path(get, path = "/api/measurement_sets/{id}", tag = "measurements",
    params(("id" = i64, Path, description = "measurement set id"), RowsQuery),
    responses((status = 200, body = MeasurementSetRows), (status = 404, body = ErrorBody)))]
async fn get_measurement_set(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<RowsQuery>,
) -> ApiResult<Json<MeasurementSetRows>> {
    let set = find_set(&state.db, id).await?;
    let offset = q.offset.unwrap_or(0).max(0);
    let limit = q.limit.unwrap_or(1000).clamp(0, 200_000);
    if set.layout == SELFCAL_LAYOUT {
        let measurements = selfcal_rows(&state.db, id, offset, limit).await?;
        return Ok(Json(MeasurementSetRows {
            set,
            offset,
            measurements,
        }));
    }
    let layout = parse_layout(&set.layout)
        .ok_or_else(|| ApiError::internal(format!("set {id}: bad layout '{}'", set.layout)))?;
    // Two tuples: sqlx decodes tuples of at most 16 columns.
    let head: Vec<MeasurementRow> = sqlx::query_as(
        "SELECT m.line, a.label, m.pose, m.cycle, m.role, m.phi0_deg, m.phi1_deg, m.phi4_deg,
            m.q_deg, m.x_mm, m.y_mm, m.z_mm, m.rx_deg, m.ry_deg, m.rz_deg, m.t_s
         FROM measurements m JOIN arms a ON a.id = m.arm_id
         WHERE m.set_id = $1 ORDER BY m.line LIMIT $2 OFFSET $3",
    )
    .bind(id)
    .bind(limit)
    .bind(offset)
    .fetch_all(&state.db)
    .await?;
    let rest: Vec<MeasurementRowRest> = sqlx::query_as(
        "SELECT m.payload_kg, m.dir_phi0, m.dir_phi1, m.dir_phi4, m.dir_q, m.temp_c, m.extra,
            m.setup, m.sx_mm, m.sy_mm, m.sz_mm
         FROM measurements m WHERE m.set_id = $1 ORDER BY m.line LIMIT $2 OFFSET $3",
    )
    .bind(id)
    .bind(limit)
    .bind(offset)
    .fetch_all(&state.db)
    .await?;
    let measurements = head
        .into_iter()
        .zip(rest)
        .map(|(h, r)| {
            let m = stored_measurement(&layout, &set.extra_columns, h, r);
            row_json(&layout, &set.extra_columns, &m)
        })
        .collect();
    Ok(Json(MeasurementSetRows {
        set,
        offset,
        measurements,
    }))
}

fn stored_measurement(
    layout: &JointLayout,
    extra_columns: &[String],
    h: MeasurementRow,
    r: MeasurementRowRest,
) -> Measurement {
    let paragrip = matches!(layout, JointLayout::Paragrip);
    let joints_deg: Vec<f64> = if paragrip {
        [h.5, h.6, h.7]
            .iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect()
    } else {
        h.8.as_deref()
            .and_then(|t| serde_json::from_str(t).ok())
            .unwrap_or_default()
    };
    let dir: Vec<Option<i8>> = if paragrip {
        [r.1, r.2, r.3]
            .iter()
            .map(|d| d.and_then(|d| i8::try_from(d).ok()))
            .collect()
    } else {
        r.4.as_deref()
            .and_then(|t| serde_json::from_str(t).ok())
            .unwrap_or_else(|| vec![None; joints_deg.len()])
    };
    let extra_map: Map<String, Value> =
        r.6.as_deref()
            .and_then(|t| serde_json::from_str(t).ok())
            .unwrap_or_default();
    let orientation_deg = match (h.12, h.13, h.14) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    Measurement {
        line: h.0.max(0) as usize,
        arm: h.1,
        pose: h.2,
        cycle: u32::try_from(h.3).unwrap_or(0),
        role: if h.4 == "reference" {
            Role::Reference
        } else {
            Role::Identification
        },
        joints_deg,
        position_mm: [h.9, h.10, h.11],
        orientation_deg,
        t_s: h.15,
        payload_kg: r.0,
        dir,
        temp_c: r.5,
        setup: r.7.clone().unwrap_or_default(),
        std_mm: [r.8, r.9, r.10],
        extra: extra_columns
            .iter()
            .map(|k| {
                extra_map
                    .get(k)
                    .and_then(Value::as_str)
                    .unwrap_or("")
                    .to_string()
            })
            .collect(),
    }
}

/// The file as it was uploaded, byte for byte.
#[utoipa::path(get, path = "/api/measurement_sets/{id}/raw", tag = "measurements",
    params(("id" = i64, Path, description = "measurement set id")),
    responses((status = 200, content_type = "text/csv", body = String),
        (status = 404, body = ErrorBody)))]
async fn get_measurement_set_raw(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Response> {
    let row: Option<(String, Option<String>)> =
        sqlx::query_as("SELECT raw, filename FROM measurement_sets WHERE id = $1")
            .bind(id)
            .fetch_optional(&state.db)
            .await?;
    let Some((raw, filename)) = row else {
        return Err(ApiError::not_found(format!("no measurement set {id}")));
    };
    let name: String = filename
        .unwrap_or_else(|| format!("measurement-set-{id}.csv"))
        .chars()
        .filter(|c| c.is_ascii_graphic() && *c != '"' && *c != '\\')
        .collect();
    Ok((
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        Body::from(raw),
    )
        .into_response())
}

/// Delete a measurement set: it is archived (new jobs do not read it, jobs that used it keep
/// their results; restorable with `POST /api/measurement_sets/{id}/restore`). With
/// `?purge=true` an admin deletes it for good, which is refused (409) when a job used it:
/// its result keeps it (purge the campaign to remove everything).
#[utoipa::path(delete, path = "/api/measurement_sets/{id}", tag = "measurements",
    params(("id" = i64, Path, description = "measurement set id"), super::archive::DeleteQuery),
    responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody),
        (status = 409, body = ErrorBody)))]
async fn delete_measurement_set(
    State(state): State<AppState>,
    caller: super::auth::Caller,
    actor: Actor,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<super::archive::DeleteQuery>,
) -> ApiResult<StatusCode> {
    if q.purge.unwrap_or(false) {
        super::archive::require_purge_right(&caller)?;
    }
    let set = find_set(&state.db, id).await?;
    let label = set.filename.clone().unwrap_or_else(|| format!("set {id}"));
    if !q.purge.unwrap_or(false) {
        super::store::require_active_campaign(&state.db, set.campaign_id).await?;
        super::archive::archive_set(&state.db, id, set.campaign_id, &label, &actor.0).await?;
        state.campaigns_changed();
        return Ok(StatusCode::NO_CONTENT);
    }
    let mut tx = state.db.begin().await?;
    // Write first (see `store`): the arms clean-up below must see a stable campaign.
    let used: Result<_, sqlx::Error> = sqlx::query("DELETE FROM measurement_sets WHERE id = $1")
        .bind(id)
        .execute(&mut *tx)
        .await;
    match used {
        Ok(_) => {}
        Err(e) if db::violates(&e, Violation::ForeignKey) => {
            let jobs: Vec<(i64,)> = sqlx::query_as(
                "SELECT job_id FROM job_inputs WHERE measurement_set_id = $1 ORDER BY job_id",
            )
            .bind(id)
            .fetch_all(&state.db)
            .await?;
            let list: Vec<String> = jobs.iter().map(|(j,)| j.to_string()).collect();
            return Err(ApiError::conflict(format!(
                "measurement set {id} was used by job(s) {}; their results keep it",
                list.join(", ")
            )));
        }
        Err(e) => return Err(e.into()),
    }
    // Arms left without rows go too, so a re-upload may bring another layout.
    sqlx::query(
        "DELETE FROM arms WHERE campaign_id = $1
         AND NOT EXISTS (SELECT 1 FROM measurements m WHERE m.arm_id = arms.id)",
    )
    .bind(set.campaign_id)
    .execute(&mut *tx)
    .await?;
    super::archive::record(
        &mut tx,
        &actor.0,
        "purge",
        "measurement_set",
        id,
        set.campaign_id,
        &label,
    )
    .await?;
    tx.commit().await?;
    state.campaigns_changed();
    Ok(StatusCode::NO_CONTENT)
}

// ---------------------------------------------------------------------------------------
// Self-calibration tables (DATA.md, second table)
// ---------------------------------------------------------------------------------------
