//! What every operation of the OpenAPI document says beyond its own annotations, added in one
//! place so that no route forgets it (checked by schemathesis, `tests/reference/api_contract.sh`):
//!
//! - 400 on every operation: a path or query value of the wrong type, a body that is not
//!   JSON or not UTF-8 (the `Api*` extractors).
//! - 401, 403 and 429 on every operation that is not public (`auth`): no token or one that is
//!   not valid, a role that does not allow it, too many failed sign-ins.
//! - 413 and 415 on every operation with a body: larger than the limit, another
//!   `Content-Type`.
//! - 409 on every change under `/api/campaigns/{id}/`: the campaign is archived (restore it
//!   first).
//! - A text body (`text/csv`) is at least one character: an empty upload is not a file.

use serde_json::{json, Value};

fn error(description: &str) -> Value {
    json!({
        "description": description,
        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
    })
}

fn add(responses: &mut serde_json::Map<String, Value>, code: &str, description: &str) {
    responses
        .entry(code.to_string())
        .or_insert_with(|| error(description));
}

/// The document with [`complete`] applied (through its JSON form; unchanged should that
/// round trip ever fail, which a test would catch).
pub fn completed(doc: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    let Ok(mut v) = serde_json::to_value(&doc) else {
        return doc;
    };
    complete(&mut v);
    serde_json::from_value(v).unwrap_or(doc)
}

/// Adds the responses and rules above to every operation of `doc` (the document as JSON).
pub fn complete(doc: &mut Value) {
    let Some(paths) = doc.get_mut("paths").and_then(Value::as_object_mut) else {
        return;
    };
    for (path, item) in paths.iter_mut() {
        let public = super::auth::is_public(path);
        let Some(item) = item.as_object_mut() else {
            continue;
        };
        for (method, op) in item.iter_mut() {
            if !["get", "post", "put", "delete", "patch"].contains(&method.as_str()) {
                continue;
            }
            let has_body = op.get("requestBody").is_some();
            if let Some(content) = op
                .pointer_mut("/requestBody/content")
                .and_then(Value::as_object_mut)
            {
                for (mime, media) in content.iter_mut() {
                    if mime.starts_with("text/") || mime == "application/toml" {
                        if let Some(schema) = media.get_mut("schema").and_then(Value::as_object_mut)
                        {
                            schema.insert("minLength".into(), json!(1));
                        }
                    }
                }
            }
            let Some(responses) = op.get_mut("responses").and_then(Value::as_object_mut) else {
                continue;
            };
            add(
                responses,
                "400",
                "the request cannot be read: a path or query value of the wrong type, a body \
                 that is not JSON or not UTF-8",
            );
            if !public {
                add(
                    responses,
                    "401",
                    "a closed server (users or --token) and no valid token",
                );
                add(responses, "403", "the caller's role does not allow this");
                add(
                    responses,
                    "429",
                    "too many failed sign-ins from this address (Retry-After)",
                );
            }
            if method != "get" && path.starts_with("/api/campaigns/{id}/") {
                add(
                    responses,
                    "409",
                    "the campaign is archived: restore it first (POST /api/campaigns/{id}/restore)",
                );
            }
            if has_body {
                add(
                    responses,
                    "413",
                    "the body is larger than the server's limit",
                );
                add(
                    responses,
                    "415",
                    "the body's Content-Type is not one the route reads",
                );
            }
        }
    }
}
