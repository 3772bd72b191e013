//! `/api/robots`: serial robots of one's own, kept by name (the `--model-file` JSON or
//! TOML, read by the same [`crate::robots::parse_robot`]). A stored robot is a model name
//! like the built-in ones: an arm can use it (`PUT /api/campaigns/{id}/arms/{arm}`), and
//! the jobs that name it get its description in their parameters ([`resolve_stored_robot`]),
//! so a job stays what it was even if the robot list changes. A stored robot never changes.

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use serde::Serialize;
use serde_json::{Map, Value};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use kinematics::mdh::RobotDescription;

use super::auth::Actor;
use super::db::{self, Db, Violation};
use super::error::{ApiPath, ApiResult, ErrorBody, ErrorDetail};
use super::{ApiError, AppState};
use crate::robots::{check_stored_name, parse_robot, RobotFormat};

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_robot, list_robots))
        .routes(routes!(get_robot))
}

/// A stored robot.
#[derive(Debug, Serialize, ToSchema)]
pub struct RobotView {
    pub id: i64,
    pub name: String,
    /// The robot description (the `--model-file` fields).
    #[schema(value_type = Object)]
    pub description: Value,
    pub joints: usize,
    pub created_by: String,
    pub created_at: String,
}

type RobotRow = (i64, String, String, String, String);

fn view(row: RobotRow) -> ApiResult<RobotView> {
    let (id, name, description, created_by, created_at) = row;
    let description: Value = serde_json::from_str(&description)
        .map_err(|e| ApiError::internal(format!("robot {id}: stored description: {e}")))?;
    let joints = description["joints"].as_array().map_or(0, Vec::len);
    Ok(RobotView {
        id,
        name,
        description,
        joints,
        created_by,
        created_at,
    })
}

/// Store a robot: its description as JSON (`application/json`) or TOML
/// (`application/toml`, `text/toml`; `text/plain` is read as JSON when it starts with `{`).
/// The same checks as `--model-file`; a malformed file is a 422 naming line and column,
/// and nothing is stored. A name already taken is a 409.
#[utoipa::path(post, path = "/api/robots", tag = "robots",
    request_body(description = "the robot description file (the `--model-file` fields)",
        content((Object = "application/json"), (String = "application/toml"))),
    responses((status = 201, body = RobotView), (status = 409, body = ErrorBody),
        (status = 415, body = ErrorBody), (status = 422, body = ErrorBody)))]
async fn create_robot(
    State(state): State<AppState>,
    actor: Actor,
    headers: HeaderMap,
    body: Bytes,
) -> ApiResult<impl IntoResponse> {
    let mime = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let text = std::str::from_utf8(&body).map_err(|e| {
        ApiError::bad_request(format!(
            "the file is not UTF-8 text (byte {})",
            e.valid_up_to()
        ))
    })?;
    let format = match mime.as_str() {
        "application/json" => RobotFormat::Json,
        "application/toml" | "text/toml" => RobotFormat::Toml,
        "text/plain" if text.trim_start().starts_with('{') => RobotFormat::Json,
        "text/plain" => RobotFormat::Toml,
        other => {
            return Err(ApiError::unsupported_media_type(format!(
            "Content-Type '{other}': send the robot file as application/json or application/toml"
        )))
        }
    };
    let desc = parse_robot(text, format).map_err(|e| {
        ApiError::unprocessable(format!("robot file: {e}")).with_details(vec![ErrorDetail {
            line: e.line,
            column: e.column.map(|c| c.to_string()),
            message: e.message,
        }])
    })?;
    check_stored_name(&desc).map_err(ApiError::unprocessable)?;
    let json = serde_json::to_string(&desc).map_err(ApiError::internal)?;
    let row: RobotRow = sqlx::query_as(
        "INSERT INTO robots (name, description, source_text, created_by, created_at)
         VALUES ($1, $2, $3, $4, $5)
         RETURNING id, name, description, created_by, created_at",
    )
    .bind(&desc.name)
    .bind(&json)
    .bind(text)
    .bind(&actor.0)
    .bind(db::now())
    .fetch_one(&state.db)
    .await
    .map_err(ApiError::on_violation(Violation::Unique, || {
        ApiError::conflict(format!(
            "a robot named '{}' exists; robots never change: give the new one another name",
            desc.name
        ))
    }))?;
    Ok((StatusCode::CREATED, Json(view(row)?)))
}

/// The stored robots, by name.
#[utoipa::path(get, path = "/api/robots", tag = "robots",
    responses((status = 200, body = Vec<RobotView>)))]
async fn list_robots(State(state): State<AppState>) -> ApiResult<Json<Vec<RobotView>>> {
    let rows: Vec<RobotRow> = sqlx::query_as(
        "SELECT id, name, description, created_by, created_at FROM robots ORDER BY name",
    )
    .fetch_all(&state.db)
    .await?;
    Ok(Json(rows.into_iter().map(view).collect::<ApiResult<_>>()?))
}

/// One stored robot.
#[utoipa::path(get, path = "/api/robots/{name}", tag = "robots",
    params(("name" = String, Path, description = "robot name")),
    responses((status = 200, body = RobotView), (status = 404, body = ErrorBody)))]
async fn get_robot(
    State(state): State<AppState>,
    ApiPath(name): ApiPath<String>,
) -> ApiResult<Json<RobotView>> {
    let row: Option<RobotRow> = sqlx::query_as(
        "SELECT id, name, description, created_by, created_at FROM robots WHERE name = $1",
    )
    .bind(&name)
    .fetch_optional(&state.db)
    .await?;
    match row {
        Some(r) => Ok(Json(view(r)?)),
        None => Err(ApiError::not_found(format!("no robot '{name}'"))),
    }
}

/// The stored robot of that name, if there is one.
pub async fn stored_robot(db: &Db, name: &str) -> ApiResult<Option<RobotDescription>> {
    let row: Option<(String,)> = sqlx::query_as("SELECT description FROM robots WHERE name = $1")
        .bind(name)
        .fetch_optional(db)
        .await?;
    row.map(|(d,)| {
        serde_json::from_str(&d)
            .map_err(|e| ApiError::internal(format!("robot '{name}': stored description: {e}")))
    })
    .transpose()
}

/// A job request that names a stored robot (`model`, or the arm's model when it names
/// none) gets the robot's description as its `robot` parameter, the way `--model-file`
/// gives it to the command line. Kinds without a `robot` parameter cannot use one yet.
pub async fn resolve_stored_robot(
    db: &Db,
    kind: &dyn super::kinds::JobKind,
    body: &mut Map<String, Value>,
    arm_model: Option<&str>,
) -> ApiResult<()> {
    if body.contains_key("robot") {
        return Ok(());
    }
    let takes_robot = kind.parameters().iter().any(|(p, _)| *p == "robot");
    let named = match body.get("model") {
        Some(Value::String(m)) => Some(m.clone()),
        Some(_) => return Ok(()),
        // The arm's model matters only to kinds that fit a model.
        None if takes_robot => arm_model.map(str::to_string),
        None => return Ok(()),
    };
    let Some(name) = named.filter(|n| kinematics::model_by_name(n).is_none()) else {
        return Ok(());
    };
    let Some(desc) = stored_robot(db, &name).await? else {
        return Ok(());
    };
    if !takes_robot {
        return Err(ApiError::unprocessable(format!(
            "model: '{name}' is a stored robot; the {} job takes the built-in models only",
            kind.name()
        )));
    }
    body.remove("model");
    body.insert(
        "robot".into(),
        serde_json::to_value(&desc).map_err(ApiError::internal)?,
    );
    Ok(())
}
