//! Kill the server process during a job: after a restart the job is queued again and
//! finishes, the queued job behind it runs, and every campaign and measurement is intact. A
//! job interrupted at each of its starts is failed instead, and a cancelled one stays
//! cancelled.

use std::time::Duration;

use serde_json::{json, Value};

use super::common::{campaign_csv, client, get_json, temp_db, wait_job, wait_status, ChildServer};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_during_a_job_then_restarted() {
    let (_dir, db) = temp_db();
    let http = client();
    // A short job timeout: on PostgreSQL a job is lost when its heartbeat stops, not when a
    // server starts (another server may be running it).
    let server = ChildServer::spawn(
        &db,
        &["--workers", "1", "--no-demo", "--job-timeout-s", "2"],
    );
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

    // Seconds of work: running when the process dies, and done soon after the restart.
    let r = http
        .post(format!("{base}/api/campaigns/{id}/jobs"))
        .json(&json!({"kind": "select_poses", "count": 15, "candidates": 20000}))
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

    let server = ChildServer::spawn(&db, &["--workers", "1", "--job-timeout-s", "2"]);
    let base = server.base.clone();
    assert_ne!(base, "");
    // The interrupted job runs again from the start and finishes; the one behind it too.
    let again = wait_job(&http, &base, slow, Duration::from_secs(300)).await;
    assert_eq!(again["status"], "done", "{again}");
    assert!(again["result"].is_object(), "{again}");
    assert_eq!(
        again["attempts"], 2,
        "started once before the kill, once after"
    );
    let done = wait_job(&http, &base, queued, Duration::from_secs(120)).await;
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

    // A job found running after its third start is failed, not run a fourth time; one whose
    // cancel was asked is cancelled. (Set up in the database as a dying server leaves it.)
    {
        let pool = paracal::http::db::connect(&db, 2).await.unwrap();
        for (job, attempts, cancel) in [(slow, 3, 0), (queued, 1, 1)] {
            sqlx::query(
                "UPDATE jobs SET status = 'running', attempts = $1, cancel_requested = $2
                 WHERE id = $3",
            )
            .bind(attempts)
            .bind(cancel)
            .bind(job)
            .execute(&pool)
            .await
            .unwrap();
        }
        pool.close().await;
    }
    let server = ChildServer::spawn(&db, &["--workers", "1", "--job-timeout-s", "2"]);
    let base = server.base.clone();
    // At once on SQLite; within the job timeout on PostgreSQL.
    let job = wait_status(&http, &base, slow, "failed", Duration::from_secs(30)).await;
    assert!(
        job["error"]
            .as_str()
            .unwrap()
            .starts_with(paracal::http::runner::INTERRUPTED),
        "{job}"
    );
    let job = wait_status(&http, &base, queued, "cancelled", Duration::from_secs(30)).await;
    assert_eq!(job["status"], "cancelled", "{job}");
    drop(server);
}
