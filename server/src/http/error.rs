//! The one error type of the API: every failure is `{"error": "...", "details": [...]}` with
//! the status that says whose fault it is. Bad input is always a 4xx; an internal error is
//! logged in full and answered with a bare 500 that leaks nothing (no SQL, no paths).

use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use kinematics::campaign::CsvError;
use serde::Serialize;
use utoipa::ToSchema;

/// One problem of a request: for a CSV file, the line (1-based, the header is line 1) and the
/// column it is about; for a JSON body, the field in `column`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ErrorDetail {
    pub line: Option<usize>,
    pub column: Option<String>,
    pub message: String,
}

impl From<&CsvError> for ErrorDetail {
    fn from(e: &CsvError) -> Self {
        ErrorDetail {
            line: (e.line > 0).then_some(e.line),
            column: e.column.clone(),
            message: e.message.clone(),
        }
    }
}

/// The JSON body of every error response.
#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorBody {
    pub error: String,
    pub details: Vec<ErrorDetail>,
}

#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub message: String,
    pub details: Vec<ErrorDetail>,
    /// Seconds for a `Retry-After` header (429).
    pub retry_after: Option<u64>,
}

pub type ApiResult<T> = Result<T, ApiError>;

impl ApiError {
    pub fn new(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError {
            status,
            message: message.into(),
            details: Vec::new(),
            retry_after: None,
        }
    }

    pub fn with_retry_after(mut self, seconds: u64) -> Self {
        self.retry_after = Some(seconds);
        self
    }

    /// 403: the caller is known but its role does not allow this.
    pub fn forbidden(message: impl Into<String>) -> Self {
        Self::new(StatusCode::FORBIDDEN, message)
    }

    pub fn with_details(mut self, details: Vec<ErrorDetail>) -> Self {
        self.details = details;
        self
    }

    /// 400: the request cannot be read at all (empty body, not UTF-8, bad id syntax).
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, message)
    }

    pub fn unauthorized(message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNAUTHORIZED, message)
    }

    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, message)
    }

    /// 409: the request is fine but clashes with what is stored.
    /// The one mapping of a broken database constraint to what the client is told: as a
    /// `map_err` argument, `instead()` when the error is a violation of that kind, the
    /// server's error (500, logged) otherwise.
    pub fn on_violation(
        violation: super::db::Violation,
        instead: impl FnOnce() -> ApiError,
    ) -> impl FnOnce(sqlx::Error) -> ApiError {
        move |e| {
            if super::db::violates(&e, violation) {
                instead()
            } else {
                e.into()
            }
        }
    }

    pub fn conflict(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, message)
    }

    pub fn too_large(message: impl Into<String>) -> Self {
        Self::new(StatusCode::PAYLOAD_TOO_LARGE, message)
    }

    pub fn unsupported_media_type(message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, message)
    }

    /// 422: well-formed, but the content breaks a rule (a CSV rule, an unknown job kind).
    pub fn unprocessable(message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, message)
    }

    /// 500: logs the cause, tells the client only that it was not its fault.
    pub fn internal(cause: impl std::fmt::Display) -> Self {
        tracing::error!(error = %cause, "internal error");
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal error; the server log has the details",
        )
    }

    /// A CSV file that breaks rules: every problem with its line and column.
    pub fn csv(status: StatusCode, what: &str, errors: &[CsvError]) -> Self {
        let n = errors.len();
        Self::new(
            status,
            format!(
                "{what}: {n} problem{} found, nothing was stored",
                if n == 1 { "" } else { "s" }
            ),
        )
        .with_details(errors.iter().map(ErrorDetail::from).collect())
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.status.as_u16(), self.message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status;
        let mut response = (
            status,
            Json(ErrorBody {
                error: self.message,
                details: self.details,
            }),
        )
            .into_response();
        if status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"paracal\""),
            );
        }
        if let Some(secs) = self.retry_after {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(secs));
        }
        response
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        ApiError::internal(format!("database: {e}"))
    }
}

impl From<tokio::task::JoinError> for ApiError {
    fn from(e: tokio::task::JoinError) -> Self {
        ApiError::internal(format!("background task: {e}"))
    }
}

pub use kinematics::workflow::plain_serde;

impl From<JsonRejection> for ApiError {
    /// axum's own JSON errors are plain text; this gives them the API's shape and status.
    fn from(r: JsonRejection) -> Self {
        match r {
            JsonRejection::MissingJsonContentType(_) => ApiError::unsupported_media_type(
                "send the body as JSON with Content-Type: application/json",
            ),
            JsonRejection::JsonSyntaxError(e) => ApiError::bad_request(format!(
                "the body is not valid JSON: {}",
                plain_serde(&e.body_text())
            )),
            JsonRejection::JsonDataError(e) => ApiError::unprocessable(format!(
                "the JSON does not fit this request: {}",
                plain_serde(&e.body_text())
            )),
            JsonRejection::BytesRejection(e) => {
                if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                    ApiError::too_large(format!(
                        "JSON bodies are limited to {} KiB",
                        super::JSON_BODY_LIMIT >> 10
                    ))
                } else {
                    ApiError::bad_request(format!("cannot read the body: {}", e.body_text()))
                }
            }
            other => ApiError::bad_request(other.body_text()),
        }
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> Self {
        use axum::extract::path::ErrorKind;
        // Every path parameter is an id: say so in those words, not in Rust's type names.
        if let PathRejection::FailedToDeserializePathParams(e) = &r {
            if let ErrorKind::ParseErrorAtKey { value, .. }
            | ErrorKind::ParseErrorAtIndex { value, .. }
            | ErrorKind::ParseError { value, .. } = e.kind()
            {
                return ApiError::bad_request(format!(
                    "bad path: '{value}' is not an id (a whole number)"
                ));
            }
        }
        ApiError::bad_request(format!("bad path: {}", plain_serde(&r.body_text())))
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> Self {
        ApiError::bad_request(format!("bad query string: {}", plain_serde(&r.body_text())))
    }
}

/// `Json<T>` whose rejections are [`ApiError`]s.
#[derive(axum::extract::FromRequest)]
#[from_request(via(axum::Json), rejection(ApiError))]
pub struct ApiJson<T>(pub T);

/// `Path<T>` whose rejections are [`ApiError`]s (e.g. `/api/jobs/abc` is a 400 in JSON).
#[derive(axum::extract::FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(ApiError))]
pub struct ApiPath<T>(pub T);

/// `Query<T>` whose rejections are [`ApiError`]s.
#[derive(axum::extract::FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(ApiError))]
pub struct ApiQuery<T>(pub T);
