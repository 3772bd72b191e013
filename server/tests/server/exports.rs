//! `GET /api/jobs/{id}/export/{format}` gives what `paracal export` gives on the job's
//! calibration, and refuses what has no calibration or no such format.

use serde_json::{json, Value};

use super::common::{campaign_csv, paracal, TestServer};
use super::workflows::ur5_campaign_csv;

async fn get_text(s: &TestServer, path: &str) -> (u16, String, reqwest::header::HeaderMap) {
    let r = s.client.get(s.url(path)).send().await.unwrap();
    let status = r.status().as_u16();
    let headers = r.headers().clone();
    (status, r.text().await.unwrap(), headers)
}

/// The export without the line naming its source (a job here, a file there).
fn body_of(text: &str) -> String {
    text.lines()
        .filter(|l| !l.contains("Paracal calibration from"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_jobs_exports_equal_the_command_lines() {
    let s = TestServer::start().await;
    let id = s.create_campaign("ur5 export").await;
    assert_eq!(s.upload(id, &ur5_campaign_csv()).await.status(), 201);
    let job = s
        .run_job(id, json!({"kind": "identify", "model": "ur5"}))
        .await;
    let job_id = job["id"].as_i64().unwrap();
    let calib = s.dir.path().join("calib.json");
    std::fs::write(&calib, job["result"].to_string()).unwrap();
    for (format, cli) in [
        ("urdf", vec!["export", "urdf"]),
        ("ur-kinematics", vec!["export", "ur-kinematics"]),
        ("table-csv", vec!["export", "table", "--format", "csv"]),
    ] {
        let (status, text, headers) =
            get_text(&s, &format!("/api/jobs/{job_id}/export/{format}")).await;
        assert_eq!(status, 200, "{format}: {text}");
        assert!(
            text.contains(&format!("job {job_id} (identify) of campaign 'ur5 export'")),
            "{format} names its job: {text}"
        );
        let disposition = headers[reqwest::header::CONTENT_DISPOSITION]
            .to_str()
            .unwrap();
        assert!(
            disposition.contains(&format!("paracal-job-{job_id}-ur5")),
            "{disposition}"
        );
        let mut args = cli.clone();
        args.push(calib.to_str().unwrap());
        let here = String::from_utf8(paracal(&args)).unwrap();
        assert_eq!(
            body_of(&text),
            body_of(&here),
            "{format}: API and CLI differ"
        );
    }
    let (status, text, _) = get_text(&s, &format!("/api/jobs/{job_id}/export/table-json")).await;
    assert_eq!(status, 200);
    let v: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["model"], "ur5");
    assert_eq!(v["mdh"]["joints"].as_array().unwrap().len(), 6);

    // Refusals: no such format, no such job.
    let (status, text, _) = get_text(&s, &format!("/api/jobs/{job_id}/export/step")).await;
    assert_eq!(status, 404, "{text}");
    assert!(text.contains("urdf"), "the formats are listed: {text}");
    assert_eq!(get_text(&s, "/api/jobs/999/export/urdf").await.0, 404);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_paragrip_calibration_exports_as_a_table_and_observability_not_at_all() {
    let s = TestServer::start().await;
    let id = s.create_campaign("arm").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 11, 5)).await.status(), 201);
    let job = s
        .run_job(id, json!({"kind": "identify", "model": "hybrid"}))
        .await;
    let job_id = job["id"].as_i64().unwrap();
    let (status, text, _) = get_text(&s, &format!("/api/jobs/{job_id}/export/urdf")).await;
    assert_eq!(status, 422, "{text}");
    assert!(text.contains("serial robot"), "{text}");
    let (status, text, _) = get_text(&s, &format!("/api/jobs/{job_id}/export/table")).await;
    assert_eq!(status, 200, "{text}");
    assert!(text.contains("\ndphi0,deg,"), "{text}");

    let obs = s.run_job(id, json!({"kind": "observability"})).await;
    let (status, text, _) = get_text(
        &s,
        &format!("/api/jobs/{}/export/urdf", obs["id"].as_i64().unwrap()),
    )
    .await;
    assert_eq!(status, 404, "{text}");
    assert!(text.contains("identify or diagnose"), "{text}");
}
