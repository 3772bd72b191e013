//! What the resources share of the database: the campaign and archive checks every write
//! makes first, and the stored names of joint layouts and self-calibration tables. It
//! imports no resource, so that the resources never need each other for these (issue 16).

use kinematics::campaign::JointLayout;
use serde::Serialize;
use utoipa::ToSchema;

use super::db::Db;
use super::error::ApiResult;
use super::ApiError;

/// 404 unless the campaign exists.
pub async fn require_campaign(db: &Db, id: i64) -> ApiResult<String> {
    let name: Option<(String,)> = sqlx::query_as("SELECT name FROM campaigns WHERE id = $1")
        .bind(id)
        .fetch_optional(db)
        .await?;
    name.map(|(n,)| n)
        .ok_or_else(|| ApiError::not_found(format!("no campaign {id}")))
}

/// When and by whom an object was archived.
#[derive(Debug, Clone, Serialize, ToSchema, sqlx::FromRow)]
pub struct ArchiveMark {
    pub archived_at: String,
    pub archived_by: String,
}

/// The archive mark of a campaign, if it is archived.
pub async fn campaign_mark(db: &Db, id: i64) -> Result<Option<ArchiveMark>, sqlx::Error> {
    sqlx::query_as("SELECT archived_at, archived_by FROM archived_campaigns WHERE campaign_id = $1")
        .bind(id)
        .fetch_optional(db)
        .await
}

/// The archive mark of a measurement set, if it is archived.
pub async fn set_mark(db: &Db, id: i64) -> Result<Option<ArchiveMark>, sqlx::Error> {
    sqlx::query_as("SELECT archived_at, archived_by FROM archived_sets WHERE set_id = $1")
        .bind(id)
        .fetch_optional(db)
        .await
}

/// 404 unless the campaign exists, 409 when it is archived: what every write to a campaign
/// checks first. Returns its name.
pub async fn require_active_campaign(db: &Db, id: i64) -> ApiResult<String> {
    let name = require_campaign(db, id).await?;
    if let Some(m) = campaign_mark(db, id).await? {
        return Err(ApiError::conflict(format!(
            "campaign {id} was archived by {} at {}; restore it first (POST \
             /api/campaigns/{id}/restore)",
            m.archived_by, m.archived_at
        )));
    }
    Ok(name)
}

/// The first line of a text file (its header), without a byte-order mark.
pub fn first_line(text: &str) -> &str {
    text.trim_start_matches('\u{feff}')
        .lines()
        .next()
        .unwrap_or("")
}

/// The `layout` column of `arms` and `measurement_sets`: `paragrip` or `serial:N`.
pub fn layout_name(layout: &JointLayout) -> String {
    match layout {
        JointLayout::Paragrip => "paragrip".into(),
        JointLayout::Serial { joints } => format!("serial:{joints}"),
    }
}

/// The joint layout of a stored `layout` name.
pub fn parse_layout(name: &str) -> Option<JointLayout> {
    if name == "paragrip" {
        return Some(JointLayout::Paragrip);
    }
    let joints = name.strip_prefix("serial:")?.parse().ok()?;
    Some(JointLayout::Serial { joints })
}

/// The layout name of a stored self-calibration table. Such a set keeps its raw file only
/// (no measurement rows, no arms): its rows are one arm in one object pose, not TCP
/// measurements, and the `selfcal_identify` job reads the file again.
pub const SELFCAL_LAYOUT: &str = "selfcal";

/// A self-calibration table: the header names `alpha_r_deg` and no TCP position.
pub fn is_selfcal_table(text: &str) -> bool {
    let cols = header_columns(text);
    cols.iter().any(|c| c == "alpha_r_deg") && !cols.iter().any(|c| c == "x_mm")
}

/// The column names of a text file's header, trimmed and unquoted.
pub fn header_columns(text: &str) -> Vec<String> {
    first_line(text)
        .split(',')
        .map(|c| c.trim().trim_matches('"').to_string())
        .collect()
}

/// A value as the JSON text a column stores; a failure is the server's (500), never an
/// empty string in the database.
pub fn json_text(v: &impl Serialize) -> ApiResult<String> {
    serde_json::to_string(v).map_err(ApiError::internal)
}
