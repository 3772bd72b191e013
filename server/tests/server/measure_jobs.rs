//! Issue 9 on the server: raw CMM files per campaign (`/api/campaigns/{id}/raw_files`) and
//! the preprocessing jobs `sphere_fit`, `register`, `reduce`, `drift`, whose results must be
//! exactly what `paracal measure ... --json` prints for the same files (the built binary is
//! run on the same text). Simulated files with fixed seeds and known truth.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use kinematics::campaign::parse_campaign;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};

use super::common::{campaign_csv, TestServer};

/// Normal noise by Box-Muller (the server's dev-dependencies have no rand_distr).
fn gauss(rng: &mut StdRng, sigma: f64) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn noisy(rng: &mut StdRng, p: Vector3<f64>, sigma: f64) -> Vector3<f64> {
    p + Vector3::new(gauss(rng, sigma), gauss(rng, sigma), gauss(rng, sigma))
}

/// The simulated cell: the camera -> robot transform (p_robot = R p_camera + t), the wrist
/// centre (camera frame) and the reference LED's drift.
pub struct Truth {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub tcp_camera: Vector3<f64>,
    pub drift_mm_per_h: [f64; 3],
}

pub fn truth() -> Truth {
    let r = Rotation3::from_euler_angles(0.05, -0.1, 0.6);
    Truth {
        rotation: *r.matrix(),
        translation: Vector3::new(1500.0, -800.0, 200.0),
        tcp_camera: Vector3::new(-1200.0, 2400.0, 650.0),
        drift_mm_per_h: [0.04 / 3.0, 0.01 / 3.0, 0.04 / 3.0],
    }
}

impl Truth {
    fn to_camera(&self, robot: Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * (robot - self.translation)
    }
}

/// Three adapter LEDs turned +-50 deg about the three wrist axes in turn (thesis Figure
/// 4-9), CMM noise 0.03 mm.
pub fn leds_csv(t: &Truth, seed: u64) -> String {
    let mut rng = StdRng::seed_from_u64(seed);
    let offsets = [
        Vector3::new(60.0, 10.0, 25.0),
        Vector3::new(-20.0, 70.0, 30.0),
        Vector3::new(15.0, -35.0, 75.0),
    ];
    let axes = [Vector3::z_axis(), Vector3::y_axis(), Vector3::x_axis()];
    let mut s = String::from("led,t_s,x_mm,y_mm,z_mm\n");
    let mut time = 0.0;
    for (k, v) in offsets.iter().enumerate() {
        for axis in &axes {
            for i in 0..=40 {
                let angle = (-50.0 + 100.0 * i as f64 / 40.0f64).to_radians();
                let p = noisy(
                    &mut rng,
                    t.tcp_camera + Rotation3::from_axis_angle(axis, angle) * v,
                    0.03,
                );
                s.push_str(&format!(
                    "{},{time:.2},{:.5},{:.5},{:.5}\n",
                    k + 1,
                    p.x,
                    p.y,
                    p.z
                ));
                time += 0.02;
            }
        }
    }
    s
}

/// Six reference marks on a frame (robot coordinates, not coplanar): the nominal frame JSON
/// and the probed marks in the camera frame, probe noise 0.01 mm.
pub fn marks_files(t: &Truth, seed: u64) -> (String, String) {
    let nominal = [
        [0.0, 0.0, 0.0],
        [1200.0, 0.0, 0.0],
        [1200.0, 900.0, 0.0],
        [0.0, 900.0, 0.0],
        [600.0, 450.0, 500.0],
        [300.0, 100.0, 250.0],
    ];
    let mut rng = StdRng::seed_from_u64(seed);
    let mut marks = String::from("mark,x_mm,y_mm,z_mm\n");
    let mut frame = Vec::new();
    for (i, p) in nominal.iter().enumerate() {
        let name = format!("M{}", i + 1);
        let c = noisy(&mut rng, t.to_camera(Vector3::from(*p)), 0.01);
        marks.push_str(&format!("{name},{:.5},{:.5},{:.5}\n", c.x, c.y, c.z));
        frame.push(json!({"mark": name, "position_mm": p}));
    }
    let frame = serde_json::to_string_pretty(&json!({"frame": "0", "marks": frame})).unwrap();
    (marks, frame)
}

/// A simulated PARAGRIP campaign (robot frame) as the camera saw it: every pose a burst of
/// 20 readings in the camera frame (noise of thesis Table 4-3), the 5th reading of every
/// third burst disturbed by 0.4 mm in x.
pub fn raw_bursts_csv(t: &Truth, seed: u64) -> String {
    let campaign = parse_campaign(&campaign_csv("1", seed, 1)).expect("simulated campaign");
    let mut rng = StdRng::seed_from_u64(seed + 100);
    let mut s =
        String::from("arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,sample\n");
    for (b, row) in campaign.rows.iter().enumerate() {
        let c = t.to_camera(Vector3::from(row.position_mm));
        let role = format!("{:?}", row.role).to_lowercase();
        for k in 0..20 {
            let mut p = c + Vector3::new(
                gauss(&mut rng, 0.014),
                gauss(&mut rng, 0.002),
                gauss(&mut rng, 0.004),
            );
            if b % 3 == 0 && k == 4 {
                p.x += 0.4;
            }
            s.push_str(&format!(
                "{},{},{},{role},{:.6},{:.6},{:.6},{:.5},{:.5},{:.5},{k}\n",
                row.arm,
                row.pose,
                row.cycle,
                row.joints_deg[0],
                row.joints_deg[1],
                row.joints_deg[2],
                p.x,
                p.y,
                p.z
            ));
        }
    }
    s
}

/// The reference LED every 10 s for 3 h (camera frame), drifting linearly in the robot
/// frame at the truth's rate.
pub fn reference_csv(t: &Truth, seed: u64) -> String {
    let mut rng = StdRng::seed_from_u64(seed);
    let start = Vector3::new(503.8688, 1.5751, 501.8868);
    let rate = Vector3::from(t.drift_mm_per_h);
    let mut s = String::from("t_s,x_mm,y_mm,z_mm\n");
    for i in 0..=1080 {
        let ts = 10.0 * i as f64;
        let robot = start + rate * (ts / 3600.0);
        let c = t.to_camera(robot)
            + Vector3::new(
                gauss(&mut rng, 0.014),
                gauss(&mut rng, 0.002),
                gauss(&mut rng, 0.004),
            );
        s.push_str(&format!("{ts:.1},{:.5},{:.5},{:.5}\n", c.x, c.y, c.z));
    }
    s
}

pub async fn upload_raw(
    s: &TestServer,
    campaign: i64,
    kind: &str,
    content_type: &str,
    text: &str,
) -> (u16, Value) {
    let r = s
        .client
        .post(s.url(&format!(
            "/api/campaigns/{campaign}/raw_files?kind={kind}&filename={kind}.txt"
        )))
        .header("content-type", content_type)
        .body(text.to_string())
        .send()
        .await
        .expect("upload");
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

async fn stored_id(s: &TestServer, campaign: i64, kind: &str, text: &str) -> i64 {
    let ct = if kind == "frame" {
        "application/json"
    } else {
        "text/csv"
    };
    let (status, body) = upload_raw(s, campaign, kind, ct, text).await;
    assert_eq!(status, 201, "{kind}: {body}");
    assert_eq!(body["kind"], kind);
    body["id"].as_i64().expect("id")
}

/// Runs a job to its end; the job JSON.
async fn run_job(s: &TestServer, campaign: i64, body: Value) -> Value {
    let r = s.submit(campaign, body.clone()).await;
    let status = r.status().as_u16();
    let submitted: Value = r.json().await.unwrap_or(Value::Null);
    assert_eq!(status, 202, "{body}: {submitted}");
    let job = s
        .wait_job(submitted["id"].as_i64().unwrap(), Duration::from_secs(120))
        .await;
    job
}

async fn result_of(s: &TestServer, campaign: i64, body: Value) -> Value {
    let job = run_job(s, campaign, body.clone()).await;
    assert_eq!(job["status"], "done", "{body}: {job}");
    job["result"].clone()
}

/// `paracal measure <args> --json`: its exit code and JSON.
fn cli(args: &[&str]) -> (i32, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .arg("measure")
        .args(args)
        .arg("--json")
        .output()
        .expect("run paracal measure");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let json = serde_json::from_str(&stdout).unwrap_or(Value::Null);
    (out.status.code().unwrap_or(-1), json, stderr)
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p.to_str().unwrap().to_string()
}

async fn unprocessable(s: &TestServer, campaign: i64, body: Value) -> String {
    let r = s.submit(campaign, body.clone()).await;
    let status = r.status().as_u16();
    let v: Value = r.json().await.unwrap_or(Value::Null);
    assert_eq!(status, 422, "{body}: {v}");
    v["error"].as_str().unwrap_or("").to_string()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn raw_files_are_stored_listed_read_and_deleted_and_a_bad_file_stores_nothing() {
    let s = TestServer::start().await;
    let c = s.create_campaign("raw files").await;
    let t = truth();
    let leds = leds_csv(&t, 1);
    let (marks, frame) = marks_files(&t, 2);

    let leds_id = stored_id(&s, c, "leds", &leds).await;
    let frame_id = stored_id(&s, c, "frame", &frame).await;
    // The marks as a multipart form, as the dashboard sends them.
    let form = reqwest::multipart::Form::new().part(
        "file",
        reqwest::multipart::Part::text(marks.clone())
            .file_name("marks.csv")
            .mime_str("text/csv")
            .unwrap(),
    );
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{c}/raw_files?kind=marks")))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let m: Value = r.json().await.unwrap();
    assert_eq!(m["filename"], "marks.csv");
    assert_eq!(m["records"], 6);
    let marks_id = m["id"].as_i64().unwrap();

    let (status, list) = s.get(&format!("/api/campaigns/{c}/raw_files")).await;
    assert_eq!(status, 200);
    let kinds: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["leds", "frame", "marks"]);
    assert_eq!(list[0]["records"], 3 * 3 * 41);
    assert_eq!(list[0]["size_bytes"], leds.len());
    assert!(list[0].get("text").is_none(), "the list carries no text");
    let (status, got) = s.get(&format!("/api/raw_files/{leds_id}")).await;
    assert_eq!(status, 200);
    assert_eq!(got["text"].as_str(), Some(leds.as_str()), "verbatim");
    let (_, got) = s.get(&format!("/api/raw_files/{frame_id}")).await;
    assert_eq!(got["text"].as_str(), Some(frame.as_str()));

    // Bad files: every problem with line and column, nothing stored.
    let before = s.counts().await;
    let bad_leds = "led,x_mm,y_mm,z_mm\n1,1.0,2.0,3.0\n1,\"1,5\",2.0,3.0\n2,1.0,abc,3.0\n";
    let (status, e) = upload_raw(&s, c, "leds", "text/csv", bad_leds).await;
    assert_eq!(status, 422, "{e}");
    let details = e["details"].as_array().unwrap();
    assert!(
        details
            .iter()
            .any(|d| d["line"] == 3 && d["column"] == "x_mm"),
        "{e}"
    );
    assert!(
        details
            .iter()
            .any(|d| d["line"] == 4 && d["column"] == "y_mm"),
        "{e}"
    );
    assert!(e["error"].as_str().unwrap().contains("nothing was stored"));
    let bad_frame = "{\"marks\": [\n  {\"mark\": \"M1\", \"position_mm\": [0, 0]}\n]}";
    let (status, e) = upload_raw(&s, c, "frame", "application/json", bad_frame).await;
    assert_eq!(status, 422, "{e}");
    assert_eq!(e["details"][0]["line"], 2, "{e}");
    assert!(e["details"][0]["column"].as_str().is_some(), "{e}");
    // The marks reader on a leds file: the missing columns are named.
    let (status, e) = upload_raw(&s, c, "marks", "text/csv", &leds).await;
    assert_eq!(status, 422, "{e}");
    assert!(
        e["details"]
            .as_array()
            .unwrap()
            .iter()
            .any(|d| d["column"] == "mark"),
        "{e}"
    );
    let (status, e) = upload_raw(&s, c, "bursts", "text/csv", &leds).await;
    assert_eq!(status, 422, "{e}");
    assert!(
        e["error"].as_str().unwrap().contains("leds, marks, raw"),
        "{e}"
    );
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{c}/raw_files")))
        .header("content-type", "text/csv")
        .body(leds.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let (status, _) = upload_raw(&s, 424242, "leds", "text/csv", &leds).await;
    assert_eq!(status, 404);
    let (status, _) = upload_raw(&s, c, "leds", "text/csv", "").await;
    assert_eq!(status, 400);
    assert_eq!(s.counts().await, before, "a rejected upload stored nothing");

    // Deleting: an unused file goes; one read by a job is kept (409).
    let done = result_of(
        &s,
        c,
        json!({"kind": "register", "marks": marks_id, "nominal": frame_id}),
    )
    .await;
    assert!(f(&done["rms_mm"]) < 0.05, "{done}");
    let r = s
        .client
        .delete(s.url(&format!("/api/raw_files/{marks_id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 409);
    assert!(r.text().await.unwrap().contains("job"));
    let r = s
        .client
        .delete(s.url(&format!("/api/raw_files/{leds_id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let (status, _) = s.get(&format!("/api/raw_files/{leds_id}")).await;
    assert_eq!(status, 404);
    // A measure job records its raw files and no measurement sets.
    let counts = s.counts().await;
    assert_eq!(counts["job_raw_inputs"], 2);
    assert_eq!(counts["job_inputs"], 0);
    // Purged, the campaign goes with everything.
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{c}?purge=true")))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    let counts = s.counts().await;
    assert_eq!(counts["raw_files"], 0);
    assert_eq!(counts["job_raw_inputs"], 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn measure_jobs_give_exactly_the_command_line_json() {
    let s = TestServer::start().await;
    let c = s.create_campaign("preprocessing").await;
    let t = truth();
    let dir = tempfile::tempdir().unwrap();
    let leds = leds_csv(&t, 11);
    let (marks, frame) = marks_files(&t, 12);
    let raw = raw_bursts_csv(&t, 13);
    let reference = reference_csv(&t, 14);
    let ids = [
        stored_id(&s, c, "leds", &leds).await,
        stored_id(&s, c, "marks", &marks).await,
        stored_id(&s, c, "frame", &frame).await,
        stored_id(&s, c, "raw", &raw).await,
        stored_id(&s, c, "reference", &reference).await,
    ];
    let [leds_id, marks_id, frame_id, raw_id, reference_id] = ids;
    let leds_p = write(dir.path(), "leds.csv", &leds);
    let marks_p = write(dir.path(), "marks.csv", &marks);
    let frame_p = write(dir.path(), "frame.json", &frame);
    let raw_p = write(dir.path(), "raw.csv", &raw);
    let reference_p = write(dir.path(), "reference.csv", &reference);
    let reg_p = dir.path().join("reg.json");
    let reg_p = reg_p.to_str().unwrap();

    // sphere_fit, with a non-default option.
    let job = result_of(
        &s,
        c,
        json!({"kind": "sphere_fit", "file": leds_id, "min_arc_deg": 120}),
    )
    .await;
    let (code, cli_json, err) = cli(&["sphere-fit", &leds_p, "--min-arc-deg", "120"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(job, cli_json, "sphere_fit job and CLI differ");
    let tcp: Vec<f64> = job["tcp_mm"].as_array().unwrap().iter().map(f).collect();
    let std: Vec<f64> = job["tcp_std_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    for a in 0..3 {
        let err = tcp[a] - t.tcp_camera[a];
        assert!(
            err.abs() < 5.0 * std[a] + 1e-6,
            "axis {a}: {err} (std {})",
            std[a]
        );
    }
    let leds_out = job["leds"].as_array().unwrap();
    assert_eq!(leds_out.len(), 3);
    for l in leds_out {
        assert_eq!(l["residuals_mm"].as_array().unwrap().len(), 123);
        for k in ["led", "center_mm", "radius_mm", "rms_mm", "arc_deg"] {
            assert!(l.get(k).is_some(), "{k}");
        }
    }
    // A 100 deg sweep covers less than 120: each LED is warned about.
    assert_eq!(
        job["warnings"].as_array().unwrap().len(),
        3,
        "{}",
        job["warnings"]
    );
    eprintln!(
        "sphere_fit: tcp {tcp:?} (truth {:?}), std {std:?}, rms {} mm",
        t.tcp_camera.as_slice(),
        job["rms_mm"]
    );

    // register, then reduce and drift with its result as the transform.
    let reg = result_of(
        &s,
        c,
        json!({"kind": "register", "marks": marks_id, "nominal": frame_id}),
    )
    .await;
    let (code, cli_json, err) = cli(&[
        "register",
        "--marks",
        &marks_p,
        "--nominal",
        &frame_p,
        "--out",
        reg_p,
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(reg, cli_json, "register job and CLI differ");
    for i in 0..3 {
        for j in 0..3 {
            let got = f(&reg["rotation"][i][j]);
            assert!((got - t.rotation[(i, j)]).abs() < 1e-4, "R[{i}][{j}] {got}");
        }
    }
    assert_eq!(reg["marks"].as_array().unwrap().len(), 6);
    eprintln!(
        "register: rms {} mm, sigma {} mm",
        reg["rms_mm"], reg["sigma_mm"]
    );

    let red = result_of(
        &s,
        c,
        json!({"kind": "reduce", "file": raw_id, "transform": reg, "mad_k": 3.0}),
    )
    .await;
    let (code, cli_json, err) = cli(&["reduce", &raw_p, "--transform", reg_p, "--mad-k", "3.0"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(red, cli_json, "reduce job and CLI differ");
    let reduced = parse_campaign(red["campaign_csv"].as_str().unwrap()).expect("reads back");
    assert_eq!(reduced.rows.len(), 20);
    assert!(
        red["outliers"].as_u64().unwrap() >= 7,
        "{}",
        red["outliers"]
    );
    // Back in the robot frame: the simulated campaign's positions within a few std.
    let truth_rows = parse_campaign(&campaign_csv("1", 13, 1)).unwrap();
    for (a, b) in reduced.rows.iter().zip(&truth_rows.rows) {
        for k in 0..3 {
            assert!(
                (a.position_mm[k] - b.position_mm[k]).abs() < 0.05,
                "{}: {:?} vs {:?}",
                a.pose,
                a.position_mm,
                b.position_mm
            );
        }
    }
    eprintln!(
        "reduce: {} poses, {} outliers, pooled std {} mm",
        reduced.rows.len(),
        red["outliers"],
        red["pooled_std_mm"]
    );
    // The reduced campaign uploads as a measurement set of the campaign.
    let r = s.upload(c, red["campaign_csv"].as_str().unwrap()).await;
    assert_eq!(r.status(), 201);

    let dr = result_of(
        &s,
        c,
        json!({"kind": "drift", "file": reference_id, "transform": reg, "points": 200}),
    )
    .await;
    let (code, cli_json, err) = cli(&[
        "drift",
        &reference_p,
        "--transform",
        reg_p,
        "--points",
        "200",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(dr, cli_json, "drift job and CLI differ");
    assert!(dr["series"].as_array().unwrap().len() <= 200);
    for a in 0..3 {
        let rate = f(&dr["rate_mm_per_h"][a]);
        let std = f(&dr["rate_std_mm_per_h"][a]);
        let err = rate - t.drift_mm_per_h[a];
        assert!(err.abs() < 5.0 * std, "axis {a}: rate {rate} (std {std})");
    }
    eprintln!(
        "drift: rate {} +- {} mm/h, max deviation {} mm",
        dr["rate_mm_per_h"], dr["rate_std_mm_per_h"], dr["max_deviation_mm"]
    );
    // Without the transform the rate is in the camera frame: different, also equal to the CLI.
    let dr_cam = result_of(&s, c, json!({"kind": "drift", "file": reference_id})).await;
    let (_, cli_json, _) = cli(&["drift", &reference_p]);
    assert_eq!(dr_cam, cli_json);
    assert_ne!(dr_cam["rate_mm_per_h"], dr["rate_mm_per_h"]);

    // Parameters are checked at submission (422 naming the field), nothing queued.
    let jobs_before = s.counts().await["jobs"];
    let e = unprocessable(&s, c, json!({"kind": "sphere_fit", "file": marks_id})).await;
    assert!(e.contains("file: raw file") && e.contains("marks"), "{e}");
    let e = unprocessable(&s, c, json!({"kind": "sphere_fit"})).await;
    assert!(e.starts_with("file: missing"), "{e}");
    let e = unprocessable(&s, c, json!({"kind": "sphere_fit", "file": 424242})).await;
    assert!(e.contains("no raw file 424242"), "{e}");
    let e = unprocessable(
        &s,
        c,
        json!({"kind": "sphere_fit", "file": leds_id, "fiel": 1}),
    )
    .await;
    assert!(e.contains("unknown parameter(s) fiel"), "{e}");
    let e = unprocessable(&s, c, json!({"kind": "sphere_fit", "file": "three"})).await;
    assert!(e.starts_with("file:"), "{e}");
    let e = unprocessable(
        &s,
        c,
        json!({"kind": "register", "marks": marks_id, "nominal": marks_id}),
    )
    .await;
    assert!(e.starts_with("nominal:"), "{e}");
    let e = unprocessable(
        &s,
        c,
        json!({"kind": "reduce", "file": raw_id, "mad_k": -1}),
    )
    .await;
    assert!(e.starts_with("mad_k"), "{e}");
    let mirrored =
        json!({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "translation_mm": [0, 0, 0]});
    let e = unprocessable(
        &s,
        c,
        json!({"kind": "drift", "file": reference_id, "transform": mirrored}),
    )
    .await;
    assert!(
        e.contains("transform") && e.contains("proper rotation"),
        "{e}"
    );
    let e = unprocessable(
        &s,
        c,
        json!({"kind": "drift", "file": reference_id, "points": 0}),
    )
    .await;
    assert!(e.starts_with("points"), "{e}");
    // A raw file of another campaign is not this campaign's.
    let other = s.create_campaign("other").await;
    let e = unprocessable(&s, other, json!({"kind": "sphere_fit", "file": leds_id})).await;
    assert!(
        e.contains(&format!("campaign {other} has no raw file {leds_id}")),
        "{e}"
    );
    assert_eq!(s.counts().await["jobs"], jobs_before, "nothing queued");

    // A file that reads but cannot give an answer: the job fails with the CLI's reason.
    let mut planar = String::from("led,x_mm,y_mm,z_mm\n");
    for i in 0..30 {
        let a = (i as f64 * 3.0).to_radians();
        planar.push_str(&format!(
            "1,{:.4},{:.4},5.0\n",
            80.0 * a.cos(),
            80.0 * a.sin()
        ));
    }
    let planar_id = stored_id(&s, c, "leds", &planar).await;
    let job = run_job(&s, c, json!({"kind": "sphere_fit", "file": planar_id})).await;
    assert_eq!(job["status"], "failed", "{job}");
    let planar_p = write(dir.path(), "planar.csv", &planar);
    let (code, _, err) = cli(&["sphere-fit", &planar_p]);
    assert_eq!(code, 1, "{err}");
    let msg = job["error"].as_str().unwrap();
    assert!(msg.contains("planar"), "{msg}");
    assert!(err.contains("planar"), "{err}");
}
