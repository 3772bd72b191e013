//! Nothing lost (issue 18): `DELETE /api/campaigns/{id}` and `DELETE
//! /api/measurement_sets/{id}` archive; `POST .../restore` brings the object back;
//! `DELETE ...?purge=true` deletes for good and is only for an admin. Every archive, restore
//! and purge goes into the audit log, which the campaign's history shows and which outlives
//! a purge.
//!
//! An archived campaign is hidden from the list (`?archived=true` lists the archived ones),
//! stays readable by id, and takes no uploads, jobs or changes until restored. An archived
//! measurement set is hidden from its campaign's sets and its rows from the arms' counts,
//! and new jobs do not read it; jobs that used it keep their results. The archive marks sit
//! in their own tables: a stored measurement set never changes.
//!
//! Who may purge: an admin ([`crate::users::Role`]); on an open server (no users, no
//! `--token`: the README's loopback run) every caller has every right, as before. Engineers
//! (and a `--token` holder) archive and restore.

use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{Actor, Caller};
use super::db::{self, Db, Tx};
use super::error::{ApiPath, ApiResult, ErrorBody};
use super::store::require_active_campaign;
use super::{ApiError, AppState};
use crate::users::Role;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(restore_campaign))
        .routes(routes!(restore_measurement_set))
}

/// `?purge=true` on a delete.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct DeleteQuery {
    /// Delete for good instead of archiving (admins only); recorded in the audit log.
    pub purge: Option<bool>,
}

/// `?archived=true` on a list.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ArchivedQuery {
    /// List the archived entries instead of the others.
    pub archived: Option<bool>,
}

/// One entry of the audit log.
#[derive(Debug, Clone, Serialize, ToSchema, sqlx::FromRow)]
pub struct AuditEntry {
    pub id: i64,
    pub at: String,
    pub actor: String,
    /// `archive`, `restore` or `purge`
    pub action: String,
    /// `campaign` or `measurement_set`
    pub object: String,
    pub object_id: i64,
    pub campaign_id: i64,
    /// What the object was (a campaign's name, a set's file name).
    pub detail: String,
}

/// 403 unless the caller may purge ([module docs](self)).
pub fn require_purge_right(caller: &Caller) -> ApiResult<()> {
    caller.require(
        Role::Admin,
        "purging (deleting for good; DELETE without purge archives)",
    )
}

/// Appends to the audit log inside the caller's transaction.
pub async fn record(
    tx: &mut Tx<'_>,
    actor: &str,
    action: &str,
    object: &str,
    object_id: i64,
    campaign_id: i64,
    detail: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "INSERT INTO audit_log (at, actor, action, object, object_id, campaign_id, detail)
         VALUES ($1, $2, $3, $4, $5, $6, $7)",
    )
    .bind(db::now())
    .bind(actor)
    .bind(action)
    .bind(object)
    .bind(object_id)
    .bind(campaign_id)
    .bind(detail)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// The audit log of one campaign, oldest first.
pub async fn campaign_audit(db: &Db, id: i64) -> Result<Vec<AuditEntry>, sqlx::Error> {
    sqlx::query_as(
        "SELECT id, at, actor, action, object, object_id, campaign_id, detail
         FROM audit_log WHERE campaign_id = $1 ORDER BY id",
    )
    .bind(id)
    .fetch_all(db)
    .await
}

/// What can be archived: its mark table and key column, and its name in the audit log.
#[derive(Clone, Copy)]
enum Archivable {
    Campaign,
    MeasurementSet,
}

impl Archivable {
    fn table_and_key(self) -> (&'static str, &'static str) {
        match self {
            Archivable::Campaign => ("archived_campaigns", "campaign_id"),
            Archivable::MeasurementSet => ("archived_sets", "set_id"),
        }
    }

    fn object(self) -> &'static str {
        match self {
            Archivable::Campaign => "campaign",
            Archivable::MeasurementSet => "measurement_set",
        }
    }
}

/// Marks an object archived and logs it, in one transaction; idempotent (archiving an
/// archived one changes nothing and logs nothing).
async fn archive(
    db: &Db,
    what: Archivable,
    id: i64,
    campaign_id: i64,
    label: &str,
    actor: &str,
) -> ApiResult<()> {
    let (table, key) = what.table_and_key();
    let mut tx = db.begin().await?;
    let done = sqlx::query(&format!(
        "INSERT INTO {table} ({key}, archived_by, archived_at)
         VALUES ($1, $2, $3) ON CONFLICT ({key}) DO NOTHING"
    ))
    .bind(id)
    .bind(actor)
    .bind(db::now())
    .execute(&mut *tx)
    .await?;
    if done.rows_affected() > 0 {
        record(
            &mut tx,
            actor,
            "archive",
            what.object(),
            id,
            campaign_id,
            label,
        )
        .await?;
    }
    tx.commit().await?;
    Ok(())
}

/// Removes an archive mark and logs the restore, in one transaction; 409 when the object is
/// not archived.
async fn unarchive(
    db: &Db,
    what: Archivable,
    id: i64,
    campaign_id: i64,
    label: &str,
    actor: &str,
) -> ApiResult<()> {
    let (table, key) = what.table_and_key();
    let mut tx = db.begin().await?;
    let done = sqlx::query(&format!("DELETE FROM {table} WHERE {key} = $1"))
        .bind(id)
        .execute(&mut *tx)
        .await?;
    if done.rows_affected() == 0 {
        return Err(ApiError::conflict(format!(
            "{} {id} is not archived",
            what.object().replace('_', " ")
        )));
    }
    record(
        &mut tx,
        actor,
        "restore",
        what.object(),
        id,
        campaign_id,
        label,
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// Archives a campaign.
pub async fn archive_campaign(db: &Db, id: i64, name: &str, actor: &str) -> ApiResult<()> {
    archive(db, Archivable::Campaign, id, id, name, actor).await
}

/// Archives a measurement set.
pub async fn archive_set(
    db: &Db,
    id: i64,
    campaign_id: i64,
    label: &str,
    actor: &str,
) -> ApiResult<()> {
    archive(
        db,
        Archivable::MeasurementSet,
        id,
        campaign_id,
        label,
        actor,
    )
    .await
}

/// Restore an archived campaign: it is listed again and takes uploads and jobs.
#[utoipa::path(post, path = "/api/campaigns/{id}/restore", tag = "campaigns",
    params(("id" = i64, Path, description = "campaign id")),
    responses((status = 204), (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
async fn restore_campaign(
    State(state): State<AppState>,
    actor: Actor,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<StatusCode> {
    let name = super::store::require_campaign(&state.db, id).await?;
    unarchive(&state.db, Archivable::Campaign, id, id, &name, &actor.0).await?;
    state.campaigns_changed();
    Ok(StatusCode::NO_CONTENT)
}

/// Restore an archived measurement set: new jobs read it again.
#[utoipa::path(post, path = "/api/measurement_sets/{id}/restore", tag = "measurements",
    params(("id" = i64, Path, description = "measurement set id")),
    responses((status = 204), (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
async fn restore_measurement_set(
    State(state): State<AppState>,
    actor: Actor,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<StatusCode> {
    let set: Option<(i64, Option<String>)> =
        sqlx::query_as("SELECT campaign_id, filename FROM measurement_sets WHERE id = $1")
            .bind(id)
            .fetch_optional(&state.db)
            .await?;
    let Some((campaign_id, filename)) = set else {
        return Err(ApiError::not_found(format!("no measurement set {id}")));
    };
    require_active_campaign(&state.db, campaign_id).await?;
    let label = filename.unwrap_or_else(|| format!("set {id}"));
    let set = Archivable::MeasurementSet;
    unarchive(&state.db, set, id, campaign_id, &label, &actor.0).await?;
    state.campaigns_changed();
    Ok(StatusCode::NO_CONTENT)
}
