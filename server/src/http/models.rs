//! `/api/models`, `/api/health` and `/api/openapi.json`: what the server knows and how it is.

use std::sync::Arc;

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use axum::{Extension, Json};
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::error::ApiResult;
use super::{db, AppState};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_models))
        .routes(routes!(health))
        .routes(routes!(openapi_json))
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ParameterInfo {
    pub name: String,
    /// deg, mm, ...: the unit of values in files and results.
    pub unit: String,
    pub free_by_default: bool,
    /// A typical magnitude of the deviation (thesis Annex 9.3).
    pub typical: f64,
    pub description: String,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ModelInfo {
    pub name: String,
    /// Joint names; the file columns are `<name>_deg`.
    pub joints: Vec<String>,
    pub parameters: Vec<ParameterInfo>,
}

/// The kinematic models and their parameters.
#[utoipa::path(get, path = "/api/models", tag = "meta",
    responses((status = 200, body = Vec<ModelInfo>)))]
async fn list_models() -> Json<Vec<ModelInfo>> {
    Json(
        kinematics::MODEL_NAMES
            .iter()
            .filter_map(|n| kinematics::model_by_name(n))
            .map(|m| ModelInfo {
                name: m.name().to_string(),
                joints: m.joint_names(),
                parameters: m
                    .parameters()
                    .iter()
                    .map(|p| ParameterInfo {
                        name: p.name.clone(),
                        unit: p.unit.symbol().to_string(),
                        free_by_default: p.free_by_default,
                        typical: p.typical,
                        description: p.description.clone(),
                    })
                    .collect(),
            })
            .collect(),
    )
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    pub status: String,
    pub version: String,
    pub workers: usize,
    /// Rows in each table.
    pub counts: std::collections::BTreeMap<String, i64>,
    /// Whether writes need a token (the server has users or `--token`).
    pub token_required: bool,
    /// Whether reads need a token too (no `--public-read`).
    pub reads_need_token: bool,
}

/// Liveness, version and table sizes.
#[utoipa::path(get, path = "/api/health", tag = "meta",
    responses((status = 200, body = Health)))]
async fn health(State(state): State<AppState>) -> ApiResult<Json<Health>> {
    let closed = super::auth::closed(&state).await?;
    Ok(Json(Health {
        status: "ok".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        workers: state.config.workers,
        counts: db::table_counts(&state.db).await?.into_iter().collect(),
        token_required: closed,
        reads_need_token: closed && !state.config.public_read,
    }))
}

/// The OpenAPI document, serialised once when the app is built.
#[derive(Clone)]
pub struct OpenApiJson(pub Arc<String>);

/// This document.
#[utoipa::path(get, path = "/api/openapi.json", tag = "meta",
    responses((status = 200, description = "the OpenAPI 3.1 document", body = Object)))]
async fn openapi_json(Extension(doc): Extension<OpenApiJson>) -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/json")],
        doc.0.as_str().to_owned(),
    )
}
