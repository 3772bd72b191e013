//! Reading an uploaded file from a request: a plain body (`text/csv`, `application/csv`,
//! `text/plain`) or a multipart form, within the size limit, as UTF-8 text; and what an
//! upload answers ([`Preview`], [`Uploaded`]). Shared by the measurement, self-calibration
//! and raw-file uploads; it imports no resource.

use axum::body::Body;
use axum::extract::{FromRequest, Multipart, Request};
use axum::http::{header, HeaderMap, StatusCode};

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::error::{ApiResult, ErrorDetail};
use super::ApiError;

/// An uploaded file as text.
#[derive(Debug)]
pub struct Upload {
    pub text: String,
    pub filename: Option<String>,
    pub size_bytes: usize,
}

fn too_large(limit: usize) -> ApiError {
    ApiError::too_large(format!(
        "the file is larger than the server's limit of {} MB",
        limit >> 20
    ))
    .with_details(vec![ErrorDetail {
        line: None,
        column: None,
        message: "split the campaign into several files, or raise the limit with \
                  --max-upload-mb"
            .into(),
    }])
}

/// How much of a too-large body is read and thrown away before the 413 is sent.
fn drain_limit(limit: usize) -> u64 {
    (limit as u64).saturating_mul(4).max(64 << 20)
}

/// Reads the body, at most `limit` bytes. Past the limit the rest is read and thrown away (up
/// to [`drain_limit`]) before answering: a client still sending would otherwise see a broken
/// connection instead of the 413 (nginx's "lingering close" does the same).
async fn read_body(mut body: Body, limit: usize) -> ApiResult<Vec<u8>> {
    use http_body_util::BodyExt;
    let mut buf = Vec::new();
    let mut total: u64 = 0;
    while let Some(frame) = body.frame().await {
        let frame =
            frame.map_err(|e| ApiError::bad_request(format!("cannot read the body: {e}")))?;
        let Ok(data) = frame.into_data() else {
            continue;
        };
        total += data.len() as u64;
        if total > limit as u64 {
            if total > drain_limit(limit) {
                break;
            }
            continue;
        }
        buf.extend_from_slice(&data);
    }
    if total > limit as u64 {
        return Err(too_large(limit));
    }
    Ok(buf)
}

/// Reads the body of an upload: `text/csv` (also `application/csv`, `text/plain`) or a
/// `multipart/form-data` form with the file in a field named `file` (or the first field with a
/// file name). Checks the size before reading when the client says it, and while reading. A
/// form with several files is refused here (only [`read_uploads`] takes them).
pub async fn read_upload(
    req: Request,
    limit: usize,
    filename: Option<String>,
) -> ApiResult<Upload> {
    let mut files = read_uploads(req, limit, filename).await?;
    if files.len() > 1 {
        return Err(ApiError::unprocessable(format!(
            "the form has {} files; send one file per upload (only format=landgraf merges \
             several files, one instrument setup each)",
            files.len()
        )));
    }
    files
        .pop()
        .ok_or_else(|| ApiError::bad_request("the form has no file"))
}

/// [`read_upload`] for one or more files: every file field of a multipart form, in order
/// (their sizes together within `limit`), or the one file of a plain body.
pub async fn read_uploads(
    req: Request,
    limit: usize,
    filename: Option<String>,
) -> ApiResult<Vec<Upload>> {
    let content_type = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mut parts = content_type.split(';').map(str::trim);
    let mime = parts.next().unwrap_or("").to_string();
    for p in parts {
        if let Some(charset) = p.strip_prefix("charset=") {
            let charset = charset.trim_matches('"');
            if !matches!(charset, "utf-8" | "utf8" | "us-ascii") {
                return Err(ApiError::unsupported_media_type(format!(
                    "charset {charset}: files must be UTF-8 (export the CSV as UTF-8)"
                )));
            }
        }
    }
    if let Some(len) = declared_length(req.headers()) {
        if len > limit as u64 {
            if len <= drain_limit(limit) {
                let _ = read_body(req.into_body(), 0).await;
            }
            return Err(too_large(limit));
        }
    }
    let files = match mime.as_str() {
        "text/csv" | "application/csv" | "text/plain" => {
            vec![(read_body(req.into_body(), limit).await?, filename)]
        }
        "multipart/form-data" => read_multipart(req, limit, filename).await?,
        "" => {
            return Err(ApiError::unsupported_media_type(
                "no Content-Type: send the file as text/csv, or as multipart/form-data with a \
                 field named 'file'",
            ))
        }
        other => {
            return Err(ApiError::unsupported_media_type(format!(
                "Content-Type {other} is not accepted: send the file as text/csv, or as \
                 multipart/form-data with a field named 'file'"
            )))
        }
    };
    let several = files.len() > 1;
    files
        .into_iter()
        .map(|(bytes, filename)| {
            let which = match (&filename, several) {
                (Some(f), true) => format!("{f}: "),
                _ => String::new(),
            };
            if bytes.is_empty() {
                return Err(ApiError::bad_request(format!(
                    "{which}the body is empty: send the CSV file as the request body"
                )));
            }
            let size_bytes = bytes.len();
            let text = String::from_utf8(bytes).map_err(|e| {
                let at = e.utf8_error().valid_up_to();
                let line = e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count() + 1;
                ApiError::bad_request(format!(
                    "{which}the file is not UTF-8 text; export the CSV as UTF-8"
                ))
                .with_details(vec![ErrorDetail {
                    line: Some(line),
                    column: None,
                    message: format!("byte {at} is not valid UTF-8"),
                }])
            })?;
            Ok(Upload {
                text,
                filename,
                size_bytes,
            })
        })
        .collect()
}

fn declared_length(h: &HeaderMap) -> Option<u64> {
    h.get(header::CONTENT_LENGTH)?.to_str().ok()?.parse().ok()
}

async fn read_multipart(
    req: Request,
    limit: usize,
    filename: Option<String>,
) -> ApiResult<Vec<(Vec<u8>, Option<String>)>> {
    let multipart_error = |e: axum::extract::multipart::MultipartError| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            too_large(limit)
        } else {
            ApiError::bad_request(format!("cannot read the form: {}", e.body_text()))
        }
    };
    let mut form = Multipart::from_request(req, &())
        .await
        .map_err(|e| ApiError::bad_request(format!("cannot read the form: {}", e.body_text())))?;
    let mut files = Vec::new();
    let mut total = 0usize;
    while let Some(field) = form.next_field().await.map_err(multipart_error)? {
        let is_file = field.name() == Some("file") || field.file_name().is_some();
        if !is_file {
            continue;
        }
        // `?filename=` names the first file; the others keep their own names.
        let name = match files.is_empty() {
            true => filename.clone(),
            false => None,
        }
        .or_else(|| field.file_name().map(str::to_string));
        let bytes = field.bytes().await.map_err(multipart_error)?;
        total += bytes.len();
        if total > limit {
            return Err(too_large(limit));
        }
        files.push((bytes.to_vec(), name));
    }
    if files.is_empty() {
        return Err(ApiError::bad_request(
            "the form has no file: put the CSV in a field named 'file'",
        ));
    }
    Ok(files)
}

// ---------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------

/// Per-arm counts of a parsed file.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ArmCounts {
    pub label: String,
    pub rows: usize,
    pub identification_rows: usize,
    pub reference_rows: usize,
    pub poses: usize,
}

/// What a file would give, without storing it.
#[derive(Debug, Serialize, ToSchema)]
pub struct Preview {
    pub rows: usize,
    pub arms: Vec<String>,
    pub arm_counts: Vec<ArmCounts>,
    pub layout: String,
    pub columns: Vec<String>,
    pub extra_columns: Vec<String>,
    /// The first rows as read, with the spec's column names.
    #[schema(value_type = Vec<Object>)]
    pub preview: Vec<Value>,
    pub size_bytes: usize,
    pub stored: bool,
}

/// What an upload stored.
#[derive(Debug, Serialize, ToSchema)]
pub struct Uploaded {
    pub measurement_set: i64,
    pub campaign_id: i64,
    pub rows: usize,
    pub arms: Vec<String>,
    pub layout: String,
    pub columns: Vec<String>,
    pub extra_columns: Vec<String>,
}
