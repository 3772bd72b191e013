//! `/api/users`: an admin's view of the users (the same rules as `paracal user`, in
//! [`crate::users`]). Adding a user answers its token once; revoking keeps the row, so the
//! history still names the user.

use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{Actor, Caller};
use super::error::{ApiJson, ApiPath, ApiResult, ErrorBody};
use super::{ApiError, AppState};
use crate::users::{self, Role, UserError, UserRow};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_users, add_user))
        .routes(routes!(revoke_user))
}

impl From<UserError> for ApiError {
    fn from(e: UserError) -> Self {
        match e {
            UserError::Input(m) if m.contains("exists") || m.contains("already") => {
                ApiError::conflict(m)
            }
            UserError::Input(m) if m.starts_with("there is no user") => ApiError::not_found(m),
            UserError::Input(m) => ApiError::unprocessable(m),
            UserError::Db(e) => e.into(),
        }
    }
}

/// The users, active and revoked (admins).
#[utoipa::path(get, path = "/api/users", tag = "access",
    responses((status = 200, body = [UserRow]), (status = 401, body = ErrorBody),
        (status = 403, body = ErrorBody)))]
async fn list_users(
    State(state): State<AppState>,
    caller: Caller,
) -> ApiResult<Json<Vec<UserRow>>> {
    caller.require(Role::Admin, "listing the users")?;
    Ok(Json(users::list(&state.db).await?))
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewUser {
    pub name: String,
    pub role: Role,
}

/// A user just added, with its token: shown this once.
#[derive(Debug, Serialize, ToSchema)]
pub struct AddedUser {
    pub name: String,
    pub role: Role,
    pub token: String,
}

/// Add a user (admins); answers the token once.
#[utoipa::path(post, path = "/api/users", tag = "access", request_body = NewUser,
    responses((status = 201, body = AddedUser), (status = 401, body = ErrorBody),
        (status = 403, body = ErrorBody), (status = 409, body = ErrorBody),
        (status = 422, body = ErrorBody)))]
async fn add_user(
    State(state): State<AppState>,
    caller: Caller,
    actor: Actor,
    ApiJson(body): ApiJson<NewUser>,
) -> ApiResult<(StatusCode, Json<AddedUser>)> {
    caller.require(Role::Admin, "adding a user")?;
    let token = users::add(&state.db, &body.name, body.role, &actor.0).await?;
    state.access.users_changed();
    Ok((
        StatusCode::CREATED,
        Json(AddedUser {
            name: body.name.trim().to_string(),
            role: body.role,
            token,
        }),
    ))
}

/// Revoke a user's token (admins); the user stays in the history.
#[utoipa::path(delete, path = "/api/users/{name}", tag = "access",
    params(("name" = String, Path, description = "user name")),
    responses((status = 204), (status = 401, body = ErrorBody), (status = 403, body = ErrorBody),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
async fn revoke_user(
    State(state): State<AppState>,
    caller: Caller,
    actor: Actor,
    ApiPath(name): ApiPath<String>,
) -> ApiResult<StatusCode> {
    caller.require(Role::Admin, "revoking a user")?;
    users::revoke(&state.db, &name, &actor.0).await?;
    state.access.users_changed();
    Ok(StatusCode::NO_CONTENT)
}
