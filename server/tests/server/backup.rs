//! `paracal backup` while the server runs, `paracal restore` into a new database: a server
//! on the restored file has the same campaigns, measurements and job results; what would
//! lose data is refused.

use std::process::Command;
use std::time::Duration;

use serde_json::{json, Value};

use super::common::{campaign_csv, TestServer};
use paracal::http::{AppState, Config};

fn paracal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args(args)
        .output()
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_backup_made_while_serving_restores_the_same_history() {
    let s = TestServer::start().await;
    let id = s.create_campaign("kept").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 11, 5)).await.status(), 201);
    let r = s.submit(id, json!({"kind": "identify"})).await;
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "done");

    let live = s.state.config.database_url.clone();
    let copy = s.dir.path().join("backup.dump");
    let out = paracal(&[
        "backup",
        "--database",
        &live,
        "--out",
        copy.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["tables"]["results"], 1);
    assert_eq!(
        report["tables"]["measurements"],
        s.counts().await["measurements"]
    );

    // Never over an existing file, never into the running server's database.
    let again = paracal(&[
        "backup",
        "--database",
        &live,
        "--out",
        copy.to_str().unwrap(),
    ]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("never overwrites"));
    let into_live = paracal(&["restore", "--database", &live, copy.to_str().unwrap()]);
    assert_eq!(into_live.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&into_live.stderr).contains("in use"));
    let not_db = s.dir.path().join("notes.txt");
    std::fs::write(&not_db, "not a database").unwrap();
    let restored_dir = tempfile::tempdir().unwrap();
    let restored_url = super::engine::new_database(restored_dir.path());
    let bad = paracal(&[
        "restore",
        "--database",
        &restored_url,
        not_db.to_str().unwrap(),
    ]);
    assert_eq!(
        bad.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    assert!(untouched(&restored_url).await, "nothing written");

    let ok = paracal(&[
        "restore",
        "--database",
        &restored_url,
        copy.to_str().unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let mut config = Config::new(restored_url);
    config.demo = false;
    let state = AppState::new(config).await.unwrap();
    let view = paracal::http::jobs::require_job(&state.db, job)
        .await
        .unwrap();
    assert_eq!(
        serde_json::to_value(&view).unwrap()["result"],
        done["result"],
        "the restored job's result"
    );
    let counts: std::collections::BTreeMap<String, i64> =
        paracal::http::db::table_counts(&state.db)
            .await
            .unwrap()
            .into_iter()
            .collect();
    assert_eq!(
        counts,
        s.counts().await,
        "the restored database has every row"
    );
}

/// True when the database at `url` was never written: no file (SQLite), no table
/// (PostgreSQL).
async fn untouched(url: &str) -> bool {
    match url.strip_prefix("sqlite://") {
        Some(file) => !std::path::Path::new(file).exists(),
        None => {
            let db = paracal::http::db::connect(url, 2).await.unwrap();
            let (n,): (i64,) = sqlx::query_as(
                "SELECT COUNT(*) FROM information_schema.tables
                 WHERE table_schema = current_schema()",
            )
            .fetch_one(&db)
            .await
            .unwrap();
            db.close().await;
            n == 0
        }
    }
}

/// Every row of every table, as text; the jobs table without the columns a running job
/// keeps changing.
async fn rows(db: &paracal::http::db::Db) -> std::collections::BTreeMap<String, Vec<String>> {
    let volatile = [
        "status",
        "progress",
        "message",
        "started_at",
        "finished_at",
        "error",
        "cancel_requested",
        "attempts",
        "worker",
        "heartbeat_at",
    ];
    super::common::table_rows(db, &volatile).await
}

/// Issue 18: a backup taken while a job runs, restored into a new database, has every row
/// of the live one (the running job's progress columns aside), and a server on it queues
/// that job again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_backup_taken_while_a_job_runs_restores_every_row() {
    let s = TestServer::start().await;
    let id = s.create_campaign("busy").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 12, 5)).await.status(), 201);
    let done = s.run_job(id, json!({"kind": "identify"})).await;
    assert_eq!(done["status"], "done");
    // Minutes of work for a debug build: running during the backup.
    let r = s
        .submit(
            id,
            json!({"kind": "select_poses", "count": 15, "candidates": 100000}),
        )
        .await;
    let slow = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    super::common::wait_status(&s.client, &s.base, slow, "running", Duration::from_secs(30)).await;

    let live = s.state.config.database_url.clone();
    let copy = s.dir.path().join("busy-backup.db");
    let out = paracal(&[
        "backup",
        "--database",
        &live,
        "--out",
        copy.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (_, job) = s.get(&format!("/api/jobs/{slow}")).await;
    assert_eq!(
        job["status"], "running",
        "the job ran through the backup: {job}"
    );
    let live_rows = rows(&s.state.db).await;
    let r = s
        .client
        .post(s.url(&format!("/api/jobs/{slow}/cancel")))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success());

    let restored_dir = tempfile::tempdir().unwrap();
    let restored = super::engine::new_database(restored_dir.path());
    let ok = paracal(&["restore", "--database", &restored, copy.to_str().unwrap()]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let pool = paracal::http::db::connect(&restored, 2).await.unwrap();
    let restored_rows = rows(&pool).await;
    assert_eq!(restored_rows.len(), live_rows.len());
    for (table, live) in &live_rows {
        assert_eq!(
            &restored_rows[table], live,
            "table {table} differs between the live database and its restored backup"
        );
    }
    // 15 identification poses and 5 reference poses x 5 cycles; one finished job's result.
    assert_eq!(live_rows["measurements"].len(), 40);
    assert_eq!(live_rows["results"].len(), 1);
    pool.close().await;

    // A server on the restored database takes the job up again (it was running).
    let mut config = Config::new(restored);
    config.demo = false;
    config.workers = 1;
    let state = AppState::new(config).await.unwrap();
    let view = paracal::http::jobs::require_job(&state.db, slow)
        .await
        .unwrap();
    assert!(
        matches!(view.status.as_str(), "queued" | "running"),
        "{}",
        view.status
    );
    state.begin_shutdown();
}
