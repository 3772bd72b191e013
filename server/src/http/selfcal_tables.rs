//! Self-calibration tables (DATA.md, second table) as measurement sets: checked at upload
//! with `kinematics::campaign::parse_selfcal`, kept as their raw file only (no measurement
//! rows, no arms: a row is one arm in one object pose, not a TCP measurement), read again by
//! the `selfcal_identify` job and by `GET /api/measurement_sets/{id}`.

use axum::http::StatusCode;
use kinematics::campaign::{parse_selfcal, ObjectPoseReading};
use serde_json::Value;

use super::db::{self, Db, Violation};
use super::error::ApiResult;
use super::store::{header_columns, json_text, SELFCAL_LAYOUT};
use super::uploads::{ArmCounts, Preview, Uploaded};
use super::ApiError;

pub async fn validate_selfcal(
    text: String,
    max_rows: usize,
) -> ApiResult<(String, Vec<ObjectPoseReading>)> {
    tokio::task::spawn_blocking(move || {
        let parsed = parse_selfcal(&text);
        (text, parsed)
    })
    .await
    .map_err(ApiError::from)
    .and_then(|(text, parsed)| match parsed {
        Ok(rows) if rows.len() > max_rows => Err(ApiError::too_large(format!(
            "the file has {} rows; the server takes at most {max_rows} in one file",
            rows.len()
        ))),
        Ok(rows) => Ok((text, rows)),
        Err(errors) => Err(ApiError::csv(
            StatusCode::UNPROCESSABLE_ENTITY,
            "the self-calibration file",
            &errors,
        )),
    })
}

fn selfcal_labels(rows: &[ObjectPoseReading]) -> Vec<String> {
    let mut arms: Vec<String> = Vec::new();
    for r in rows {
        if !arms.contains(&r.arm) {
            arms.push(r.arm.clone());
        }
    }
    arms
}

fn selfcal_row_json(r: &ObjectPoseReading) -> Value {
    serde_json::json!({
        "line": r.line,
        "pose": r.pose,
        "arm": r.arm,
        "phi0_deg": r.joints_deg[0],
        "phi1_deg": r.joints_deg[1],
        "phi4_deg": r.joints_deg[2],
        "alpha_r_deg": r.alpha_r_deg,
        "t_s": r.t_s,
    })
}

pub fn selfcal_preview(text: &str, rows: &[ObjectPoseReading], size_bytes: usize) -> Preview {
    let arms = selfcal_labels(rows);
    let arm_counts = arms
        .iter()
        .map(|a| {
            let n = rows.iter().filter(|r| &r.arm == a).count();
            ArmCounts {
                label: a.clone(),
                rows: n,
                identification_rows: n,
                reference_rows: 0,
                poses: n,
            }
        })
        .collect();
    Preview {
        rows: rows.len(),
        arms,
        arm_counts,
        layout: SELFCAL_LAYOUT.into(),
        columns: header_columns(text),
        extra_columns: Vec::new(),
        preview: rows.iter().take(20).map(selfcal_row_json).collect(),
        size_bytes,
        stored: false,
    }
}

/// Stores a validated self-calibration file (the raw text and its summary) in one statement.
pub async fn store_selfcal(
    db: &Db,
    campaign_id: i64,
    filename: Option<&str>,
    text: &str,
    rows: &[ObjectPoseReading],
    by: &str,
) -> ApiResult<Uploaded> {
    let arms = selfcal_labels(rows);
    let columns = header_columns(text);
    let (id_col, id_val) = db::new_id(db::engine(db), "measurement_sets");
    let inserted: Result<(i64,), sqlx::Error> = sqlx::query_as(&format!(
        "INSERT INTO measurement_sets ({id_col}campaign_id, filename, layout, columns,
            extra_columns, arms, row_count, size_bytes, uploaded_by, created_at, raw)
         VALUES ({id_val}$1, $2, $3, $4, '[]', $5, $6, $7, $8, $9, $10) RETURNING id"
    ))
    .bind(campaign_id)
    .bind(filename)
    .bind(SELFCAL_LAYOUT)
    .bind(json_text(&columns)?)
    .bind(json_text(&arms)?)
    .bind(rows.len() as i64)
    .bind(text.len() as i64)
    .bind(by)
    .bind(db::now())
    .bind(text)
    .fetch_one(db)
    .await;
    let (set_id,) = inserted.map_err(ApiError::on_violation(Violation::ForeignKey, || {
        ApiError::not_found(format!("no campaign {campaign_id}"))
    }))?;
    Ok(Uploaded {
        measurement_set: set_id,
        campaign_id,
        rows: rows.len(),
        arms,
        layout: SELFCAL_LAYOUT.into(),
        columns,
        extra_columns: Vec::new(),
    })
}

/// The rows of a stored self-calibration set, read again from its raw file.
pub async fn selfcal_rows(db: &Db, id: i64, offset: i64, limit: i64) -> ApiResult<Vec<Value>> {
    let (raw,): (String,) = sqlx::query_as("SELECT raw FROM measurement_sets WHERE id = $1")
        .bind(id)
        .fetch_one(db)
        .await?;
    let rows = parse_selfcal(&raw).map_err(|e| {
        ApiError::internal(format!("set {id} no longer reads: {} problems", e.len()))
    })?;
    Ok(rows
        .iter()
        .skip(offset as usize)
        .take(limit as usize)
        .map(selfcal_row_json)
        .collect())
}
