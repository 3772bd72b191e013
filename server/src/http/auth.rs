//! Access: with a token configured, every write (anything but GET, HEAD, OPTIONS) must bring
//! `Authorization: Bearer <token>`; reads stay open, so a lab can look without logging in.
//! Each upload and job records who did it: the `X-User` header, else the token's name.

use axum::extract::{FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{header, Method};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::{ApiError, AppState};

/// Name of the token a request authenticated with (request extension).
#[derive(Debug, Clone)]
struct TokenName(String);

/// Compares without an early exit, so response times do not reveal how much of a guess was
/// right.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

pub async fn require_token_for_writes(
    State(state): State<AppState>,
    mut req: Request,
    next: Next,
) -> Response {
    let tokens = &state.config.tokens;
    if tokens.is_empty() {
        return next.run(req).await;
    }
    let presented = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| {
            v.strip_prefix("Bearer ")
                .or_else(|| v.strip_prefix("bearer "))
        })
        .map(str::trim);
    let matched = presented.and_then(|p| {
        tokens
            .iter()
            .find(|t| same_secret(t.secret.as_bytes(), p.as_bytes()))
    });
    let is_read = matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    match matched {
        Some(t) => {
            req.extensions_mut().insert(TokenName(t.name.clone()));
            next.run(req).await
        }
        None if is_read => next.run(req).await,
        None if presented.is_some() => {
            ApiError::unauthorized("the token is not valid").into_response()
        }
        None => ApiError::unauthorized(
            "this server needs a token for changes: send Authorization: Bearer <token>",
        )
        .into_response(),
    }
}

/// Who made a request: `X-User` (trimmed, at most 100 characters), else the token's name,
/// else `anonymous`.
#[derive(Debug, Clone)]
pub struct Actor(pub String);

impl<S: Send + Sync> FromRequestParts<S> for Actor {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        if let Some(v) = parts.headers.get("x-user") {
            let name = v
                .to_str()
                .map_err(|_| ApiError::bad_request("X-User must be plain ASCII text"))?
                .trim();
            if name.chars().count() > 100 {
                return Err(ApiError::bad_request(
                    "X-User is longer than 100 characters",
                ));
            }
            if !name.is_empty() {
                return Ok(Actor(name.to_string()));
            }
        }
        if let Some(TokenName(n)) = parts.extensions.get::<TokenName>() {
            return Ok(Actor(n.clone()));
        }
        Ok(Actor("anonymous".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::same_secret;

    #[test]
    fn secrets_compare_exactly() {
        assert!(same_secret(b"abc", b"abc"));
        assert!(!same_secret(b"abc", b"abd"));
        assert!(!same_secret(b"abc", b"abcd"));
        assert!(!same_secret(b"", b"a"));
    }
}
