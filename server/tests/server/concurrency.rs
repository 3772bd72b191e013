//! 20 uploads and 20 jobs at once all complete, and reads are answered meanwhile; jobs can
//! be cancelled queued or running.

use std::time::{Duration, Instant};

use serde_json::{json, Value};

use super::common::{campaign_csv, wait_job, wait_status, TestServer};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_uploads_and_twenty_jobs_at_once() {
    let s = TestServer::start().await;
    // Ten campaigns get one file each; one campaign gets ten files (arms a1..a10) at once,
    // so the uploads also contend for the same campaign's rows.
    let mut targets = Vec::new();
    for k in 0..10 {
        targets.push((s.create_campaign(&format!("c{k}")).await, "1".to_string()));
    }
    let shared = s.create_campaign("shared").await;
    for k in 1..=10 {
        targets.push((shared, format!("a{k}")));
    }
    let files: Vec<(i64, String)> = targets
        .iter()
        .enumerate()
        .map(|(k, (c, arm))| (*c, campaign_csv(arm, k as u64 + 1, 5)))
        .collect();

    // A reader polls the list and the jobs throughout.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (client, base, stop) = (s.client.clone(), s.base.clone(), stop.clone());
        tokio::spawn(async move {
            let mut latencies = Vec::new();
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                for path in ["/api/campaigns", "/api/jobs?limit=50"] {
                    let t = Instant::now();
                    let r = client.get(format!("{base}{path}")).send().await.unwrap();
                    assert_eq!(r.status(), 200);
                    let _: Value = r.json().await.unwrap();
                    latencies.push(t.elapsed());
                }
            }
            latencies
        })
    };

    let uploads = files.iter().map(|(c, csv)| s.upload(*c, csv));
    let results = futures_util::future::join_all(uploads).await;
    for r in results {
        assert_eq!(r.status(), 201);
    }
    assert_eq!(s.counts().await["measurements"], 20 * 40);

    let jobs = targets
        .iter()
        .map(|(c, arm)| s.submit(*c, json!({"kind": "identify", "arm": arm})));
    let mut ids = Vec::new();
    for r in futures_util::future::join_all(jobs).await {
        assert_eq!(r.status(), 202);
        ids.push(r.json::<Value>().await.unwrap()["id"].as_i64().unwrap());
    }
    let waits = ids
        .iter()
        .map(|id| wait_job(&s.client, &s.base, *id, Duration::from_secs(120)));
    for job in futures_util::future::join_all(waits).await {
        assert_eq!(job["status"], "done", "{job}");
        assert!(job["result"]["identification"]["rms_mm"].as_f64().unwrap() < 0.1);
    }
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let latencies = reader.await.unwrap();
    assert!(
        latencies.len() >= 10,
        "only {} reads answered",
        latencies.len()
    );
    let worst = latencies.iter().max().unwrap();
    assert!(*worst < Duration::from_secs(2), "a read took {worst:?}");

    let (_, c) = s.get(&format!("/api/campaigns/{shared}")).await;
    assert_eq!(c["arms"].as_array().unwrap().len(), 10);
    assert_eq!(c["measurement_sets"].as_array().unwrap().len(), 10);
    assert_eq!(c["job_counts"]["done"], 10);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_a_queued_job_and_a_running_one() {
    let s = TestServer::start_with(|c| c.workers = 1).await;
    let id = s.create_campaign("cancel").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 1, 2)).await.status(), 201);
    // A pose selection from many candidates keeps the only worker busy for a few seconds:
    // 60,000 candidates, twice the 30,000 that took 1.7 s from the release CLI. The kinematics
    // crate is optimised in the test profile too, so the 700 candidates this test had in
    // debug builds took 0.05 s, and the job could end between "running" and the cancel
    // (409 on the PostgreSQL pass of CI). It stops at its next progress point once cancelled.
    let candidates = 60_000;
    let r = s
        .submit(
            id,
            json!({"kind": "select_poses", "count": 15, "candidates": candidates}),
        )
        .await;
    let slow = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let r = s.submit(id, json!({"kind": "identify"})).await;
    let queued = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    wait_status(&s.client, &s.base, slow, "running", Duration::from_secs(30)).await;

    // While jobs are queued or running, the campaign cannot be deleted.
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 409);

    let r = s
        .client
        .post(s.url(&format!("/api/jobs/{queued}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let j: Value = r.json().await.unwrap();
    assert_eq!(
        j["status"], "cancelled",
        "a queued job is cancelled at once"
    );

    let r = s
        .client
        .post(s.url(&format!("/api/jobs/{slow}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let j: Value = r.json().await.unwrap();
    assert_eq!(j["cancel_requested"], true);
    let end = wait_job(&s.client, &s.base, slow, Duration::from_secs(120)).await;
    assert_eq!(end["status"], "cancelled", "{end}");
    assert!(end["result"].is_null(), "a cancelled job keeps no result");
    assert_eq!(s.counts().await["results"], 0);
    let (_, q) = s.get(&format!("/api/jobs/{queued}")).await;
    assert_eq!(
        q["status"], "cancelled",
        "the cancelled queued job never ran"
    );
    assert!(q["started_at"].is_null());
}

/// A diagnosis is cancelled between any two candidate fits, not only at its progress
/// points: cancelled while its candidates are being fitted, it stops within a second.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_diagnosis_cancelled_while_fitting_candidates_stops_within_a_second() {
    let _quiet = super::common::QUIET.lock().await;
    use kinematics::campaign::write_campaign;
    use kinematics::paragrip::Workspace;
    use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
    let s = TestServer::start().await;
    let id = s.create_campaign("long diagnosis").await;
    // 1000 poses with directions: a diagnosis of about 3.6 s (debug build, measured).
    let model = kinematics::model_by_name("hybrid").unwrap();
    let truth = thesis_arm1("hybrid", model.parameters()).unwrap();
    let poses = Workspace::default()
        .random_deg(1000, 7)
        .iter()
        .map(|q| q.to_vec())
        .collect();
    let mut spec = SimulationSpec::paragrip(poses, 7);
    spec.random_directions = true;
    spec.reference_cycles = 3;
    let csv = write_campaign(&simulate(model.as_ref(), &truth.si(), &spec).unwrap());
    assert_eq!(s.upload(id, &csv).await.status(), 201);
    let r = s.submit(id, json!({"kind": "diagnose"})).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    // Cancelled once the candidates are being fitted (the job's last progress point before
    // the end).
    cancel_and_time(&s, job, "candidate effects", "diagnosis").await;
}

/// A Monte Carlo study of the self-calibration is cancelled between any two trials.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_selfcal_study_cancelled_while_running_trials_stops_within_a_second() {
    let _quiet = super::common::QUIET.lock().await;
    let s = TestServer::start().await;
    let id = s.create_campaign("long study").await;
    // The most trials a study takes: minutes, far more than the test waits.
    let r = s
        .submit(id, json!({"kind": "selfcal_simulate", "trials": 100000}))
        .await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    cancel_and_time(&s, job, "trials", "self-calibration study").await;
}

/// A stiffness study is cancelled between any two poses (through the runner), not only when
/// it reports a chunk's progress.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gravity_map_cancelled_while_solving_poses_stops_within_a_second() {
    let _quiet = super::common::QUIET.lock().await;
    let s = TestServer::start().await;
    let id = s.create_campaign("long map").await;
    // The finest grid a job takes: hundreds of thousands of poses, minutes of work.
    let r = s
        .submit(id, json!({"kind": "gravity_map", "grid": 101}))
        .await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    cancel_and_time(&s, job, "gravity map: pose", "gravity map").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stiffness_identification_cancelled_while_fitting_stops_within_a_second() {
    let _quiet = super::common::QUIET.lock().await;
    let s = TestServer::start().await;
    let id = s.create_campaign("long fit").await;
    // Four hundred load tests over the workspace, five values and leave-one-out fits: each
    // evaluation of R solves four hundred poses, so one fit alone takes many seconds.
    let tests: Vec<Value> = (0..400)
        .map(|i| {
            let k = f64::from(i % 60);
            let axis = ["x", "y", "z"][i as usize % 3];
            json!({"joints_deg": [-40.0 + 1.3 * k, 70.0 + 0.8 * k, -10.0 + 0.6 * k],
                   "at": "tcp", "force_n": [10.0, 5.0, -20.0 - 0.2 * k],
                   "axis": axis, "measured_mm": 0.3 + 0.001 * f64::from(i)})
        })
        .collect();
    let r = s
        .submit(
            id,
            json!({"kind": "stiffness_identify", "cases": tests, "iterations": 100000,
                   "cross_validate": true}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    cancel_and_time(
        &s,
        job,
        "identifying the stiffness values",
        "stiffness identification",
    )
    .await;
}

/// Waits until the running job's message contains `needle`, lets it work 300 ms more,
/// cancels it, and asserts it is `cancelled` within a second of the request.
async fn cancel_and_time(s: &TestServer, job: i64, needle: &str, what: &str) {
    let t0 = Instant::now();
    loop {
        let (_, j) = s.get(&format!("/api/jobs/{job}")).await;
        if j["status"] == "running" && j["message"].as_str().is_some_and(|m| m.contains(needle)) {
            break;
        }
        assert_ne!(
            j["status"], "done",
            "the {what} ended before it could be cancelled"
        );
        assert!(t0.elapsed() < Duration::from_secs(60), "{j}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let asked = Instant::now();
    let r = s
        .client
        .post(s.url(&format!("/api/jobs/{job}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let end = wait_status(
        &s.client,
        &s.base,
        job,
        "cancelled",
        Duration::from_secs(30),
    )
    .await;
    let took = asked.elapsed();
    eprintln!("{what} stopped {took:?} after the cancel");
    assert_eq!(end["status"], "cancelled", "{end}");
    assert!(
        took < Duration::from_secs(1),
        "the {what} took {took:?} to stop after the cancel"
    );
}
