//! Create a campaign, upload, identify, poll to done: the result is the command line's.

use std::process::Command;
use std::time::Duration;

use futures_util::StreamExt;
use serde_json::{json, Value};

use super::common::{campaign_csv, paracal_json, read_listening, temp_db, TestServer};

/// Every field of the CLI's `identify --json` except the timing.
fn without_elapsed(mut v: Value) -> Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("elapsed_ms");
    }
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn whole_path_result_equals_the_command_line() {
    let s = TestServer::start().await;
    let csv = campaign_csv("1", 7, 30);
    let id = s.create_campaign("arm 1, March").await;

    let r = s.upload(id, &csv).await;
    assert_eq!(r.status(), 201);
    let up: Value = r.json().await.unwrap();
    assert_eq!(up["rows"], 165);
    assert_eq!(up["arms"], json!(["1"]));
    let set = up["measurement_set"].as_i64().unwrap();

    let r = s
        .submit(
            id,
            json!({"kind": "identify", "arm": "1", "model": "hybrid", "level": 2, "residual": "l2"}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["measurement_sets"], json!([set]));
    assert!(done["result"]["elapsed_ms"].as_f64().unwrap() > 0.0);

    // The same file through the built binary's command line.
    let file = s.dir.path().join("campaign.csv");
    std::fs::write(&file, &csv).unwrap();
    let cli = paracal_json(&[
        "identify",
        "--json",
        "--model",
        "hybrid",
        "--level",
        "2",
        "--residual",
        "l2",
        "--arm",
        "1",
        file.to_str().unwrap(),
    ]);
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli),
        "the server's result differs from `paracal identify --json`"
    );

    // The file is kept verbatim, and its rows are in the database.
    let raw = s
        .client
        .get(s.url(&format!("/api/measurement_sets/{set}/raw")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(raw, csv);
    let (status, rows) = s
        .get(&format!("/api/measurement_sets/{set}?limit=1000"))
        .await;
    assert_eq!(status, 200);
    let rows = rows["measurements"].as_array().unwrap().clone();
    assert_eq!(rows.len(), 165);
    assert_eq!(rows[0]["pose"], "P01");
    assert_eq!(rows[0]["role"], "identification");
    assert!(rows[0]["phi1_deg"].is_number() && rows[0]["x_mm"].is_number());
    assert_eq!(rows[164]["role"], "reference");

    // The campaign and its history.
    let (_, c) = s.get(&format!("/api/campaigns/{id}")).await;
    assert_eq!(c["row_count"], 165);
    assert_eq!(c["arms"][0]["label"], "1");
    assert_eq!(c["arms"][0]["identification_rows"], 15);
    assert_eq!(c["arms"][0]["reference_rows"], 150);
    assert_eq!(c["measurement_sets"][0]["id"], set);
    assert!(c["measurement_sets"][0].get("raw").is_none());
    assert_eq!(c["job_counts"]["done"], 1);
    let (_, h) = s.get(&format!("/api/campaigns/{id}/history")).await;
    let items = h["items"].as_array().unwrap();
    assert_eq!(items.len(), 2);
    assert_eq!(items[0]["type"], "job", "newest first: {h}");
    assert_eq!(items[0]["job"]["params"]["model"], "hybrid");
    assert_eq!(
        without_elapsed(items[0]["job"]["result"].clone()),
        without_elapsed(done["result"].clone())
    );
    assert_eq!(items[1]["type"], "measurement_set");
    assert_eq!(items[1]["by"], "anonymous");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multipart_upload_and_defaults_give_the_same_result() {
    let s = TestServer::start().await;
    let csv = campaign_csv("7", 3, 5);
    let id = s.create_campaign("browser upload").await;
    let form = reqwest::multipart::Form::new().part(
        "file",
        reqwest::multipart::Part::text(csv.clone())
            .file_name("arm7.csv")
            .mime_str("application/vnd.ms-excel")
            .unwrap(),
    );
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/measurements")))
        .header("x-user", "dana")
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let (_, c) = s.get(&format!("/api/campaigns/{id}")).await;
    assert_eq!(c["measurement_sets"][0]["filename"], "arm7.csv");
    assert_eq!(c["measurement_sets"][0]["uploaded_by"], "dana");

    // Only `kind`: arm (the only one), model (hybrid), level and residual are filled in.
    let r = s.submit(id, json!({"kind": "identify"})).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(
        done["params"],
        json!({"arm": "7", "model": "hybrid", "robot": null, "fix": [], "free": [],
               "effects": [], "level": 2, "residual": "l2", "seed": 1,
               "encoder_noise_deg": null})
    );
    assert_eq!(done["result"]["arm"], "7");
    assert_eq!(done["created_by"], "anonymous");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn progress_streams_as_server_sent_events() {
    let s = TestServer::start_with(|c| c.workers = 1).await;
    let id = s.create_campaign("events").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 1, 3)).await.status(), 201);
    let r = s.submit(id, json!({"kind": "identify"})).await;
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let r = s
        .client
        .get(s.url(&format!("/api/jobs/{job}/events")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/event-stream"));
    let mut body = r.bytes_stream();
    let mut text = String::new();
    let read = async {
        while let Some(chunk) = body.next().await {
            text.push_str(&String::from_utf8_lossy(&chunk.unwrap()));
        }
    };
    // The stream ends by itself after the last event.
    tokio::time::timeout(Duration::from_secs(60), read)
        .await
        .expect("the event stream did not end");
    let events: Vec<(String, Value)> = text
        .split("\n\n")
        .filter_map(|block| {
            let name = block
                .lines()
                .find_map(|l| l.strip_prefix("event: "))?
                .to_string();
            let data = block.lines().find_map(|l| l.strip_prefix("data: "))?;
            Some((name, serde_json::from_str(data).ok()?))
        })
        .collect();
    let (last_name, last) = events.last().expect("events");
    assert_eq!(last_name, "end");
    assert_eq!(last["status"], "done");
    assert_eq!(last["result"]["model"], "hybrid");
    assert!(events[..events.len() - 1]
        .iter()
        .all(|(n, j)| n == "progress" && j["result"].is_null()));
    let progress: Vec<f64> = events
        .iter()
        .map(|(_, j)| j["progress"].as_f64().unwrap())
        .collect();
    assert!(progress.windows(2).all(|w| w[0] <= w[1]), "{progress:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn validate_and_dry_run_preview_without_storing() {
    let s = TestServer::start().await;
    let id = s.create_campaign("preview").await;
    let csv = campaign_csv("1", 2, 2);
    let before = s.counts().await;
    for url in [
        "/api/validate".to_string(),
        format!("/api/campaigns/{id}/measurements?dry_run=true"),
    ] {
        let r = s
            .client
            .post(s.url(&url))
            .header("content-type", "text/csv; charset=utf-8")
            .body(csv.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{url}");
        let p: Value = r.json().await.unwrap();
        assert_eq!(p["rows"], 25);
        assert_eq!(p["arms"], json!(["1"]));
        assert_eq!(p["layout"], "paragrip");
        assert_eq!(p["stored"], false);
        assert_eq!(p["preview"].as_array().unwrap().len(), 20);
        assert_eq!(p["preview"][0]["line"], 2);
        assert_eq!(p["arm_counts"][0]["reference_rows"], 10);
    }
    let r = s
        .client
        .post(s.url("/api/validate"))
        .header("content-type", "text/csv")
        .body("arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm\n1,P1,oops,0,0,0,1,2\n")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let e: Value = r.json().await.unwrap();
    let details = e["details"].as_array().unwrap();
    assert!(details.iter().any(|d| d["column"] == "z_mm"), "{e}");
    assert!(details
        .iter()
        .any(|d| d["line"] == 2 && d["column"] == "role"));
    assert_eq!(s.counts().await, before);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn observability_and_select_poses_match_the_command_line() {
    let s = TestServer::start().await;
    let csv = campaign_csv("1", 4, 1);
    let id = s.create_campaign("poses").await;
    assert_eq!(s.upload(id, &csv).await.status(), 201);
    let r = s
        .submit(
            id,
            json!({"kind": "select_poses", "count": 12, "candidates": 60, "min_distance_mm": 40}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "done", "{done}");
    let result = done["result"].clone();
    assert_eq!(
        result["proposed"]["poses_deg"].as_array().unwrap().len(),
        12
    );

    let file = s.dir.path().join("poses.csv");
    std::fs::write(&file, &csv).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args([
            "observability",
            "--json",
            "--select",
            "12",
            "--candidates",
            "60",
        ])
        .args(["--min-distance-mm", "40"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut cli: Value = serde_json::from_slice(&out.stdout).unwrap();
    // Only the name of the source differs: a file path there, the campaign here.
    assert_eq!(result["source"], format!("campaign {id} (poses)"));
    cli["source"] = result["source"].clone();
    assert_eq!(result, cli);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn demo_campaign_on_an_empty_database_only() {
    let dir = tempfile::tempdir().unwrap();
    let url = super::engine::new_database(dir.path());
    let s = TestServer::start_config(paracal::http::Config::new(url.clone()), dir).await;
    let (_, list) = s.get("/api/campaigns").await;
    let list = list.as_array().unwrap().clone();
    assert_eq!(list.len(), 2);
    let named = |name: &str| {
        list.iter()
            .find(|c| c["name"] == name)
            .unwrap_or_else(|| panic!("no campaign {name}"))
            .clone()
    };
    let first = named(paracal::http::demo::DEMO_NAME);
    let second = named(paracal::http::demo::DEMO_SECOND_SETUP);
    assert_eq!(first["row_count"], 165);
    assert_eq!(second["row_count"], 165);
    let (_, jobs) = s.get(&format!("/api/jobs?campaign={}", first["id"])).await;
    let jobs = jobs.as_array().unwrap().clone();
    assert_eq!(jobs.len(), paracal::http::demo::demo_jobs().len());
    for job in &jobs {
        let done = s
            .wait_job(job["id"].as_i64().unwrap(), Duration::from_secs(120))
            .await;
        assert_eq!(done["status"], "done", "{done}");
        if done["kind"] == "identify" {
            assert!(done["result"]["reference"]["ap_mean_mm"].as_f64().unwrap() < 0.1);
        }
    }
    // Once the first identification is done, the second setup's evaluation is queued and
    // runs: the calibration with the base frame re-registered beats the nominal model there.
    let t0 = std::time::Instant::now();
    let evaluate = loop {
        let (_, j) = s.get(&format!("/api/jobs?campaign={}", second["id"])).await;
        if let Some(e) = j.as_array().unwrap().first() {
            break e.clone();
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "no evaluate job");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let done = s
        .wait_job(evaluate["id"].as_i64().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["kind"], "evaluate");
    assert_eq!(done["params"]["calibration"], jobs.last().unwrap()["id"]);
    let r = &done["result"];
    assert_eq!(r["rebase"]["parameters"].as_array().unwrap().len(), 6);
    let after = r["reference"]["ap_mean_mm"].as_f64().unwrap();
    let before = r["nominal"]["reference"]["ap_mean_mm"].as_f64().unwrap();
    eprintln!(
        "demo, second setup: reference AP mean {before:.4} mm nominal, {after:.4} mm \
         calibrated (base frame re-registered on both)"
    );
    assert!(
        after < 0.1 && after < before / 5.0,
        "AP {before} -> {after}"
    );
    // A second start on the same database adds nothing.
    let again = paracal::http::AppState::new(paracal::http::Config::new(url))
        .await
        .unwrap();
    let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM campaigns")
        .fetch_one(&again.db)
        .await
        .unwrap();
    assert_eq!(n, 2);
}

/// `paracal` with no subcommand serves, configured by the environment, and creates the
/// database file.
#[test]
fn no_subcommand_serves_with_the_environment() {
    let (_dir, url) = temp_db();
    let mut child = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .env("PARACAL_BIND", "127.0.0.1:0")
        .env("PARACAL_DATABASE_URL", &url)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let base = read_listening(&mut child);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (status, list) = rt.block_on(super::common::get_json(
        &super::common::client(),
        &format!("{base}/api/campaigns"),
    ));
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(status, 200);
    assert!(
        list.as_array()
            .unwrap()
            .iter()
            .any(|c| c["name"] == paracal::http::demo::DEMO_NAME),
        "{list}"
    );
    if let Some(file) = url.strip_prefix("sqlite://") {
        assert!(
            std::path::Path::new(file).exists(),
            "the database file is made"
        );
    }
}

/// The campaign list is cached between writes: every kind of write shows at once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn campaign_list_follows_every_write() {
    let s = TestServer::start().await;
    let list = || async { s.get("/api/campaigns").await.1 };
    assert_eq!(list().await, json!([]));
    let id = s.create_campaign("first").await;
    assert_eq!(list().await[0]["name"], "first");
    let r = s
        .client
        .put(s.url(&format!("/api/campaigns/{id}")))
        .json(&json!({"name": "renamed"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(list().await[0]["name"], "renamed");
    let r = s.upload(id, &campaign_csv("4", 1, 1)).await;
    let set = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    let l = list().await;
    assert_eq!(
        (l[0]["row_count"].clone(), l[0]["arms"].clone()),
        (json!(20), json!(["4"]))
    );
    let r = s.submit(id, json!({"kind": "identify"})).await;
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    assert_eq!(list().await[0]["job_count"], 1);
    s.wait_job(job, Duration::from_secs(60)).await;
    let other = s.create_campaign("second").await;
    let r = s.upload(other, &campaign_csv("5", 1, 1)).await;
    let other_set = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    assert_eq!(list().await[0]["row_count"], 20);
    let r = s
        .client
        .delete(s.url(&format!("/api/measurement_sets/{other_set}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    assert_eq!(list().await[0]["row_count"], 0);
    assert_eq!(list().await[0]["arms"], json!([]));
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let l = list().await;
    assert_eq!(l.as_array().unwrap().len(), 1);
    assert_eq!(l[0]["id"], other);
    let _ = set;
}

#[tokio::test]
async fn diagnose_job_equals_the_command_line() {
    let s = TestServer::start().await;
    let id = s.create_campaign("diagnose").await;
    // A campaign with backlash on phi1 in the truth, simulated by the CLI.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("backlash.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args([
            "simulate",
            "--poses",
            "40",
            "--directions",
            "--seconds-per-measurement",
            "60",
        ])
        .args([
            "--effects",
            "backlash_phi1",
            "--set",
            "backlash_phi1.b=0.04",
            "--seed",
            "3",
        ])
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(s.upload(id, &text).await.status(), 201);
    let job = s
        .submit(
            id,
            json!({"kind": "diagnose", "arm": "1", "model": "hybrid"}),
        )
        .await;
    assert_eq!(job.status(), 202);
    let job: Value = job.json().await.unwrap();
    let done = s
        .wait_job(job["id"].as_i64().unwrap(), Duration::from_secs(120))
        .await;
    assert_eq!(done["status"], "done", "{done}");
    let cli = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args(["diagnose", "--json", "--model", "hybrid"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(cli.status.success());
    let mut cli: Value = serde_json::from_slice(&cli.stdout).unwrap();
    let mut api = done["result"].clone();
    cli["elapsed_ms"] = json!(0);
    api["elapsed_ms"] = json!(0);
    assert_eq!(api, cli);
    assert_eq!(api["effects"], json!(["backlash_phi1"]));
}
