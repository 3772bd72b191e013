//! `GET /api/events`: one event stream (SSE) of what changes in the lab's lists, so a
//! dashboard or a script keeps its campaign list and its job lists fresh without polling.
//!
//! Events carry ids, not documents: a client re-reads what it shows.
//! - `ready` once, when the stream is subscribed (nothing before it is told);
//! - `campaigns` when what `GET /api/campaigns` shows changed: a campaign created, archived,
//!   restored or purged, a measurement set uploaded or archived, a job created (data `{}`);
//! - `job` when a job's row changed: queued, started, progress, end (data `{"job_id": N}`).
//!
//! With several servers on one PostgreSQL database the changes made through any of them
//! reach every server's streams (`cluster`: `LISTEN/NOTIFY`). A client that falls behind
//! gets one `campaigns` event for what it missed.

use std::convert::Infallible;

use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream};
use serde_json::json;
use tokio::sync::broadcast::error::RecvError;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(list_events))
}

/// What the stream tells next.
enum Next {
    Ready,
    Campaigns,
    Job(i64),
    End,
}

/// Changes of the campaign list and of every job, as server-sent events.
#[utoipa::path(get, path = "/api/events", tag = "meta",
    responses((status = 200, content_type = "text/event-stream",
        description = "events `ready` (once), `campaigns` (data `{}`: the campaign list \
                       changed) and `job` (data `{\"job_id\": N}`: that job changed)")))]
async fn list_events(
    State(state): State<AppState>,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    // Subscribed before the response starts, so `ready` means nothing later is missed.
    let jobs = state.jobs.subscribe();
    let campaigns = state.jobs.subscribe_campaigns();
    let stopping = state.shutdown.clone();
    let first = true;
    let stream = stream::unfold(
        (jobs, campaigns, stopping, first),
        |(mut jobs, mut campaigns, mut stopping, first)| async move {
            let next = if first {
                Next::Ready
            } else {
                tokio::select! {
                    r = jobs.recv() => match r {
                        Ok(id) => Next::Job(id),
                        Err(RecvError::Lagged(_)) => Next::Campaigns,
                        Err(RecvError::Closed) => Next::End,
                    },
                    r = campaigns.recv() => match r {
                        Ok(()) | Err(RecvError::Lagged(_)) => Next::Campaigns,
                        Err(RecvError::Closed) => Next::End,
                    },
                    _ = stopping.wait_for(|v| *v) => Next::End,
                }
            };
            let event = match next {
                Next::Ready => Event::default().event("ready").data("{}"),
                Next::Campaigns => Event::default().event("campaigns").data("{}"),
                Next::Job(id) => Event::default()
                    .event("job")
                    .data(json!({ "job_id": id }).to_string()),
                Next::End => return None,
            };
            Some((Ok(event), (jobs, campaigns, stopping, false)))
        },
    );
    Sse::new(stream).keep_alive(KeepAlive::default())
}
