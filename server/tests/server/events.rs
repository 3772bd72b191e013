//! `GET /api/events`, the list stream: a campaign created, a set uploaded, a job queued and
//! run, a campaign archived each reach an open stream; with two servers on one PostgreSQL
//! database, what is done through one reaches the other's stream.

use std::time::Duration;

use futures_util::StreamExt;
use serde_json::{json, Value};
use tokio::sync::mpsc;

use super::common::{campaign_csv, TestServer};

/// Opens the list stream at `url` and forwards its (event, data) pairs; returns once the
/// stream said `ready` (from then on nothing is missed).
async fn listen(client: &reqwest::Client, url: String) -> mpsc::UnboundedReceiver<(String, Value)> {
    let r = client.get(url).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/event-stream"));
    let (tx, mut rx) = mpsc::unbounded_channel();
    tokio::spawn(async move {
        let mut body = r.bytes_stream();
        let mut text = String::new();
        while let Some(Ok(chunk)) = body.next().await {
            text.push_str(&String::from_utf8_lossy(&chunk));
            while let Some(end) = text.find("\n\n") {
                let block: String = text.drain(..end + 2).collect();
                let name = block.lines().find_map(|l| l.strip_prefix("event: "));
                let data = block.lines().find_map(|l| l.strip_prefix("data: "));
                if let (Some(name), Some(data)) = (name, data) {
                    let data: Value = serde_json::from_str(data).unwrap();
                    if tx.send((name.to_string(), data)).is_err() {
                        return;
                    }
                }
            }
        }
    });
    let (name, _) = next_event(&mut rx).await;
    assert_eq!(name, "ready");
    rx
}

async fn next_event(rx: &mut mpsc::UnboundedReceiver<(String, Value)>) -> (String, Value) {
    tokio::time::timeout(Duration::from_secs(10), rx.recv())
        .await
        .expect("no event within 10 s")
        .expect("the stream ended")
}

/// Waits for an event `name` whose data satisfies `want`, passing over the others.
async fn expect(
    rx: &mut mpsc::UnboundedReceiver<(String, Value)>,
    name: &str,
    want: impl Fn(&Value) -> bool,
    what: &str,
) {
    loop {
        let (n, data) = next_event(rx).await;
        if n == name && want(&data) {
            return;
        }
        assert!(
            n == "campaigns" || n == "job",
            "{what}: an unknown event {n} {data}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_list_stream_tells_of_campaigns_sets_and_jobs() {
    let s = TestServer::start().await;
    let mut rx = listen(&s.client, s.url("/api/events")).await;
    let id = s.create_campaign("listened to").await;
    expect(&mut rx, "campaigns", |_| true, "a campaign created").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 5, 5)).await.status(), 201);
    expect(&mut rx, "campaigns", |_| true, "a set uploaded").await;
    let r = s.submit(id, json!({"kind": "identify"})).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    expect(&mut rx, "job", |d| d["job_id"] == job, "a job queued").await;
    // A campaign with a running job cannot be archived: wait for the end. The job changed
    // again after it was queued (started, progress, end), and the stream told that too.
    let end = s.wait_job(job, Duration::from_secs(60)).await;
    assert_eq!(end["status"], "done", "{end}");
    expect(
        &mut rx,
        "job",
        |d| d["job_id"] == job,
        "a later change of the job",
    )
    .await;
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}")))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    expect(&mut rx, "campaigns", |_| true, "a campaign archived").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_list_stream_of_one_server_hears_what_another_did() {
    if !super::engine::postgres() {
        eprintln!("the_list_stream_of_one_server_hears_what_another_did: several servers need PostgreSQL; runs with PARACAL_TEST_ENGINE=postgres");
        return;
    }
    let a = TestServer::start_with(|c| c.workers = 1).await;
    let mut config = paracal::http::Config::new(a.state.config.database_url.clone());
    config.demo = false;
    config.workers = 0;
    let b = TestServer::start_config(config, tempfile::tempdir().unwrap()).await;
    let mut rx = listen(&b.client, b.url("/api/events")).await;
    // Done through A only: B hears of it by A's NOTIFY.
    let id = a.create_campaign("made on A").await;
    expect(&mut rx, "campaigns", |_| true, "a campaign created on A").await;
    assert_eq!(a.upload(id, &campaign_csv("1", 5, 5)).await.status(), 201);
    let r = a.submit(id, json!({"kind": "identify"})).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    expect(&mut rx, "job", |d| d["job_id"] == job, "a job queued on A").await;
}
