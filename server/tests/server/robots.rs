//! `POST /api/robots`: a robot of one's own through the API, checked as `--model-file` is;
//! an arm that uses it and an identify job on it give what `paracal identify --model-file`
//! gives on the same data.

use std::time::Duration;

use serde_json::{json, Value};

use super::common::{paracal_json, TestServer};
use super::workflows::ur5_campaign_csv;

async fn post_robot(s: &TestServer, content_type: &str, body: &str) -> (u16, Value) {
    let r = s
        .client
        .post(s.url("/api/robots"))
        .header("content-type", content_type)
        .body(body.to_string())
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

/// The UR5's table in TOML under a name of its own, as a lab would write it.
fn lab_arm_toml() -> String {
    let d = kinematics::mdh::builtin("ur5")
        .unwrap()
        .description()
        .clone();
    let mut t = String::from("name = \"lab_arm\"\nsource = \"the UR5 table, by hand\"\n");
    t.push_str(&format!(
        "tool_mm = [{}, {}, {}]\n",
        d.tool_mm[0], d.tool_mm[1], d.tool_mm[2]
    ));
    for j in &d.joints {
        t.push_str(&format!(
            "\n[[joints]]\na_mm = {}\nalpha_deg = {}\nd_mm = {}\ntheta_deg = {}\n",
            j.a_mm, j.alpha_deg, j.d_mm, j.theta_deg
        ));
    }
    t
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_posted_robot_is_used_by_an_arm_and_identifies_as_the_model_file_does() {
    let s = TestServer::start().await;
    let before = s.counts().await;

    // Malformed: line and column named, nothing stored.
    let broken = lab_arm_toml().replace("d_mm = 89.159", "d_mm = 89.159.2");
    let (status, err) = post_robot(&s, "application/toml", &broken).await;
    assert_eq!(status, 422, "{err}");
    assert_eq!(err["details"][0]["line"], 8, "{err}");
    assert!(err["details"][0]["column"].is_string(), "{err}");
    let (status, err) =
        post_robot(&s, "application/json", "{\"name\": \"x\", \"joints\": [}").await;
    assert_eq!(status, 422, "{err}");
    assert_eq!(err["details"][0]["line"], 1, "{err}");
    let (status, err) = post_robot(
        &s,
        "application/json",
        &json!({"name": "ur5", "joints": [{}]}).to_string(),
    )
    .await;
    assert_eq!(status, 422, "a built-in name is refused: {err}");
    assert_eq!(s.counts().await, before, "nothing stored");

    let (status, robot) = post_robot(&s, "application/toml", &lab_arm_toml()).await;
    assert_eq!(status, 201, "{robot}");
    assert_eq!(robot["name"], "lab_arm");
    assert_eq!(robot["joints"], 6);
    let (status, again) = post_robot(&s, "application/toml", &lab_arm_toml()).await;
    assert_eq!(status, 409, "{again}");
    let (status, list) = s.get("/api/robots").await;
    assert_eq!(status, 200);
    assert_eq!(list.as_array().unwrap().len(), 1);

    // A campaign arm that uses it, and an identify job naming no model.
    let id = s.create_campaign("lab arm").await;
    let csv = ur5_campaign_csv();
    assert_eq!(s.upload(id, &csv).await.status(), 201);
    let r = s
        .client
        .put(s.url(&format!("/api/campaigns/{id}/arms/ur")))
        .json(&json!({"model": "lab_arm"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "{}", r.text().await.unwrap());
    let r = s.submit(id, json!({"kind": "identify"})).await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(
        done["params"]["robot"]["name"], "lab_arm",
        "the job keeps the description"
    );

    let campaign = s.dir.path().join("ur.csv");
    std::fs::write(&campaign, &csv).unwrap();
    let robot_file = s.dir.path().join("lab_arm.toml");
    std::fs::write(&robot_file, lab_arm_toml()).unwrap();
    let mut cli = paracal_json(&[
        "identify",
        "--json",
        "--model-file",
        robot_file.to_str().unwrap(),
        campaign.to_str().unwrap(),
    ]);
    let mut api = done["result"].clone();
    for v in [&mut cli, &mut api] {
        v.as_object_mut().unwrap().remove("elapsed_ms");
    }
    assert_eq!(
        api, cli,
        "the API's identification differs from --model-file's"
    );

    // The observability job on the stored robot: the command line's result on the file.
    let r = s
        .submit(
            id,
            json!({"kind": "observability", "model": "lab_arm", "select": 12}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let done = s.wait_job(job, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "done", "{done}");
    let mut cli = paracal_json(&[
        "observability",
        "--json",
        "--model-file",
        robot_file.to_str().unwrap(),
        "--select",
        "12",
        campaign.to_str().unwrap(),
    ]);
    let mut api = done["result"].clone();
    for v in [&mut cli, &mut api] {
        v.as_object_mut().unwrap().remove("source");
    }
    assert_eq!(
        api, cli,
        "the observability job differs from --model-file's"
    );
}

/// The dashboard's home page uploads a robot file and lists it; a broken one shows the
/// server's message with its line.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_uploads_and_lists_a_robot() {
    use super::browser::{self, browser, choose_file, open_dashboard, until, workspace};
    if browser::skip() {
        return;
    }
    let s = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let profile = tempfile::tempdir().unwrap();
    let (_driver, c) = browser(profile.path()).await;
    open_dashboard(&c, &format!("{}/", s.base)).await;
    until(
        &c,
        "the robots card",
        "document.querySelector('#robot-list p, #robot-list table')",
    )
    .await;
    let broken = s.dir.path().join("broken.toml");
    std::fs::write(
        &broken,
        lab_arm_toml().replace("d_mm = 89.159", "d_mm = 89.159.2"),
    )
    .unwrap();
    choose_file(&c, "#robot-file", &broken).await;
    let shown = until(
        &c,
        "the error",
        "document.querySelector('#robot-message .error')?.textContent",
    )
    .await;
    assert!(shown.as_str().unwrap().contains("line 8"), "{shown}");
    let good = s.dir.path().join("lab_arm.toml");
    std::fs::write(&good, lab_arm_toml()).unwrap();
    choose_file(&c, "#robot-file", &good).await;
    until(
        &c,
        "the stored robot",
        "document.querySelector('#robot-list tr[data-robot=lab_arm]')",
    )
    .await;
    super::browser::screenshot(&c, "07-robots").await;
    let _ = c.close().await;
}
