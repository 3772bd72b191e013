//! Bad input gets the right 4xx in the API's error shape, and the row counts of every table
//! before and after prove that nothing was written.

use std::time::Duration;

use serde_json::{json, Value};

use super::common::{campaign_csv, TestServer};

const HEADER: &str = "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm";
const GOOD: &str = "1,P01,1,identification,-40,130,35,226.8,-187.9,627.9";

fn file(rows: &[&str]) -> String {
    let mut s = HEADER.to_string();
    for r in rows {
        s.push('\n');
        s.push_str(r);
    }
    s.push('\n');
    s
}

/// Checks the error shape and returns the body.
async fn expect_error(r: reqwest::Response, status: u16, what: &str) -> Value {
    assert_eq!(r.status().as_u16(), status, "{what}");
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("application/json"),
        "{what}: JSON error"
    );
    let body: Value = r.json().await.unwrap();
    assert!(
        body["error"].as_str().is_some_and(|e| !e.is_empty()),
        "{what}: {body}"
    );
    assert!(body["details"].is_array(), "{what}: {body}");
    body
}

/// One case per rule of DATA.md: the status, the line and the column of the error.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_data_rule_is_a_422_with_line_and_column() {
    let s = TestServer::start().await;
    let id = s.create_campaign("rules").await;
    let cases: Vec<(&str, String, usize, &str)> = vec![
        (
            "number not finite",
            file(&[GOOD, "1,P02,1,identification,-40,130,35,nan,-187.9,627.9"]),
            3,
            "x_mm",
        ),
        (
            "not a number",
            file(&["1,P01,1,identification,-40,abc,35,226.8,-187.9,627.9"]),
            2,
            "phi1_deg",
        ),
        (
            "angle beyond 360",
            file(&["1,P01,1,identification,-40,130,361,226.8,-187.9,627.9"]),
            2,
            "phi4_deg",
        ),
        (
            "position beyond 5 m",
            file(&["1,P01,1,identification,-40,130,35,5000.1,-187.9,627.9"]),
            2,
            "x_mm",
        ),
        (
            "required column missing",
            "arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm\n1,P01,identification,0,0,0,1,2\n"
                .to_string(),
            1,
            "z_mm",
        ),
        (
            "same (arm, pose, cycle) twice",
            file(&[GOOD, "1,P01,1,identification,-41,131,36,226.8,-187.9,627.9"]),
            3,
            "pose",
        ),
        (
            "role outside its set",
            file(&["1,P01,1,calibration,-40,130,35,226.8,-187.9,627.9"]),
            2,
            "role",
        ),
        (
            "dir outside its set",
            format!("{HEADER},dir_phi0\n{GOOD},2\n"),
            2,
            "dir_phi0",
        ),
    ];
    for (what, body, line, column) in cases {
        let before = s.counts().await;
        let e = expect_error(s.upload(id, &body).await, 422, what).await;
        let d = e["details"].as_array().unwrap();
        assert!(
            d.iter().any(|d| d["line"] == line && d["column"] == column),
            "{what}: expected line {line}, column {column}: {e}"
        );
        assert_eq!(s.counts().await, before, "{what}: something was stored");
    }
    // Structural problems: at least the error and a message.
    for (what, body) in [
        ("header alone", format!("{HEADER}\n")),
        ("wrong delimiter", file(&[GOOD]).replace(',', ";")),
        ("only blank lines", "\n\n\n".to_string()),
    ] {
        let before = s.counts().await;
        let e = expect_error(s.upload(id, &body).await, 422, what).await;
        assert!(!e["details"].as_array().unwrap().is_empty(), "{what}: {e}");
        assert_eq!(s.counts().await, before, "{what}");
    }
    // Every problem of a file is listed, not just the first.
    let many: Vec<String> = (0..30)
        .map(|k| format!("1,P{k},1,identification,999,130,35,226.8,-187.9,627.9"))
        .collect();
    let many: Vec<&str> = many.iter().map(String::as_str).collect();
    let e = expect_error(s.upload(id, &file(&many)).await, 422, "30 bad rows").await;
    assert_eq!(e["details"].as_array().unwrap().len(), 30);
    assert_eq!(s.counts().await["measurements"], 0);
}

/// A BOM, CRLF line ends and quoted fields are accepted; extra columns are kept.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bom_crlf_quotes_and_extra_columns_are_accepted() {
    let s = TestServer::start().await;
    let id = s.create_campaign("variants").await;
    let text = format!(
        "\u{feff}{HEADER},operator\r\n\"1\",\"P01\",1,identification,-40,130,35,226.8,-187.9,627.9,\"Doe, J.\"\r\n"
    );
    let r = s.upload(id, &text).await;
    assert_eq!(r.status(), 201);
    let up: Value = r.json().await.unwrap();
    assert_eq!(up["extra_columns"], json!(["operator"]));
    let set = up["measurement_set"].as_i64().unwrap();
    let (_, rows) = s.get(&format!("/api/measurement_sets/{set}")).await;
    assert_eq!(rows["measurements"][0]["extra"]["operator"], "Doe, J.");
    assert_eq!(rows["measurements"][0]["pose"], "P01");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bodies_that_are_not_csv_files() {
    let s = TestServer::start().await;
    let id = s.create_campaign("bodies").await;
    let url = s.url(&format!("/api/campaigns/{id}/measurements"));
    let before = s.counts().await;

    let r = s.upload(id, "").await;
    expect_error(r, 400, "empty body").await;

    let garbage: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let r = s
        .client
        .post(&url)
        .header("content-type", "text/csv")
        .body(garbage)
        .send()
        .await
        .unwrap();
    let e = expect_error(r, 400, "binary garbage").await;
    assert!(e["details"][0]["line"].is_number(), "{e}");

    let r = s
        .client
        .post(&url)
        .header("content-type", "application/json")
        .body(file(&[GOOD]))
        .send()
        .await
        .unwrap();
    expect_error(r, 415, "wrong content type").await;
    let r = s
        .client
        .post(&url)
        .body(file(&[GOOD]))
        .send()
        .await
        .unwrap();
    expect_error(r, 415, "no content type").await;
    let r = s
        .client
        .post(&url)
        .header("content-type", "text/csv; charset=latin1")
        .body(file(&[GOOD]))
        .send()
        .await
        .unwrap();
    expect_error(r, 415, "not UTF-8 by its charset").await;

    // 50 MB against the default 20 MB limit: refused before it is read.
    let big = vec![b'1'; 50 << 20];
    let r = s
        .client
        .post(&url)
        .header("content-type", "text/csv")
        .body(big)
        .send()
        .await
        .unwrap();
    let e = expect_error(r, 413, "50 MB body").await;
    assert!(e["error"].as_str().unwrap().contains("20 MB"), "{e}");

    // A multipart form without a file.
    let form = reqwest::multipart::Form::new().text("note", "no file here");
    let r = s.client.post(&url).multipart(form).send().await.unwrap();
    expect_error(r, 400, "form without file").await;

    assert_eq!(s.counts().await, before);
}

/// A body without a length (chunked) that grows past the limit is cut off with a 413 too.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streamed_body_over_the_limit_and_row_limit() {
    let s = TestServer::start_with(|c| {
        c.max_body_bytes = 1 << 20;
        c.max_rows = 100;
    })
    .await;
    let id = s.create_campaign("limits").await;
    let before = s.counts().await;
    let chunks: Vec<Result<Vec<u8>, std::io::Error>> =
        (0..40).map(|_| Ok(vec![b'1'; 64 << 10])).collect();
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/measurements")))
        .header("content-type", "text/csv")
        .body(reqwest::Body::wrap_stream(futures_util::stream::iter(
            chunks,
        )))
        .send()
        .await
        .unwrap();
    expect_error(r, 413, "streamed 2.5 MB against 1 MB").await;

    let csv = campaign_csv("1", 1, 30); // 165 rows
    let e = expect_error(s.upload(id, &csv).await, 413, "row limit").await;
    assert!(e["error"].as_str().unwrap().contains("165 rows"), "{e}");
    assert_eq!(s.counts().await, before);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_ids_are_404() {
    let s = TestServer::start().await;
    let before = s.counts().await;
    for path in [
        "/api/campaigns/999",
        "/api/campaigns/999/history",
        "/api/jobs/999",
        "/api/jobs/999/events",
        "/api/measurement_sets/999",
        "/api/measurement_sets/999/raw",
    ] {
        let r = s.client.get(s.url(path)).send().await.unwrap();
        expect_error(r, 404, path).await;
    }
    let r = s.upload(999, &file(&[GOOD])).await;
    expect_error(r, 404, "upload to no campaign").await;
    let r = s.submit(999, json!({"kind": "identify"})).await;
    expect_error(r, 404, "job on no campaign").await;
    for path in ["/api/jobs/999/cancel"] {
        let r = s.client.post(s.url(path)).send().await.unwrap();
        expect_error(r, 404, path).await;
    }
    for path in ["/api/campaigns/999", "/api/measurement_sets/999"] {
        let r = s.client.delete(s.url(path)).send().await.unwrap();
        expect_error(r, 404, path).await;
    }
    let r = s
        .client
        .put(s.url("/api/campaigns/999/arms/1"))
        .json(&json!({"model": "hybrid"}))
        .send()
        .await
        .unwrap();
    expect_error(r, 404, "arm of no campaign").await;
    // Not an id at all, and not a route.
    let r = s.client.get(s.url("/api/jobs/abc")).send().await.unwrap();
    let e = expect_error(r, 400, "id that is not a number").await;
    assert_eq!(e["error"], "bad path: 'abc' is not an id (a whole number)");
    let r = s.client.get(s.url("/api/nothing")).send().await.unwrap();
    expect_error(r, 404, "unknown route").await;
    let r = s
        .client
        .patch(s.url("/api/campaigns"))
        .send()
        .await
        .unwrap();
    expect_error(r, 405, "wrong method").await;
    assert_eq!(s.counts().await, before);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_job_requests_are_422() {
    let s = TestServer::start().await;
    let empty = s.create_campaign("no data yet").await;
    let id = s.create_campaign("jobs").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 1, 2)).await.status(), 201);
    let before = s.counts().await;
    let cases = [
        (json!({"kind": "fly"}), "unknown kind 'fly'"),
        (json!({"kind": "diagnose", "folds": 1}), "folds"),
        (
            json!({"kind": "diagnose", "only": ["backlash_ph1"]}),
            "only: unknown effect 'backlash_ph1'",
        ),
        (json!({"kind": "gravity_map", "grid": 0}), "grid"),
        (json!({"arm": "1"}), "kind: missing"),
        (json!({"kind": 3}), "kind: must be a string"),
        (
            json!({"kind": "identify", "model": "abb99"}),
            "unknown model 'abb99'",
        ),
        (json!({"kind": "identify", "residual": "l3"}), "residual"),
        (json!({"kind": "identify", "level": 4}), "level"),
        (json!({"kind": "identify", "fix": "dl1,nope"}), "nope"),
        (
            json!({"kind": "identify", "modle": "hybrid"}),
            "unknown parameter(s) modle",
        ),
        (json!({"kind": "identify", "arm": "2"}), "no arm '2'"),
        (json!({"kind": "identify", "level": "two"}), "level"),
        (
            json!({"kind": "select_poses", "candidates": 0}),
            "candidates",
        ),
        (
            json!({"kind": "select_poses", "min_distance_mm": -1}),
            "min_distance_mm",
        ),
        (
            json!({"kind": "select_poses", "select": 3}),
            "unknown parameter(s) select",
        ),
    ];
    for (body, needle) in cases {
        let e = expect_error(s.submit(id, body.clone()).await, 422, &body.to_string()).await;
        let msg = e["error"].as_str().unwrap();
        assert!(msg.contains(needle), "{body}: {msg}");
        if needle.contains("kind '")
            || needle.contains("not available")
            || needle == "kind: missing"
        {
            assert!(
                msg.contains("identify, diagnose, evaluate, observability, select_poses"),
                "{msg}"
            );
        }
    }
    let e = expect_error(
        s.submit(empty, json!({"kind": "identify"})).await,
        422,
        "identify without data",
    )
    .await;
    assert!(e["error"].as_str().unwrap().contains("upload a file first"));
    // Not JSON, wrong type, missing name.
    let url = s.url(&format!("/api/campaigns/{id}/jobs"));
    let r = s
        .client
        .post(&url)
        .header("content-type", "application/json")
        .body("{not json")
        .send()
        .await
        .unwrap();
    expect_error(r, 400, "not JSON").await;
    let r = s.client.post(&url).body("{}").send().await.unwrap();
    expect_error(r, 415, "JSON without content type").await;
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .json(&json!({"description": "no name"}))
        .send()
        .await
        .unwrap();
    expect_error(r, 422, "campaign without name").await;
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .json(&json!({"name": "   "}))
        .send()
        .await
        .unwrap();
    expect_error(r, 422, "blank name").await;
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .json(&json!({"name": "nul\u{0}byte"}))
        .send()
        .await
        .unwrap();
    let e = expect_error(r, 422, "a NUL in the name").await;
    assert!(
        e["error"].as_str().unwrap().contains("control characters"),
        "{e}"
    );
    assert_eq!(s.counts().await, before);
}

/// A second file may not repeat rows the campaign has, nor bring other joint columns; a set
/// a job used cannot be deleted, nor a finished job cancelled.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn conflicts_with_stored_data_are_409() {
    let s = TestServer::start().await;
    let id = s.create_campaign("two files").await;
    let first = campaign_csv("1", 1, 2);
    let r = s.upload(id, &first).await;
    assert_eq!(r.status(), 201);
    let set1 = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    let before = s.counts().await;

    // The same rows again, even in another file: every clash listed.
    let e = expect_error(s.upload(id, &first).await, 409, "same rows twice").await;
    assert_eq!(e["details"].as_array().unwrap().len(), 25);
    assert_eq!(e["details"][0]["line"], 2);
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/measurements?dry_run=true")))
        .header("content-type", "text/csv")
        .body(first.clone())
        .send()
        .await
        .unwrap();
    expect_error(r, 409, "dry run sees the clash").await;
    // A serial robot's file in a PARAGRIP campaign.
    let serial = "arm,pose,role,q1_deg,q2_deg,x_mm,y_mm,z_mm\nur,P1,identification,1,2,3,4,5\n";
    expect_error(s.upload(id, serial).await, 409, "other joint layout").await;
    assert_eq!(s.counts().await, before);

    // Another arm in a second file is fine, and the job reads both files.
    let r = s.upload(id, &campaign_csv("2", 5, 2)).await;
    assert_eq!(r.status(), 201);
    let set2 = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    let e = expect_error(
        s.submit(id, json!({"kind": "identify"})).await,
        422,
        "two arms, none chosen",
    )
    .await;
    assert!(e["error"].as_str().unwrap().contains("several arms"));
    let r = s.submit(id, json!({"kind": "identify", "arm": 2})).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["result"]["arm"], "2");
    assert_eq!(done["measurement_sets"], json!([set1, set2]));

    let before = s.counts().await;
    let r = s
        .client
        .delete(s.url(&format!("/api/measurement_sets/{set1}?purge=true")))
        .send()
        .await
        .unwrap();
    let e = expect_error(r, 409, "purge a used set").await;
    assert!(e["error"].as_str().unwrap().contains(&job.to_string()));
    let r = s
        .client
        .post(s.url(&format!("/api/jobs/{job}/cancel")))
        .send()
        .await
        .unwrap();
    expect_error(r, 409, "cancel a finished job").await;
    assert_eq!(s.counts().await, before);

    // An unused set can be purged; purging the campaign removes everything but the audit
    // log's entries.
    let other = s.create_campaign("scratch").await;
    let r = s.upload(other, &first).await;
    let scratch = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    let r = s
        .client
        .delete(s.url(&format!("/api/measurement_sets/{scratch}?purge=true")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}?purge=true")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let after = s.counts().await;
    assert_eq!(after["audit_log"], 2);
    assert_eq!(after["campaigns"], 1);
    assert_eq!(after["measurements"], 0);
    assert_eq!(after["jobs"], 0);
    assert_eq!(after["results"], 0);
    assert_eq!(after["arms"], 0);
}
