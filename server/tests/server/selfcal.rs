//! Self-calibration through the API: a simulated self-calibration table is uploaded, the
//! `selfcal_identify` and `selfcal_simulate` jobs run, and their results equal the command
//! line's `--json` for the same input.

use std::process::Command;
use std::time::Duration;

use serde_json::{json, Value};

use super::common::{paracal, TestServer};

fn without_elapsed(mut v: Value) -> Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("elapsed_ms");
    }
    v
}

async fn run_job(s: &TestServer, campaign: i64, body: Value) -> Value {
    let r = s.submit(campaign, body).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "done", "{done}");
    done
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn selfcal_jobs_equal_the_command_line() {
    let s = TestServer::start().await;
    let dir = s.dir.path();
    let poses = dir.join("poses.csv");
    let truth = dir.join("truth.json");
    let system = dir.join("system.json");
    paracal(&["selfcal", "system", "--out", system.to_str().unwrap()]);
    paracal(&[
        "selfcal",
        "simulate",
        "--trials",
        "0",
        "--seed",
        "5",
        "--poses-out",
        poses.to_str().unwrap(),
        "--truth-out",
        truth.to_str().unwrap(),
    ]);
    let csv = std::fs::read_to_string(&poses).unwrap();
    let system_json: Value =
        serde_json::from_str(&std::fs::read_to_string(&system).unwrap()).unwrap();

    let id = s.create_campaign("handling system").await;
    // a dry run previews the table, the upload stores it
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/measurements?dry_run=true")))
        .header("content-type", "text/csv")
        .body(csv.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let preview: Value = r.json().await.unwrap();
    assert_eq!(preview["layout"], "selfcal");
    assert_eq!(preview["rows"], 36);
    let r = s.upload(id, &csv).await;
    assert_eq!(r.status(), 201);
    let up: Value = r.json().await.unwrap();
    assert_eq!(up["layout"], "selfcal");
    assert_eq!(up["arms"], json!(["1", "2", "3"]));
    let set = up["measurement_set"].as_i64().unwrap();
    let (status, rows) = s.get(&format!("/api/measurement_sets/{set}")).await;
    assert_eq!(status, 200);
    assert_eq!(rows["measurements"].as_array().unwrap().len(), 36);
    assert_eq!(rows["measurements"][0]["pose"], "O01");

    // identify: the job with the system as a parameter, and the command line
    let done = run_job(
        &s,
        id,
        json!({"kind": "selfcal_identify", "system": system_json, "solver": "lm"}),
    )
    .await;
    assert_eq!(done["measurement_sets"], json!([set]));
    let cli: Value = serde_json::from_slice(&paracal(&[
        "selfcal",
        "identify",
        "--json",
        "--system",
        system.to_str().unwrap(),
        poses.to_str().unwrap(),
    ]))
    .unwrap();
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli.clone()),
        "the server's result differs from `paracal selfcal identify --json`"
    );
    // and it found the truth of the simulated set to within its uncertainty
    let truth: Value = serde_json::from_str(&std::fs::read_to_string(&truth).unwrap()).unwrap();
    for (arm, t) in cli["arms"]
        .as_array()
        .unwrap()
        .iter()
        .zip(truth["arms"].as_array().unwrap())
    {
        for c in 0..2 {
            let d = arm["surface_mm"][c].as_f64().unwrap() - t["surface_mm"][c].as_f64().unwrap();
            let sd = arm["surface_sd_mm"][c].as_f64().unwrap();
            assert!(
                d.abs() < 5.0 * sd.max(0.05),
                "arm {}: {d} mm, sd {sd}",
                arm["arm"]
            );
        }
    }
    // the built-in system is the default
    let done_default = run_job(&s, id, json!({"kind": "selfcal_identify"})).await;
    assert_eq!(
        without_elapsed(done_default["result"].clone()),
        without_elapsed(cli)
    );

    // simulate: a short study, job against command line
    let done = run_job(
        &s,
        id,
        json!({"kind": "selfcal_simulate", "trials": 40, "seed": 3, "arms": 4}),
    )
    .await;
    let cli: Value = serde_json::from_slice(&paracal(&[
        "selfcal", "simulate", "--json", "--trials", "40", "--seed", "3", "--arms", "4",
    ]))
    .unwrap();
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli.clone()),
        "the server's result differs from `paracal selfcal simulate --json`"
    );
    assert_eq!(cli["arms"], 4);
    assert_eq!(
        cli["samples"]["after_ap_mean_mm"].as_array().unwrap().len(),
        40
    );
    assert!(cli["accuracy"]["after"]["ap_mean_mm"].as_f64().unwrap() > 0.0);

    // bad parameters are refused at submission, naming the field
    for (body, needle) in [
        (json!({"kind": "selfcal_simulate", "trials": 0}), "trials"),
        (
            json!({"kind": "selfcal_simulate", "pose_set": "best"}),
            "pose_set",
        ),
        (
            json!({"kind": "selfcal_identify", "solver": "gd"}),
            "solver",
        ),
        (
            json!({"kind": "selfcal_identify", "system": {"name": 1}}),
            "system",
        ),
        (json!({"kind": "selfcal_identify", "set": 999}), "set"),
        (json!({"kind": "selfcal_identify", "sytem": {}}), "sytem"),
    ] {
        let r = s.submit(id, body.clone()).await;
        assert_eq!(r.status(), 422, "{body}");
        let e: Value = r.json().await.unwrap();
        assert!(e.to_string().contains(needle), "{body}: {e}");
    }
    // a broken self-calibration table is refused with its line
    let bad = csv.replacen("O01,1,", "O01,1,x", 1);
    let r = s.upload(id, &bad).await;
    assert_eq!(r.status(), 422);
    let e: Value = r.json().await.unwrap();
    assert!(e.to_string().contains("phi0_deg"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn selfcal_identify_without_a_table_fails_with_the_reason() {
    let s = TestServer::start().await;
    let id = s.create_campaign("arm only").await;
    let r = s.upload(id, &super::common::campaign_csv("1", 3, 2)).await;
    assert_eq!(r.status(), 201);
    let r = s.submit(id, json!({"kind": "selfcal_identify"})).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "failed", "{done}");
    assert!(
        done.to_string().contains("no self-calibration table"),
        "{done}"
    );
    // and the arm identification still reads the campaign
    let r = s
        .submit(
            id,
            json!({"kind": "identify", "arm": "1", "model": "serial"}),
        )
        .await;
    assert_eq!(r.status(), 202);
}

#[test]
fn the_command_line_names_the_bad_field_or_line() {
    let dir = tempfile::tempdir().unwrap();
    let system = dir.path().join("system.json");
    let poses = dir.path().join("poses.csv");
    std::fs::write(&system, "{\n  \"name\": \"x\",\n  \"object\": 3\n}\n").unwrap();
    std::fs::write(
        &poses,
        "pose,arm,phi0_deg,phi1_deg,phi4_deg,alpha_r_deg\nO1,1,0,90,10,abc\n",
    )
    .unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (code, err) = run(&[
        "selfcal",
        "identify",
        "--system",
        system.to_str().unwrap(),
        poses.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("system.json") && err.contains("line 3"),
        "{err}"
    );
    let (code, err) = run(&["selfcal", "identify", poses.to_str().unwrap()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("line 2, column alpha_r_deg"), "{err}");
    let (code, err) = run(&["selfcal", "simulate", "--arm-sigma-mm", "0.3,x,0.2"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--arm-sigma-mm"), "{err}");
}

#[test]
fn the_study_does_not_depend_on_the_thread_count() {
    let study = |threads: &str| {
        let mut v: Value = serde_json::from_slice(&paracal(&[
            "selfcal",
            "simulate",
            "--json",
            "--trials",
            "60",
            "--seed",
            "9",
            "--threads",
            threads,
        ]))
        .unwrap();
        v.as_object_mut().unwrap().remove("elapsed_ms");
        v
    };
    let one = study("1");
    assert_eq!(one, study("2"));
    assert_eq!(
        one["samples"]["grasp_deviation_mm"]
            .as_array()
            .unwrap()
            .len(),
        60
    );
}
