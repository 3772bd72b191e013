//! `/api/session`: signing in on the dashboard. A browser cannot add an `Authorization`
//! header to its event streams or to the links of reports and exports, so the dashboard signs
//! in once: `POST /api/session` with the token checks it (slowed down after repeated
//! failures, [`auth::Throttle`]) and sets an HttpOnly, SameSite=Strict cookie that
//! [`auth::authenticate`] reads like a bearer token. `GET` says who is signed in and what the
//! server asks of a visitor; `DELETE` signs out.

use axum::extract::State;
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::{ApiJson, ApiResult, ErrorBody};
use super::{ApiError, AppState};
use crate::users::Role;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(get_session, sign_in, sign_out))
}

/// A signed-in user.
#[derive(Debug, Serialize, ToSchema)]
pub struct SessionUser {
    pub name: String,
    pub role: Role,
}

/// Who is signed in, and what the server asks of a visitor.
#[derive(Debug, Serialize, ToSchema)]
pub struct Session {
    /// The user of the token sent (header or cookie); null when none or not valid.
    pub user: Option<SessionUser>,
    /// No users and no `--token`: everything is allowed without signing in.
    pub open: bool,
    /// Reads need a token (a closed server without `--public-read`).
    pub reads_need_token: bool,
    /// Changes need a token (a closed server).
    pub writes_need_token: bool,
}

async fn session(state: &AppState, user: Option<(String, Role)>) -> ApiResult<Session> {
    let closed = auth::closed(state).await?;
    Ok(Session {
        user: user.map(|(name, role)| SessionUser { name, role }),
        open: !closed,
        reads_need_token: closed && !state.config.public_read,
        writes_need_token: closed,
    })
}

/// Who is signed in. A token that is not valid is not an error here (the dashboard then
/// offers the sign-in); it is not counted as a failed sign-in either.
#[utoipa::path(get, path = "/api/session", tag = "access",
    responses((status = 200, body = Session)))]
async fn get_session(
    State(state): State<AppState>,
    headers: HeaderMap,
) -> ApiResult<Json<Session>> {
    let user = match auth::presented_token(&headers) {
        Some(t) if auth::closed(&state).await? => auth::resolve(&state, &t).await?,
        _ => None,
    };
    Ok(Json(session(&state, user).await?))
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SignIn {
    /// The user's token (`paracal user add` printed it).
    pub token: String,
}

/// Sign in: checks the token and sets the session cookie.
#[utoipa::path(post, path = "/api/session", tag = "access", request_body = SignIn,
    responses((status = 200, body = Session), (status = 401, body = ErrorBody),
        (status = 422, body = ErrorBody), (status = 429, body = ErrorBody)))]
async fn sign_in(
    State(state): State<AppState>,
    auth::ClientIp(ip): auth::ClientIp,
    ApiJson(body): ApiJson<SignIn>,
) -> ApiResult<Response> {
    if !auth::closed(&state).await? {
        return Err(ApiError::unprocessable(
            "this server has no users and no --token: everything is open, there is nothing to \
             sign in to",
        ));
    }
    let token = body.token.trim();
    let user = auth::sign_in(&state, ip, token).await?;
    let cookie = auth::session_cookie(token).ok_or_else(|| {
        ApiError::unprocessable(
            "this token has characters a cookie cannot hold (; , \" \\ or spaces); use it as \
             Authorization: Bearer instead",
        )
    })?;
    let body = session(&state, Some(user)).await?;
    Ok(([(header::SET_COOKIE, cookie)], Json(body)).into_response())
}

/// Sign out: clears the session cookie.
#[utoipa::path(delete, path = "/api/session", tag = "access", responses((status = 204)))]
async fn sign_out() -> impl IntoResponse {
    (
        StatusCode::NO_CONTENT,
        [(header::SET_COOKIE, auth::clear_session_cookie())],
    )
}
