//! Kill the server process during a job: after a restart the job is failed with the reason,
//! the queued job behind it runs, and every campaign and measurement is intact.

use std::time::Duration;

use serde_json::{json, Value};

use super::common::{campaign_csv, client, get_json, temp_db, wait_job, wait_status, ChildServer};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_during_a_job_then_restarted() {
    let (_dir, db) = temp_db();
    let http = client();
    let server = ChildServer::spawn(&db, &["--workers", "1", "--no-demo"]);
    let base = server.base.clone();

    let r = http
        .post(format!("{base}/api/campaigns"))
        .json(&json!({"name": "survives"}))
        .send()
        .await
        .unwrap();
    let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let csv = campaign_csv("1", 9, 30);
    let r = http
        .post(format!("{base}/api/campaigns/{id}/measurements"))
        .header("content-type", "text/csv")
        .body(csv.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let set = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    let (_, before) = get_json(&http, &format!("{base}/api/measurement_sets/{set}")).await;

    // Minutes of work for a debug build: certainly running when the process dies.
    let r = http
        .post(format!("{base}/api/campaigns/{id}/jobs"))
        .json(&json!({"kind": "select_poses", "count": 15, "candidates": 100000}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let slow = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let r = http
        .post(format!("{base}/api/campaigns/{id}/jobs"))
        .json(&json!({"kind": "identify"}))
        .send()
        .await
        .unwrap();
    let queued = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    wait_status(&http, &base, slow, "running", Duration::from_secs(30)).await;
    server.kill();

    let server = ChildServer::spawn(&db, &["--workers", "1"]);
    let base = server.base.clone();
    assert_ne!(base, "");
    let (_, job) = get_json(&http, &format!("{base}/api/jobs/{slow}")).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert_eq!(job["error"], paracal::http::runner::INTERRUPTED);
    assert!(job["finished_at"].is_string());
    // The job that was waiting is not lost: it runs now.
    let done = wait_job(&http, &base, queued, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "done", "{done}");

    // Nothing else was lost, and the demo was not added to a database that has campaigns.
    let (_, list) = get_json(&http, &format!("{base}/api/campaigns")).await;
    assert_eq!(list.as_array().unwrap().len(), 1);
    assert_eq!(list[0]["row_count"], 165);
    let (_, after) = get_json(&http, &format!("{base}/api/measurement_sets/{set}")).await;
    assert_eq!(after, before);
    let raw = http
        .get(format!("{base}/api/measurement_sets/{set}/raw"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(raw, csv);
    drop(server);
}
