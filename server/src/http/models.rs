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

use kinematics::model_info::ModelInfo;

use super::error::ApiResult;
use super::{db, AppState};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_models))
        .routes(routes!(health))
        .routes(routes!(openapi_json))
}

/// The kinematic models, their parameters and workspaces (the same list as the dashboard's
/// wasm module gives).
#[utoipa::path(get, path = "/api/models", tag = "meta",
    responses((status = 200, body = Vec<ModelInfo>)))]
async fn list_models() -> Json<Vec<ModelInfo>> {
    Json(ModelInfo::built_in())
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    pub status: String,
    pub version: String,
    pub workers: usize,
    /// Rows in each table; only where reads need no token (an open server, or
    /// `--public-read`): the sizes say what the lab keeps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub counts: Option<std::collections::BTreeMap<String, i64>>,
    /// Whether writes need a token (the server has users or `--token`).
    pub token_required: bool,
    /// Whether reads need a token too (no `--public-read`).
    pub reads_need_token: bool,
}

/// Liveness, version, whether a token is needed, and the table sizes where reads need no
/// token.
#[utoipa::path(get, path = "/api/health", tag = "meta",
    responses((status = 200, body = Health)))]
async fn health(State(state): State<AppState>) -> ApiResult<Json<Health>> {
    let closed = super::auth::closed(&state).await?;
    let reads_need_token = closed && !state.config.public_read;
    // The route is public and answers probes without a token, so it looks at none (a
    // stale token must neither fail it nor count against the sign-in throttle): the table
    // sizes, which say what the lab keeps, go only where reads need no token.
    let may_read = !reads_need_token;
    Ok(Json(Health {
        status: "ok".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        workers: state.config.workers,
        counts: if may_read {
            Some(db::table_counts(&state.db).await?)
        } else {
            None
        },
        token_required: closed,
        reads_need_token,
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
