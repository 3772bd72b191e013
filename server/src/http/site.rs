//! Everything that is not an API handler: `static/` at `/` (the dashboard), a built-in page
//! listing the API when the static folder has no `index.html`, and JSON answers for unknown
//! API routes and wrong methods (axum's defaults are empty bodies).

use std::path::PathBuf;

use axum::extract::{Request, State};
use axum::handler::HandlerWithoutStateExt;
use axum::http::{header, HeaderValue};
use axum::http::{StatusCode, Uri};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{any, get};
use axum::Router;
use tower_http::compression::CompressionLayer;
use tower_http::services::ServeDir;
use tower_http::set_header::SetResponseHeaderLayer;

use super::{ApiError, AppState};

/// `/`, the static files and the API's not-found answer.
pub fn router(doc: &utoipa::openapi::OpenApi, static_dir: PathBuf) -> Router<AppState> {
    let listing = api_page(doc);
    Router::new()
        .route(
            "/",
            get(move |State(state): State<AppState>| async move {
                index(&state.config.static_dir, &listing).await
            }),
        )
        .route("/api", any(api_not_found))
        .route("/api/{*rest}", any(api_not_found))
        // The dashboard's files go out gzipped when the browser accepts it (three.js is
        // 0.7 MB, 0.17 MB gzipped) and must be revalidated, so a rebuilt wasm module is
        // never mixed with stale glue.
        .fallback_service(
            tower::ServiceBuilder::new()
                .layer(CompressionLayer::new())
                .layer(SetResponseHeaderLayer::overriding(
                    header::CACHE_CONTROL,
                    HeaderValue::from_static("no-cache"),
                ))
                .service(ServeDir::new(static_dir).fallback(not_found.into_service())),
        )
}

async fn index(static_dir: &std::path::Path, listing: &str) -> Response {
    match tokio::fs::read_to_string(static_dir.join("index.html")).await {
        Ok(page) => Html(page).into_response(),
        Err(_) => Html(listing.to_string()).into_response(),
    }
}

async fn api_not_found(req: Request) -> ApiError {
    ApiError::not_found(format!(
        "no API route {} {}; the routes are listed at /api/openapi.json",
        req.method(),
        req.uri().path()
    ))
}

async fn not_found(uri: Uri) -> (StatusCode, String) {
    (
        StatusCode::NOT_FOUND,
        format!("not found: {}\n", uri.path()),
    )
}

pub async fn method_not_allowed(req: Request) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!(
            "{} is not allowed on {}; see /api/openapi.json",
            req.method(),
            req.uri().path()
        ),
    )
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A plain page listing every route of the OpenAPI document, shown at `/` until the
/// dashboard is built into `static/`.
fn api_page(doc: &utoipa::openapi::OpenApi) -> String {
    let mut rows = String::new();
    for (path, item) in &doc.paths.paths {
        let ops = [
            ("GET", &item.get),
            ("POST", &item.post),
            ("PUT", &item.put),
            ("DELETE", &item.delete),
        ];
        for (method, op) in ops {
            if let Some(op) = op {
                let summary = op
                    .summary
                    .clone()
                    .or_else(|| op.description.clone())
                    .unwrap_or_default();
                let link = if method == "GET" && !path.contains('{') {
                    format!("<a href=\"{p}\">{p}</a>", p = escape(path))
                } else {
                    escape(path)
                };
                rows.push_str(&format!(
                    "<tr><td><code>{method}</code></td><td><code>{link}</code></td><td>{}</td></tr>\n",
                    escape(&summary)
                ));
            }
        }
    }
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>Paracal</title><style>body{{font-family:system-ui,sans-serif;max-width:60rem;\
         margin:2rem auto;padding:0 1rem;color:#222}}td{{padding:.25rem .75rem;\
         vertical-align:top;border-bottom:1px solid #eee}}code{{font-size:.9rem}}</style>\
         </head><body><h1>Paracal</h1><p>Robot-arm calibration workbench. The dashboard is \
         not built into <code>static/</code> yet; this is the REST API \
         (<a href=\"/api/openapi.json\">OpenAPI document</a>). Start with \
         <a href=\"/api/campaigns\">/api/campaigns</a>.</p>\
         <table><thead><tr><th>method</th><th>path</th><th>what</th></tr></thead><tbody>\n\
         {rows}</tbody></table></body></html>\n"
    )
}
