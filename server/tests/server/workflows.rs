//! The workflow jobs take every option of their command (`kinematics::workflow`'s requests)
//! and give the command line's JSON for it: identify with effects, level, free/fixed
//! parameters, residual, seed and a robot description of one's own; diagnose with all its
//! settings; evaluate of a calibration made by a job of another campaign.

use std::process::Command;

use kinematics::campaign::write_campaign;
use kinematics::simulate::{simulate, SimulationSpec};
use serde_json::{json, Value};

use super::common::{campaign_csv, paracal_json, TestServer};

fn without_elapsed(mut v: Value) -> Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("elapsed_ms");
    }
    v
}

/// A UR5 campaign from the kinematics crate's simulator: 30 random identification poses and
/// three reference poses of 5 cycles.
pub fn ur5_campaign_csv() -> String {
    let model = kinematics::model_by_name("ur5").unwrap();
    let mut truth = kinematics::ParameterSet::nominal(model.parameters());
    truth.set("j2.a", truth.get("j2.a").unwrap() + 0.4).unwrap();
    let poses: Vec<Vec<f64>> = (0..30)
        .map(|i| {
            let f = i as f64;
            (0..6)
                .map(|j| ((f * 37.0 + j as f64 * 53.0) % 240.0) - 120.0)
                .collect()
        })
        .collect();
    let mut spec = SimulationSpec::paragrip(poses.clone(), 5);
    spec.arm = "ur".into();
    spec.encoder_noise_deg = vec![0.0; 6];
    spec.reference_poses_deg = poses[..3].to_vec();
    spec.reference_cycles = 5;
    let c = simulate(model.as_ref(), &truth.si(), &spec).unwrap();
    write_campaign(&c)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identify_job_equals_the_command_line_for_every_option() {
    let s = TestServer::start().await;
    let id = s.create_campaign("options").await;
    let csv = campaign_csv("1", 11, 5);
    assert_eq!(s.upload(id, &csv).await.status(), 201);
    let file = s.dir.path().join("c.csv");
    std::fs::write(&file, &csv).unwrap();
    let f = file.to_str().unwrap();

    // Effects, level 3, a parameter fixed and one freed, the seed.
    let done = s
        .run_job(
            id,
            json!({"kind": "identify", "effects": ["backlash_phi1", "transmission_phi4:2"],
               "level": 3, "fix": "dl1", "free": ["dl4"], "seed": 4}),
        )
        .await;
    let cli = paracal_json(&[
        "identify",
        "--json",
        "--effects",
        "backlash_phi1,transmission_phi4:2",
        "--level",
        "3",
        "--fix",
        "dl1",
        "--free",
        "dl4",
        "--seed",
        "4",
        f,
    ]);
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli)
    );
    assert_eq!(done["result"]["level"], 3);
    assert_eq!(
        done["result"]["effects"],
        json!([{"name": "backlash_phi1"}, {"name": "transmission_phi4", "orders": [2]}])
    );
    assert_eq!(
        done["params"]["effects"],
        json!(["backlash_phi1", "transmission_phi4:2"])
    );

    // The other residual.
    let done = s
        .run_job(
            id,
            json!({"kind": "identify", "residual": "linf", "model": "serial"}),
        )
        .await;
    let cli = paracal_json(&[
        "identify",
        "--json",
        "--residual",
        "linf",
        "--model",
        "serial",
        f,
    ]);
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identify_job_takes_a_robot_description_as_the_model_file_does() {
    let s = TestServer::start().await;
    let id = s.create_campaign("own robot").await;
    let csv = ur5_campaign_csv();
    assert_eq!(s.upload(id, &csv).await.status(), 201);
    // The UR5's table under another name: a robot of one's own.
    let mut robot =
        serde_json::to_value(kinematics::mdh::builtin("ur5").unwrap().description()).unwrap();
    robot["name"] = json!("lab_arm");
    let file = s.dir.path().join("ur.csv");
    std::fs::write(&file, &csv).unwrap();
    let robot_file = s.dir.path().join("lab_arm.json");
    std::fs::write(&robot_file, robot.to_string()).unwrap();

    let done = s
        .run_job(id, json!({"kind": "identify", "robot": robot}))
        .await;
    assert_eq!(done["params"]["model"], "lab_arm");
    let cli = paracal_json(&[
        "identify",
        "--json",
        "--model-file",
        robot_file.to_str().unwrap(),
        file.to_str().unwrap(),
    ]);
    let api = without_elapsed(done["result"].clone());
    assert_eq!(api, without_elapsed(cli));
    assert_eq!(api["model"], "lab_arm");
    assert_eq!(api["robot"]["name"], "lab_arm");
    // The simulated error of joint 2's length is found.
    let j2a = api["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "j2.a")
        .unwrap()["value"]
        .as_f64()
        .unwrap();
    let ur5 = kinematics::model_by_name("ur5").unwrap();
    let nominal = kinematics::ParameterSet::nominal(ur5.parameters())
        .get("j2.a")
        .unwrap();
    assert!(
        (j2a - nominal - 0.4).abs() < 0.02,
        "j2.a {j2a} vs {nominal} + 0.4"
    );

    // A robot that does not read the arm's joint columns, and a broken one: 422.
    let mut broken = robot.clone();
    broken["joints"][0]["a"] = json!("long");
    let r = s
        .submit(id, json!({"kind": "identify", "robot": broken}))
        .await;
    assert_eq!(r.status(), 422);
    let e: Value = r.json().await.unwrap();
    assert!(
        e["error"]
            .as_str()
            .unwrap()
            .starts_with("robot: robot.joints[0].a"),
        "{e}"
    );
    let r = s
        .submit(id, json!({"kind": "identify", "model": "hybrid"}))
        .await;
    assert_eq!(r.status(), 422);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn diagnose_job_equals_the_command_line_for_every_option() {
    let s = TestServer::start().await;
    let id = s.create_campaign("diagnose options").await;
    let csv = campaign_csv("1", 12, 3);
    assert_eq!(s.upload(id, &csv).await.status(), 201);
    let file = s.dir.path().join("c.csv");
    std::fs::write(&file, &csv).unwrap();
    let done = s
        .run_job(
            id,
            json!({"kind": "diagnose", "only": "drift,backlash_phi1", "cmm_noise_mm": 0.02,
               "folds": 4, "max_effects": 2, "seed": 3, "fix": "dl1", "free": "dl4",
               "model": "hybrid"}),
        )
        .await;
    let cli = paracal_json(&[
        "diagnose",
        "--json",
        "--only",
        "drift,backlash_phi1",
        "--cmm-noise-mm",
        "0.02",
        "--folds",
        "4",
        "--max-effects",
        "2",
        "--seed",
        "3",
        "--fix",
        "dl1",
        "--free",
        "dl4",
        file.to_str().unwrap(),
    ]);
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli)
    );
    assert_eq!(done["result"]["noise_floor_source"], "option");
    // A negative noise is refused naming the option, not taken for an unknown option "-0".
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args([
            "diagnose",
            "--cmm-noise-mm",
            "-0.01",
            file.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("--cmm-noise-mm: a positive number"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_job_applies_a_calibration_made_in_another_campaign() {
    let s = TestServer::start().await;
    let train = s.create_campaign("train").await;
    let other = s.create_campaign("other setup").await;
    let train_csv = campaign_csv("1", 21, 3);
    let other_csv = campaign_csv("1", 22, 3);
    assert_eq!(s.upload(train, &train_csv).await.status(), 201);
    assert_eq!(s.upload(other, &other_csv).await.status(), 201);
    let calib = s.run_job(train, json!({"kind": "identify"})).await;
    let calib_id = calib["id"].as_i64().unwrap();

    let done = s
        .run_job(
            other,
            json!({"kind": "evaluate", "calibration": calib_id, "rebase": true}),
        )
        .await;
    assert_eq!(
        done["params"],
        json!({"calibration": calib_id, "arm": "1", "rebase": true})
    );
    // The command line on the same files: the identify result saved, then evaluated.
    let dir = &s.dir;
    let calib_file = dir.path().join("calib.json");
    std::fs::write(&calib_file, calib["result"].to_string()).unwrap();
    let other_file = dir.path().join("other.csv");
    std::fs::write(&other_file, &other_csv).unwrap();
    let cli = paracal_json(&[
        "evaluate",
        "--json",
        "--rebase",
        "--params",
        calib_file.to_str().unwrap(),
        other_file.to_str().unwrap(),
    ]);
    assert_eq!(done["result"], cli);
    assert_eq!(
        done["result"]["rebase"]["parameters"]
            .as_array()
            .unwrap()
            .len(),
        6
    );

    // A diagnosis' calibration too: the geometry with the effects it found.
    let diag = s
        .run_job(train, json!({"kind": "diagnose", "only": ["drift"]}))
        .await;
    let done = s
        .run_job(
            other,
            json!({"kind": "evaluate", "calibration": diag["id"]}),
        )
        .await;
    let out = dir.path().join("diag-calib.json");
    let campaign_file = dir.path().join("train.csv");
    std::fs::write(&campaign_file, &train_csv).unwrap();
    let st = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args(["diagnose", "--only", "drift", "--out"])
        .arg(&out)
        .arg(&campaign_file)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let cli = paracal_json(&[
        "evaluate",
        "--json",
        "--params",
        out.to_str().unwrap(),
        other_file.to_str().unwrap(),
    ]);
    assert_eq!(done["result"], cli);

    // What is not a calibration is refused at submission, naming the field.
    let obs = s
        .run_job(train, json!({"kind": "observability", "candidates": 50}))
        .await;
    for (body, needle) in [
        (json!({"kind": "evaluate"}), "calibration: missing"),
        (
            json!({"kind": "evaluate", "calibration": 999_999}),
            "calibration: no job 999999",
        ),
        (
            json!({"kind": "evaluate", "calibration": obs["id"]}),
            "is of kind observability",
        ),
        (
            json!({"kind": "evaluate", "calibration": "last"}),
            "calibration: the id",
        ),
        (
            json!({"kind": "evaluate", "calibration": calib_id, "rebase": "yes"}),
            "rebase:",
        ),
    ] {
        let r = s.submit(other, body.clone()).await;
        assert_eq!(r.status(), 422, "{body}");
        let e: Value = r.json().await.unwrap();
        assert!(e["error"].as_str().unwrap().contains(needle), "{body}: {e}");
    }
}

/// A PARAGRIP campaign measured from two setups, the second with the instrument moved (its
/// positions shifted by a rigid motion here, outside any model), with per-row
/// uncertainties on the second.
fn two_setup_csv() -> String {
    use kinematics::paragrip::{boundary_poses_deg, Workspace};
    let model = kinematics::model_by_name("hybrid").unwrap();
    let truth = kinematics::simulate::thesis_arm1("hybrid", model.parameters()).unwrap();
    let west: Vec<Vec<f64>> = boundary_poses_deg(15).iter().map(|q| q.to_vec()).collect();
    let grid = Workspace::default().grid_deg(200);
    let east: Vec<Vec<f64>> = grid
        .iter()
        .step_by(grid.len() / 12)
        .take(12)
        .map(|q| q.to_vec())
        .collect();
    let mut a = simulate(
        model.as_ref(),
        &truth.si(),
        &SimulationSpec::paragrip(west, 8),
    )
    .unwrap();
    let mut spec = SimulationSpec::paragrip(east, 9);
    spec.reference_cycles = 0;
    let mut b = simulate(model.as_ref(), &truth.si(), &spec).unwrap();
    let rot = nalgebra::Rotation3::from_euler_angles(0.002, 0.001, -0.03);
    for r in &mut a.rows {
        r.setup = "west".into();
        r.pose = format!("W{}", r.pose);
    }
    for r in &mut b.rows {
        r.setup = "east".into();
        r.pose = format!("E{}", r.pose);
        let x =
            rot * nalgebra::Vector3::from(r.position_mm) + nalgebra::Vector3::new(5.0, 2.0, -1.0);
        r.position_mm = [x.x, x.y, x.z];
        r.std_mm = [Some(0.02), Some(0.02), Some(0.03)];
    }
    a.append(b).unwrap();
    write_campaign(&a)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_of_two_setups_is_stored_identified_and_diagnosed_as_on_the_command_line() {
    let s = TestServer::start().await;
    let id = s.create_campaign("two setups").await;
    let csv = two_setup_csv();
    let r = s.upload(id, &csv).await;
    assert_eq!(r.status(), 201);
    let set = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    // The rows keep their setup and uncertainty.
    let (_, rows) = s
        .get(&format!("/api/measurement_sets/{set}?limit=1000"))
        .await;
    let rows = rows["measurements"].as_array().unwrap();
    let east = rows.iter().find(|r| r["setup"] == "east").unwrap();
    assert_eq!(east["sz_mm"], 0.03);
    assert!(rows
        .iter()
        .any(|r| r["setup"] == "west" && r.get("sx_mm").is_none()));

    let file = s.dir.path().join("two.csv");
    std::fs::write(&file, &csv).unwrap();
    let f = file.to_str().unwrap();
    let done = s.run_job(id, json!({"kind": "identify"})).await;
    let cli = paracal_json(&["identify", "--json", f]);
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli)
    );
    let names: Vec<&str> = done["result"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"setup.east.rz"), "{names:?}");
    assert!(done["result"]["identification"]["rms_mm"].as_f64().unwrap() < 0.06);

    let done = s
        .run_job(id, json!({"kind": "diagnose", "only": ["drift"]}))
        .await;
    let cli = paracal_json(&["diagnose", "--json", "--only", "drift", f]);
    assert_eq!(
        without_elapsed(done["result"].clone()),
        without_elapsed(cli)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn diagnose_job_validates_on_another_campaign_as_the_command_line_does() {
    let s = TestServer::start().await;
    let train = s.create_campaign("train").await;
    let other = s.create_campaign("validation").await;
    let train_csv = campaign_csv("1", 31, 3);
    let other_csv = campaign_csv("1", 32, 3);
    assert_eq!(s.upload(train, &train_csv).await.status(), 201);
    assert_eq!(s.upload(other, &other_csv).await.status(), 201);
    let done = s
        .run_job(
            train,
            json!({"kind": "diagnose", "only": ["drift"], "validate": other}),
        )
        .await;
    assert_eq!(done["params"]["validate"], other);
    let mut api = without_elapsed(done["result"].clone());
    assert_eq!(
        api["validation"]["file"],
        format!("campaign {other} (validation)")
    );
    let t = s.dir.path().join("train.csv");
    let o = s.dir.path().join("other.csv");
    std::fs::write(&t, &train_csv).unwrap();
    std::fs::write(&o, &other_csv).unwrap();
    // `paracal diagnose --only drift --validate other.csv [FLAGS] train.csv`.
    let diagnose_cli = |flags: &[&str]| {
        let mut args = vec!["diagnose", "--json", "--only", "drift", "--validate"];
        args.push(o.to_str().unwrap());
        args.extend_from_slice(flags);
        args.push(t.to_str().unwrap());
        without_elapsed(paracal_json(&args))
    };
    let mut cli = diagnose_cli(&[]);
    assert_eq!(cli["validation"]["file"], o.to_str().unwrap());
    api["validation"]["file"] = json!("");
    cli["validation"]["file"] = json!("");
    assert_eq!(api, cli);
    assert_eq!(api["validation"]["poses"], 15);
    assert_eq!(api["validation"]["rebased"], true);

    // The same, the validation campaign measured in the setup diagnosed.
    let done = s
        .run_job(
            train,
            json!({"kind": "diagnose", "only": ["drift"], "validate": other, "validate_same_setup": true}),
        )
        .await;
    let mut api = without_elapsed(done["result"].clone());
    let mut cli = diagnose_cli(&["--validate-same-setup"]);
    api["validation"]["file"] = json!("");
    cli["validation"]["file"] = json!("");
    assert_eq!(api, cli);
    assert_eq!(api["validation"]["rebased"], false);
    // Its calibration evaluates like any other (the stored `validate` beside the request
    // once made `evaluate` refuse it as an unknown field).
    let evaluated = s
        .run_job(
            other,
            json!({"kind": "evaluate", "calibration": done["id"]}),
        )
        .await;
    assert!(
        evaluated["result"]["identification"]["mean_mm"]
            .as_f64()
            .is_some(),
        "{evaluated}"
    );
    // And it exports (the same reading of its stored parameters).
    let r = s
        .client
        .get(s.url(&format!("/api/jobs/{}/export/table-json", done["id"])))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "{}", r.text().await.unwrap());

    for (body, needle) in [
        (
            json!({"kind": "diagnose", "validate_same_setup": true}),
            "validate_same_setup: needs a validation campaign",
        ),
        (
            json!({"kind": "diagnose", "validate": 999_999}),
            "validate: campaign 999999",
        ),
        (json!({"kind": "diagnose", "validate": train}), "itself"),
        (
            json!({"kind": "diagnose", "validate": "x"}),
            "validate: the id",
        ),
    ] {
        let r = s.submit(train, body.clone()).await;
        assert_eq!(r.status(), 422, "{body}");
        let e: Value = r.json().await.unwrap();
        assert!(e["error"].as_str().unwrap().contains(needle), "{body}: {e}");
    }
}

/// `--out` never replaces a file the command read: `identify --out c.csv c.csv` once turned
/// the campaign into its calibration JSON. Both are refused with exit code 2 and the input
/// left byte for byte; an unknown `--only` effect is refused as the job's `only` is.
#[test]
fn the_command_line_never_writes_over_its_input() {
    let dir = std::env::temp_dir().join(format!("paracal-out-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("c.csv");
    std::fs::write(&csv, campaign_csv("1", 3, 2)).unwrap();
    let before = std::fs::read(&csv).unwrap();
    let c = csv.to_str().unwrap();
    let calib = dir.join("calib.json");
    let k = calib.to_str().unwrap();
    for (args, says) in [
        (
            vec!["identify", "--out", c, c],
            "this command read that file",
        ),
        (
            vec!["diagnose", "--quiet", "--out", c, c],
            "this command read that file",
        ),
        (
            vec!["diagnose", "--quiet", "--only", "backlash_ph1", c],
            "unknown effect 'backlash_ph1'",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(std::fs::read(&csv).unwrap(), before, "{args:?}");
    }
    // The same file through another name is the same file.
    super::common::paracal(&["identify", "--json", "--out", k, c]);
    let calib_before = std::fs::read(&calib).unwrap();
    let same = dir.join(".").join("calib.json");
    let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args([
            "export",
            "table",
            k,
            "--format",
            "csv",
            "--out",
            same.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(std::fs::read(&calib).unwrap(), calib_before);
    let _ = std::fs::remove_dir_all(&dir);
}
