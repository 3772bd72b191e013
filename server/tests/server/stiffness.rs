//! The stiffness jobs (`gravity_map`, `influence`, `loadcases`) through the API: each result
//! equals the command line's `paracal stiffness ... --json` for the same parameters; bad
//! parameters are a 422 naming the field.

use std::process::Command;
use std::time::Duration;

use serde_json::{json, Value};

use super::common::{paracal, paracal_json, TestServer};

fn cli(args: &[&str]) -> Value {
    paracal_json(&[&["stiffness"], args].concat())
}

async fn run_job(s: &TestServer, campaign: i64, body: Value) -> Value {
    let r = s.submit(campaign, body.clone()).await;
    assert_eq!(r.status(), 202, "{body}");
    let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(id, Duration::from_secs(300)).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["progress"], 1.0);
    done["result"].clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stiffness_jobs_equal_the_command_line() {
    let s = TestServer::start().await;
    // The stiffness model needs no measurements: an empty campaign takes the jobs.
    let id = s.create_campaign("stiffness").await;

    let map = run_job(
        &s,
        id,
        json!({"kind": "gravity_map", "grid": 4, "phi0_deg": [-30, 30]}),
    )
    .await;
    let poses = map["poses"].as_array().unwrap();
    assert_eq!(poses.len(), map["valid_poses"].as_u64().unwrap() as usize);
    assert!(poses.len() > 10, "{}", poses.len());
    let p = &poses[0];
    for key in ["joints_deg", "tcp_mm", "sag_mm"] {
        assert_eq!(p[key].as_array().unwrap().len(), 3, "{key}: {p}");
    }
    assert!(p["vertical_mm"].as_f64().unwrap() > 0.0 && p["valid"] == true);
    assert!(map["vertical_mm"]["mean"].as_f64().unwrap() > 0.1);
    assert_eq!(
        map,
        cli(&["gravity-map", "--grid", "4", "--phi0", "-30,30", "--json"]),
        "the job's gravity map differs from `paracal stiffness gravity-map --json`"
    );

    let influence = run_job(
        &s,
        id,
        json!({"kind": "influence", "samples": 2, "seed": 3}),
    )
    .await;
    assert_eq!(
        influence,
        cli(&["influence", "--samples", "2", "--seed", "3", "--json"]),
        "the job's influence analysis differs from `paracal stiffness influence --json`"
    );
    let variants = influence["variants"].as_array().unwrap();
    assert_eq!(variants.len(), 2);
    assert_eq!(variants[0]["variant"], "arm");
    assert_eq!(variants[1]["variant"], "handling_system");
    for v in variants {
        let total: f64 = v["groups"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| g["share"].as_f64().unwrap())
            .sum();
        assert!((total - 1.0).abs() < 1e-9, "{v}");
        assert!(v["components"].as_array().unwrap().len() >= 10);
    }

    let cases = run_job(&s, id, json!({"kind": "loadcases"})).await;
    assert_eq!(cases, cli(&["loadcases", "--json"]));
    assert_eq!(cases["cases"].as_array().unwrap().len(), 8);
    assert_eq!(cases["cases"][0]["measured_mm"], -1.9);
    // The verification cases of Table 9-7, the same as `--verification --json`.
    let verification = run_job(&s, id, json!({"kind": "loadcases", "verification": true})).await;
    assert_eq!(
        verification,
        cli(&["loadcases", "--verification", "--json"])
    );
    assert_eq!(verification["cases"].as_array().unwrap().len(), 24);
    // The fields issue 19 names: cases[{case, position_m, force_n, modelled_mm}].
    let first = &verification["cases"][0];
    assert_eq!(first["case"], 1);
    assert_eq!(first["position_m"], json!([0.7119, 0.4985, 0.2812]));
    assert_eq!(first["force_n"], json!([23.05, 0.0, 0.0]));
    assert!(first["modelled_mm"][0].as_f64().unwrap() > 0.0, "{first}");
    assert!(first.get("deviation_mm").is_none(), "{first}");
    // A lab's measurements of 19 cases (without 1 and 13, as the thesis left out its
    // measurements 1 and 5 under x): the modelled displacement plus a known offset of
    // (0.03, -0.04, 0) mm, so every deviation is 0.05 mm.
    let mut csv = String::from("case,dx_mm,dy_mm,dz_mm\n");
    for c in verification["cases"].as_array().unwrap().iter().take(21) {
        let case = c["case"].as_u64().unwrap();
        if case == 1 || case == 13 {
            continue;
        }
        let d: Vec<f64> = (0..3)
            .map(|i| c["modelled_mm"][i].as_f64().unwrap())
            .collect();
        csv.push_str(&format!(
            "{case},{},{},{}\n",
            d[0] + 0.03,
            d[1] - 0.04,
            d[2]
        ));
    }
    let file = s.dir.path().join("measured.csv");
    std::fs::write(&file, &csv).unwrap();
    let compared = run_job(
        &s,
        id,
        json!({"kind": "loadcases", "verification": true, "measured": csv}),
    )
    .await;
    assert_eq!(
        compared,
        cli(&[
            "loadcases",
            "--verification",
            "--measured",
            file.to_str().unwrap(),
            "--json"
        ])
    );
    let m = &compared["measured"];
    assert_eq!(m["cases"].as_array().unwrap().len(), 19);
    for (k, want) in [(0, 0.03), (1, 0.04), (2, 0.0), (3, 0.05)] {
        for stat in ["min_mm", "mean_mm", "max_mm"] {
            let got = m["stats"][stat][k].as_f64().unwrap();
            assert!(
                (got - want).abs() < 1e-9,
                "{stat}[{k}] = {got}, want {want}"
            );
        }
    }
    assert_eq!(m["thesis"]["mean_mm"][3], 0.13);
    // Each measured case carries its deviation in the report's cases too; 1 and 13 were
    // not measured.
    for c in compared["cases"].as_array().unwrap() {
        let case = c["case"].as_u64().unwrap();
        if case > 21 || case == 1 || case == 13 {
            assert!(c.get("deviation_mm").is_none(), "{c}");
        } else {
            let d = &c["deviation_mm"];
            assert!((d[0].as_f64().unwrap() - 0.03).abs() < 1e-9, "{c}");
            assert!((d[1].as_f64().unwrap() + 0.04).abs() < 1e-9, "{c}");
        }
    }

    // The identification from load tests: Table 9-6 by default, or tests sent with the job.
    let fit = run_job(
        &s,
        id,
        json!({"kind": "stiffness_identify", "values": ["drive1", "drive4"], "iterations": 200}),
    )
    .await;
    assert_eq!(
        fit,
        cli(&[
            "identify",
            "--values",
            "drive1,drive4",
            "--iterations",
            "200",
            "--json"
        ])
    );
    assert_eq!(fit["source"], "table_9_6");
    assert!(fit["residual_after"].as_f64().unwrap() < fit["residual_before"].as_f64().unwrap());
    let tests = json!([
        {"joints_deg": [0, 90, 0], "without_link3": true, "d0_fixed": true, "at": "joint_a",
         "force_n": [-98.1, 0, 0], "axis": "x", "measured_mm": -2.0},
        {"joints_deg": [0, 90, 0], "without_link3": true, "d0_fixed": true, "at": "joint_b",
         "force_n": [0, 0, 98.1], "axis": "z", "measured_mm": 0.15},
    ]);
    let fit = run_job(
        &s,
        id,
        json!({"kind": "stiffness_identify", "values": ["drive1", "drive4"], "cases": tests}),
    )
    .await;
    assert_eq!(fit["source"], "given");
    assert_eq!(fit["cases"].as_array().unwrap().len(), 2);
    assert!(fit["residual_after"].as_f64().unwrap() < 0.05, "{fit}");
    assert!(fit.get("cross_validation").is_none(), "{fit}");

    // Leave one out: the job and the command line give the same predictions; on Table 9-6
    // the gripper's perpendicular stiffness is seen by case 5 alone, so case 5 is named as
    // not predicted and the other seven are.
    let body = json!({"kind": "stiffness_identify",
        "values": ["gripper_parallel", "gripper_perpendicular"], "cross_validate": true});
    let fit = run_job(&s, id, body).await;
    assert_eq!(
        fit,
        cli(&[
            "identify",
            "--values",
            "gripper_parallel,gripper_perpendicular",
            "--cross-validate",
            "--json"
        ])
    );
    let cv = &fit["cross_validation"];
    assert_eq!(cv["predicted"], 7, "{cv}");
    let case5 = &cv["cases"][4];
    assert_eq!(case5["case"], 5);
    assert!(case5["predicted_mm"].is_null(), "{case5}");
    assert_eq!(
        case5["only_this_test_sees"],
        json!(["gripper_perpendicular"])
    );
    assert!(cv["cases"][0]["predicted_mm"].is_f64(), "{cv}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stiffness_job_parameters_are_checked_at_submission() {
    let s = TestServer::start().await;
    let id = s.create_campaign("stiffness").await;
    for (body, says) in [
        (json!({"kind": "gravity_map", "grid": 0}), "grid"),
        (json!({"kind": "gravity_map", "grid": "ten"}), "grid"),
        (
            json!({"kind": "gravity_map", "phi1_deg": [150, 60]}),
            "phi1_deg",
        ),
        (json!({"kind": "gravity_map", "phi0_deg": [0]}), "phi0_deg"),
        (json!({"kind": "gravity_map", "gird": 5}), "gird"),
        (json!({"kind": "influence", "samples": 0}), "samples"),
        (json!({"kind": "influence", "force_n": -1}), "force_n"),
        (json!({"kind": "loadcases", "case": 1}), "case"),
        (
            json!({"kind": "loadcases", "verification": "yes"}),
            "verification",
        ),
        (
            json!({"kind": "loadcases", "verification": true,
                "measured": "case,dx_mm,dy_mm,dz_mm\n1,0.5,x,0\n"}),
            "line 2, column dy_mm",
        ),
        (
            json!({"kind": "loadcases", "measured": "case,dx_mm,dy_mm,dz_mm\n1,0,0,0\n"}),
            "go with verification",
        ),
        (
            json!({"kind": "loadcases", "params": [1]}),
            "params: must be an object",
        ),
        (
            json!({"kind": "stiffness_identify", "values": ["drive9"]}),
            "unknown value 'drive9'",
        ),
        (
            json!({"kind": "stiffness_identify", "cases": [{"joints_deg": [0, 90, 0],
                "at": "elbow", "force_n": [1, 0, 0], "axis": "x", "measured_mm": 1}]}),
            "cases[0].at",
        ),
        (
            json!({"kind": "stiffness_identify", "iterations": 0}),
            "iterations",
        ),
        (
            json!({"kind": "stiffness_identify", "cross_validate": "yes"}),
            "cross_validate",
        ),
        (
            json!({"kind": "stiffness_identify", "cases": vec![json!({"joints_deg": [0, 90, 0],
                "at": "tcp", "force_n": [1, 0, 0], "axis": "x", "measured_mm": 1}); 1001]}),
            "cases: 1001 load tests, at most 1000",
        ),
    ] {
        let r = s.submit(id, body.clone()).await;
        assert_eq!(r.status(), 422, "{body}");
        let e: Value = r.json().await.unwrap();
        assert!(e["error"].as_str().unwrap().contains(says), "{body}: {e}");
    }
}

#[test]
fn level_3_from_the_command_line_round_trip() {
    // A truth that sags (simulate --gravity), identified at level 3, written as a calibration
    // file and evaluated again: the sag comes back with the file.
    let dir = tempfile::tempdir().unwrap();
    let campaign = dir.path().join("sag.csv");
    let calibration = dir.path().join("cal3.json");
    let (campaign, calibration) = (campaign.to_str().unwrap(), calibration.to_str().unwrap());
    paracal(&["simulate", "--gravity", "--out", campaign]);
    let level2 = paracal_json(&["identify", campaign, "--json"]);
    let level3 = paracal_json(&[
        "identify",
        campaign,
        "--level",
        "3",
        "--out",
        calibration,
        "--json",
    ]);
    assert_eq!(level3["level"], 3);
    let ap = |r: &Value| r["reference"]["ap_mean_mm"].as_f64().unwrap();
    assert!(
        ap(&level3) < 0.9 * ap(&level2),
        "{} {}",
        ap(&level3),
        ap(&level2)
    );
    let again = paracal_json(&["evaluate", "--params", calibration, campaign, "--json"]);
    // The file's parameters are the report's printed digits: equal to rounding.
    let id = |r: &Value| r["identification"]["mean_mm"].as_f64().unwrap();
    assert!((id(&again) - id(&level3)).abs() < 1e-9 * id(&level3));
    assert!((ap(&again) - ap(&level3)).abs() < 1e-9 * ap(&level3));
}

#[test]
fn solve_reports_cut_loads_and_a_closed_pipe_is_no_panic() {
    let r = cli(&[
        "solve",
        "--paragrip",
        "--pose",
        "10,100,10",
        "--gravity",
        "--json",
    ]);
    let elements = r["elements"].as_array().unwrap();
    let link5 = elements.iter().find(|e| e["name"] == "link 5").unwrap();
    // Link 5 is a two-force member: an axial force, the rest rigid (null).
    assert!(link5["force_n"][2].as_f64().unwrap().abs() > 1.0, "{link5}");
    assert!(link5["moment_nm"][0].is_null(), "{link5}");
    assert!(r["last_change"].as_f64().unwrap() < 0.1);
    // `paracal simulate --poses 20000 | head -c 100`: the reader goes away early.
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args(["simulate", "--poses", "20000"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 100];
    child.stdout.take().unwrap().read_exact(&mut head).unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && !stderr.contains("panicked"),
        "{stderr}"
    );
}
