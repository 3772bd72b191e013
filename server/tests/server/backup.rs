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

    let live = format!("sqlite://{}", s.dir.path().join("paracal.db").display());
    let copy = s.dir.path().join("backup.db");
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
    let restored_url = format!("sqlite://{}", s.dir.path().join("restored.db").display());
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
    assert!(
        !s.dir.path().join("restored.db").exists(),
        "nothing written"
    );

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
