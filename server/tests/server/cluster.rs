//! Several servers on one PostgreSQL database (issue 18): events and cancels cross between
//! them, and when one is killed with SIGKILL under load, the other finishes its jobs and
//! nothing acknowledged is lost or run twice. PostgreSQL only: on SQLite each test says so
//! and returns (`scripts/test-all` runs the suite on both engines).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use serde_json::{json, Value};

use super::common::{campaign_csv, client, get_json, wait_job, ChildServer, TestServer};

fn postgres_only(test: &str) -> bool {
    if super::engine::postgres() {
        return true;
    }
    eprintln!("{test}: several servers need PostgreSQL; runs with PARACAL_TEST_ENGINE=postgres");
    false
}

/// (event name, job JSON, seconds since the stream opened) of a job's event stream, read to
/// its end.
async fn read_events(client: &reqwest::Client, url: &str) -> Vec<(String, Value, f64)> {
    let t = Instant::now();
    let r = client.get(url).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let mut body = r.bytes_stream();
    let mut text = String::new();
    let mut events = Vec::new();
    let read = async {
        while let Some(chunk) = body.next().await {
            text.push_str(&String::from_utf8_lossy(&chunk.unwrap()));
            while let Some(end) = text.find("\n\n") {
                let block: String = text.drain(..end + 2).collect();
                let name = block.lines().find_map(|l| l.strip_prefix("event: "));
                let data = block.lines().find_map(|l| l.strip_prefix("data: "));
                if let (Some(name), Some(data)) = (name, data) {
                    let job: Value = serde_json::from_str(data).unwrap();
                    events.push((name.to_string(), job, t.elapsed().as_secs_f64()));
                }
            }
        }
    };
    tokio::time::timeout(Duration::from_secs(300), read)
        .await
        .expect("the event stream did not end");
    events
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn job_events_and_cancels_cross_between_servers() {
    if !postgres_only("job_events_and_cancels_cross_between_servers") {
        return;
    }
    // A runs jobs; B has no workers: every job submitted to B runs on A.
    let runner = TestServer::start_with(|c| c.workers = 1).await;
    let url = runner.state.config.database_url.clone();
    let mut config = paracal::http::Config::new(url);
    config.demo = false;
    config.workers = 0;
    let front = TestServer::start_config(config, tempfile::tempdir().unwrap()).await;
    assert_ne!(runner.state.jobs.server, front.state.jobs.server);

    let id = front.create_campaign("shared").await;
    assert_eq!(
        front.upload(id, &campaign_csv("1", 3, 5)).await.status(),
        201
    );
    let r = front
        .submit(
            id,
            json!({"kind": "select_poses", "count": 15, "candidates": 4000}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let events = read_events(
        &front.client,
        &front.url(&format!("/api/jobs/{job}/events")),
    )
    .await;
    let (last, end, _) = events.last().unwrap();
    assert_eq!(last, "end");
    assert_eq!(end["status"], "done", "{end}");
    // B re-reads a job on its own only every 5 s; a change seen sooner came as A's NOTIFY.
    let running: Vec<f64> = events
        .iter()
        .filter(|(n, j, _)| n == "progress" && j["status"] == "running")
        .map(|(_, _, at)| *at)
        .collect();
    assert!(
        running.first().is_some_and(|at| *at < 4.5),
        "B's stream saw the job running only at {running:?} s: {events:?}"
    );
    let (_, row) = front.get(&format!("/api/jobs/{job}")).await;
    assert_eq!(row["status"], "done");

    // A cancel asked of B stops the job A runs.
    let r = front
        .submit(
            id,
            json!({"kind": "select_poses", "count": 15, "candidates": 100000}),
        )
        .await;
    let slow = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    super::common::wait_status(
        &front.client,
        &front.base,
        slow,
        "running",
        Duration::from_secs(30),
    )
    .await;
    let asked = Instant::now();
    let r = front
        .client
        .post(front.url(&format!("/api/jobs/{slow}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let done = front.wait_job(slow, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "cancelled", "{done}");
    eprintln!(
        "cancel through the other server: cancelled after {:.2} s",
        asked.elapsed().as_secs_f64()
    );
    runner.state.begin_shutdown();
    front.state.begin_shutdown();
}

/// What the clients of the load test did and were told.
#[derive(Default)]
struct Ledger {
    /// (campaign, measurement set, rows) of every upload answered 201
    uploads: Vec<(i64, i64, u64)>,
    /// every job answered 202
    jobs: Vec<i64>,
    /// seconds, per kind of request answered
    latencies: Vec<(&'static str, f64)>,
    /// requests that got no answer (the killed server)
    refused: u64,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// One client: creates a campaign, uploads a file to it, submits a job, reads the job; over
/// and over, on servers `bases` in turn, moving on when one does not answer.
/// Sends one request of the load test: its latency under `kind` and its JSON when the server
/// answers (with `status`), a refusal counted when it does not (the killed server).
async fn timed_send(
    ledger: &Mutex<Ledger>,
    kind: &'static str,
    request: reqwest::RequestBuilder,
    status: u16,
) -> Option<Value> {
    let t = Instant::now();
    let Ok(r) = request.send().await else {
        ledger.lock().unwrap().refused += 1;
        return None;
    };
    assert_eq!(r.status(), status, "{kind}");
    // A server killed between the status line and the body: an answer not received.
    let Ok(body) = r.json::<Value>().await else {
        ledger.lock().unwrap().refused += 1;
        return None;
    };
    ledger
        .lock()
        .unwrap()
        .latencies
        .push((kind, t.elapsed().as_secs_f64()));
    Some(body)
}

async fn client_loop(
    k: usize,
    bases: Vec<String>,
    stop: Arc<AtomicBool>,
    ledger: Arc<Mutex<Ledger>>,
) {
    let http = client();
    let mut round = 0usize;
    while !stop.load(Ordering::SeqCst) {
        let base = &bases[(k + round) % bases.len()];
        round += 1;
        let create = http
            .post(format!("{base}/api/campaigns"))
            .json(&json!({"name": format!("load {k}-{round}")}));
        let Some(c) = timed_send(&ledger, "create campaign", create, 201).await else {
            continue;
        };
        let campaign = c["id"].as_i64().unwrap();
        let upload = http
            .post(format!("{base}/api/campaigns/{campaign}/measurements"))
            .header("content-type", "text/csv")
            .body(campaign_csv("1", (k * 1000 + round) as u64, 3));
        let Some(u) = timed_send(&ledger, "upload", upload, 201).await else {
            continue;
        };
        let set = u["measurement_set"].as_i64().unwrap();
        ledger.lock().unwrap().uploads.push((campaign, set, 30));
        // Mostly quick identifications; every eighth a pose selection of about a second, so
        // that jobs are running when a server dies.
        let body = if round.is_multiple_of(8) {
            json!({"kind": "select_poses", "count": 15, "candidates": 2000})
        } else {
            json!({"kind": "identify"})
        };
        let submit = http
            .post(format!("{base}/api/campaigns/{campaign}/jobs"))
            .json(&body);
        let Some(j) = timed_send(&ledger, "submit job", submit, 202).await else {
            continue;
        };
        let job = j["id"].as_i64().unwrap();
        ledger.lock().unwrap().jobs.push(job);
        let read = http.get(format!("{base}/api/jobs/{job}"));
        timed_send(&ledger, "read job", read, 200).await;
        // A lab's pace, not a flood: the 2-core test machine must finish the jobs too.
        tokio::time::sleep(Duration::from_millis(1000)).await;
    }
}

/// Issue 18's acceptance: two servers on one database, 20 clients for 60 s uploading and
/// submitting through both, one server killed with SIGKILL halfway. No upload lost, no job
/// run twice, every job of the killed server finished by the other; the latencies printed.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_servers_under_load_and_one_killed_lose_nothing() {
    if !postgres_only("two_servers_under_load_and_one_killed_lose_nothing") {
        return;
    }
    let _quiet = super::common::QUIET.lock().await;
    let seconds: f64 = std::env::var("PARACAL_LOAD_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let (_dir, url) = super::common::temp_db();
    let args = ["--workers", "2", "--no-demo", "--job-timeout-s", "3"];
    let doomed = ChildServer::spawn(&url, &args);
    let survivor = ChildServer::spawn(&url, &args);
    let doomed_pid = doomed.child.id();
    let survivor_pid = survivor.child.id();
    let bases = vec![doomed.base.clone(), survivor.base.clone()];

    let stop = Arc::new(AtomicBool::new(false));
    let ledger = Arc::new(Mutex::new(Ledger::default()));
    let clients: Vec<_> = (0..20)
        .map(|k| tokio::spawn(client_loop(k, bases.clone(), stop.clone(), ledger.clone())))
        .collect();
    tokio::time::sleep(Duration::from_secs_f64(seconds / 2.0)).await;

    // Jobs of several seconds, one per worker of the two servers, so that the one about to
    // die is running one when it dies (the clients' jobs take milliseconds).
    let db = paracal::http::db::connect(&url, 2).await.unwrap();
    let worker_of = |pid: u32| format!("%-{pid}-%");
    let (campaign, _, _) = ledger.lock().unwrap().uploads[0];
    for _ in 0..4 {
        let r = client()
            .post(format!("{}/api/campaigns/{campaign}/jobs", survivor.base))
            .json(&json!({"kind": "select_poses", "count": 15, "candidates": 20000}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202);
        let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
        ledger.lock().unwrap().jobs.push(job);
    }
    let t = Instant::now();
    loop {
        let (n,): (i64,) = sqlx::query_as(
            "SELECT COUNT(*) FROM jobs WHERE status = 'running' AND worker LIKE $1
             AND params LIKE '%20000%'",
        )
        .bind(worker_of(doomed_pid))
        .fetch_one(&db)
        .await
        .unwrap();
        if n > 0 {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no slow job on the doomed server"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // SIGKILL: no shutdown code runs. The jobs it was running still name it.
    doomed.kill();
    let orphans: Vec<(i64,)> =
        sqlx::query_as("SELECT id FROM jobs WHERE status = 'running' AND worker LIKE $1")
            .bind(worker_of(doomed_pid))
            .fetch_all(&db)
            .await
            .unwrap();
    let orphans: Vec<i64> = orphans.into_iter().map(|(id,)| id).collect();
    tokio::time::sleep(Duration::from_secs_f64(seconds / 2.0)).await;
    stop.store(true, Ordering::SeqCst);
    for c in clients {
        c.await.unwrap();
    }

    let ledger = Arc::try_unwrap(ledger).ok().unwrap().into_inner().unwrap();
    let http = client();
    // Every job answered 202 is stored. A stored job may lack its answer: the killed server
    // committed it and died before the response reached the client (at most one such
    // request per client). Such a job is the killed server's too and must be finished.
    let stored: Vec<(i64,)> = sqlx::query_as("SELECT id FROM jobs ORDER BY id")
        .fetch_all(&db)
        .await
        .unwrap();
    let stored: std::collections::BTreeSet<i64> = stored.into_iter().map(|(id,)| id).collect();
    for job in &ledger.jobs {
        assert!(
            stored.contains(job),
            "job {job} was answered 202 and is not stored"
        );
    }
    let unanswered = stored.len() - ledger.jobs.len();
    assert!(
        unanswered <= 20,
        "{unanswered} jobs stored without an answer, more than the 20 clients had in flight"
    );
    for &job in &stored {
        let done = wait_job(&http, &survivor.base, job, Duration::from_secs(600)).await;
        assert_eq!(done["status"], "done", "job {job}: {done}");
    }
    // No upload lost: every set answered 201 is there, with its rows.
    for (campaign, set, rows) in &ledger.uploads {
        let (status, info) = get_json(
            &http,
            &format!("{}/api/measurement_sets/{set}", survivor.base),
        )
        .await;
        assert_eq!(status, 200, "set {set}");
        assert_eq!(info["campaign_id"], *campaign);
        assert_eq!(info["rows"], *rows, "set {set}");
    }
    // No job run twice: one result each; a second start only for the killed server's jobs,
    // and those finished by the survivor.
    let rows: Vec<(i64, i64, String, i64)> = sqlx::query_as(
        "SELECT j.id, j.attempts, COALESCE(j.worker, ''),
            (SELECT COUNT(*) FROM results r WHERE r.job_id = j.id)
         FROM jobs j ORDER BY j.id",
    )
    .fetch_all(&db)
    .await
    .unwrap();
    assert_eq!(rows.len(), stored.len(), "the jobs stored");
    for (id, attempts, worker, results) in &rows {
        assert_eq!(*results, 1, "job {id}: {results} results");
        if orphans.contains(id) {
            assert_eq!(*attempts, 2, "job {id} of the killed server");
            assert!(
                worker.contains(&format!("-{survivor_pid}-")),
                "job {id}: {worker}"
            );
        } else {
            assert_eq!(*attempts, 1, "job {id} ran once ({worker})");
        }
    }
    db.close().await;

    let mut by_kind: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    for (kind, s) in &ledger.latencies {
        by_kind.entry(kind).or_default().push(*s);
    }
    eprintln!(
        "load: {seconds} s, 20 clients, 2 servers on PostgreSQL, one killed at {:.0} s: {} \
         uploads, {} jobs ({} running on the killed server, finished by the other; {} stored \
         by it without an answer, finished too), {} requests refused by the killed server",
        seconds / 2.0,
        ledger.uploads.len(),
        ledger.jobs.len(),
        orphans.len(),
        unanswered,
        ledger.refused
    );
    for (kind, mut v) in by_kind {
        v.sort_by(f64::total_cmp);
        eprintln!(
            "  {kind:16} n = {:5}  p50 = {:7.1} ms  p99 = {:7.1} ms",
            v.len(),
            quantile(&v, 0.5) * 1e3,
            quantile(&v, 0.99) * 1e3
        );
    }
    assert!(
        ledger.uploads.len() >= 40,
        "the load ran: {}",
        ledger.uploads.len()
    );
    assert!(
        !orphans.is_empty(),
        "a job was running on the killed server"
    );
}

/// A job whose row no longer names this server (another took it after this one fell
/// silent) is stopped here, its result is not stored, and the sweep queues it again; it then
/// runs to one result. On both engines: one server plays the silent one.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_taken_from_a_silent_server_keeps_none_of_its_late_result() {
    let s = TestServer::start_with(|c| {
        c.workers = 1;
        c.job_timeout = Duration::from_secs(2);
    })
    .await;
    let id = s.create_campaign("taken").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 5, 5)).await.status(), 201);
    let r = s
        .submit(
            id,
            json!({"kind": "select_poses", "count": 15, "candidates": 20000}),
        )
        .await;
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    super::common::wait_status(&s.client, &s.base, job, "running", Duration::from_secs(30)).await;
    // As a server that was silent finds it: another server took the job and is alive.
    sqlx::query(
        "UPDATE jobs SET worker = 'other-1-00000000', heartbeat_at = '2999-01-01T00:00:00.000Z'
         WHERE id = $1 AND status = 'running'",
    )
    .bind(job)
    .execute(&s.state.db)
    .await
    .unwrap();
    // This server stops its run at its next heartbeat and stores nothing of it.
    let t = Instant::now();
    while !s.state.jobs.running_here().is_empty() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "the run was not stopped"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let row: (String, Option<String>, i64) = sqlx::query_as(
        "SELECT status, worker, (SELECT COUNT(*) FROM results WHERE job_id = $1)
         FROM jobs WHERE id = $1",
    )
    .bind(job)
    .fetch_one(&s.state.db)
    .await
    .unwrap();
    assert_eq!(
        row,
        ("running".into(), Some("other-1-00000000".into()), 0),
        "the other server's job is left to it"
    );
    // The other server falls silent too: the sweep queues the job again, and it runs here.
    sqlx::query("UPDATE jobs SET heartbeat_at = '2000-01-01T00:00:00.000Z' WHERE id = $1")
        .bind(job)
        .execute(&s.state.db)
        .await
        .unwrap();
    let done = s.wait_job(job, Duration::from_secs(300)).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(
        done["attempts"], 2,
        "stopped, queued again, run again: {done}"
    );
    let (results, worker): (i64, Option<String>) = sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM results WHERE job_id = $1), worker FROM jobs WHERE id = $1",
    )
    .bind(job)
    .fetch_one(&s.state.db)
    .await
    .unwrap();
    assert_eq!(results, 1);
    assert_eq!(worker.as_deref(), Some(s.state.jobs.server.as_str()));
    s.state.begin_shutdown();
}
