//! The measurement upload in the Jacobi and Landgraf layouts gives the campaign `paracal
//! import` gives on the same file; a malformed one is a 422 with line and column, nothing
//! stored. The public files are read from `../shared/data` when it is there.

use std::path::PathBuf;

use serde_json::Value;

use super::common::{paracal, TestServer};

fn shared(sub: &str) -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(sub);
    if path.exists() {
        Some(path)
    } else {
        println!(
            "note: {} is absent; the upload of the public file is not tested",
            path.display()
        );
        None
    }
}

async fn upload(s: &TestServer, campaign: i64, query: &str, body: &str) -> (u16, Value) {
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{campaign}/measurements?{query}")))
        .header("content-type", "text/csv")
        .body(body.to_string())
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

async fn raw(s: &TestServer, set: i64) -> String {
    s.client
        .get(s.url(&format!("/api/measurement_sets/{set}/raw")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jacobi_and_landgraf_files_upload_as_paracal_import_converts_them() {
    let s = TestServer::start().await;
    let id = s.create_campaign("public files").await;
    let before = s.counts().await;

    // Malformed: a joint that is not a number, a row too short.
    let header =
        "step_order,x_t,y_t,z_t,x_dif,y_dif,z_dif,joint_1,joint_2,joint_3,joint_4,joint_5,joint_6";
    let bad = format!(
        "{header}\n0,-430.3,-6.2,-98.6,-2.1,-3.5,0.8,-22.9,-43.7,135.4,-94.7,55.4,x\n1,2,3\n"
    );
    let (status, err) = upload(&s, id, "format=jacobi&robot=ur5", &bad).await;
    assert_eq!(status, 422, "{err}");
    let details = err["details"].as_array().unwrap();
    assert!(
        details
            .iter()
            .any(|d| d["line"] == 2 && d["column"].is_string()),
        "{err}"
    );
    assert!(details.iter().any(|d| d["line"] == 3), "{err}");
    let (status, err) = upload(&s, id, "format=jacobi&robot=ur10", &bad).await;
    assert_eq!(status, 422, "a Jacobi file holds a UR5 or a WAM: {err}");
    let (status, err) = upload(&s, id, "format=step", &bad).await;
    assert_eq!(status, 422, "{err}");
    let (status, err) = upload(&s, id, "format=landgraf&dif=measured-minus-target", &bad).await;
    assert_eq!(status, 422, "{err}");
    assert_eq!(s.counts().await, before, "nothing stored");

    for (sub, query, cli) in [
        (
            "ur5-jacobi/grid.csv",
            "format=jacobi&robot=ur5",
            vec!["import", "jacobi", "--robot", "ur5"],
        ),
        (
            "ur10-landgraf/Series_C/measurements_random_poses.csv",
            "format=landgraf&robot=ur10",
            vec!["import", "landgraf", "--robot", "ur10"],
        ),
    ] {
        let Some(path) = shared(sub) else { continue };
        let text = std::fs::read_to_string(&path).unwrap();
        let campaign = s.create_campaign(sub).await;
        let (status, stored) = upload(&s, campaign, query, &text).await;
        assert_eq!(status, 201, "{sub}: {stored}");
        let set = stored["measurement_set"].as_i64().unwrap();
        let mut args = cli.clone();
        args.push(path.to_str().unwrap());
        let here = String::from_utf8(paracal(&args)).unwrap();
        assert_eq!(
            raw(&s, set).await,
            here,
            "{sub}: the stored campaign differs from paracal import's"
        );
        assert_eq!(stored["rows"], here.lines().count() - 1, "{sub}");
    }
}

/// On the dashboard: the Jacobi layout chosen, the public UR5 grid previewed and stored.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_uploads_a_jacobi_grid() {
    use super::browser::{self, browser, choose_file, js, open_tab, screenshot, until, workspace};
    use fantoccini::Locator;
    if browser::skip() {
        return;
    }
    let Some(grid) = shared("ur5-jacobi/grid.csv") else {
        return;
    };
    // The browser takes canonical paths only.
    let grid = grid.canonicalize().unwrap();
    let s = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let id = s.create_campaign("ur5 grid").await;
    let profile = tempfile::tempdir().unwrap();
    let (_driver, c) = browser(profile.path()).await;
    open_tab(&c, &format!("{}/", s.base), id, "data").await;
    js(
        &c,
        "const f = document.querySelector('#upload-format'); f.value = 'jacobi&robot=ur5'; f.dispatchEvent(new Event('change')); return 0;",
    )
    .await;
    choose_file(&c, "#upload-file", &grid).await;
    until(
        &c,
        "the preview",
        "document.querySelector('#upload-preview[data-result=valid] #store-upload')",
    )
    .await;
    let preview = js(
        &c,
        "return document.querySelector('#upload-preview').innerText;",
    )
    .await;
    assert!(preview.as_str().unwrap().contains("1000 rows"), "{preview}");
    c.find(Locator::Css("#store-upload"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(&c, "the stored set", "document.querySelector('#panel[data-ready=true]') && document.querySelector('#arm-select') && !document.querySelector('#store-upload')").await;
    screenshot(&c, "08-jacobi-upload").await;
    let (status, campaign) = s.get(&format!("/api/campaigns/{id}")).await;
    assert_eq!(status, 200);
    let file = campaign["measurement_sets"][0]["filename"]
        .as_str()
        .unwrap_or("");
    assert!(file.contains("jacobi file for ur5"), "{campaign}");
    let _ = c.close().await;
}

/// Several Landgraf files in one form: one campaign with a `setup` per file, the campaign
/// `paracal import landgraf` writes for the same files (labelled by the files' names there,
/// by their folders here). Without format=landgraf, several files are refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn several_landgraf_files_upload_as_one_campaign_of_setups() {
    // Synthetic Landgraf files (the fuzz corpus' seeds: made-up rows of the public layout).
    let corpus = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/landgraf");
    let a = std::fs::read_to_string(corpus.join("seed-1.csv")).unwrap();
    let b = std::fs::read_to_string(corpus.join("seed-2.csv")).unwrap();
    let s = TestServer::start().await;
    let id = s.create_campaign("two setups").await;
    let form = |a: &str, b: &str| {
        reqwest::multipart::Form::new()
            .part(
                "file",
                reqwest::multipart::Part::text(a.to_string()).file_name("Lab_A.csv"),
            )
            .part(
                "file",
                reqwest::multipart::Part::text(b.to_string()).file_name("Lab_B.csv"),
            )
    };
    let before = s.counts().await;
    let url = s.url(&format!("/api/campaigns/{id}/measurements"));
    let r = s
        .client
        .post(&url)
        .multipart(form(&a, &b))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let e: Value = r.json().await.unwrap();
    assert!(
        e["error"].as_str().unwrap().contains("format=landgraf"),
        "{e}"
    );
    // A bad second file: named in the error, nothing stored.
    let r = s
        .client
        .post(format!("{url}?format=landgraf"))
        .multipart(form(&a, "Timestamp;nothing\n1;2\n"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let e: Value = r.json().await.unwrap();
    assert!(e["error"].as_str().unwrap().contains("Lab_B.csv"), "{e}");
    assert_eq!(s.counts().await, before);

    let r = s
        .client
        .post(format!("{url}?format=landgraf&robot=ur10"))
        .multipart(form(&a, &b))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let stored: Value = r.json().await.unwrap();
    let text = raw(&s, stored["measurement_set"].as_i64().unwrap()).await;
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    for (label, body) in [("Lab_A", &a), ("Lab_B", &b)] {
        std::fs::create_dir(dir.path().join(label)).unwrap();
        let p = dir.path().join(label).join("measurements.csv");
        std::fs::write(&p, body).unwrap();
        paths.push(p.to_str().unwrap().to_string());
    }
    let cli = String::from_utf8(paracal(&[
        "import", "landgraf", "--robot", "ur10", &paths[0], &paths[1],
    ]))
    .unwrap();
    assert_eq!(
        text, cli,
        "the stored campaign differs from paracal import's"
    );
    assert!(text.lines().next().unwrap().contains("setup"), "{text}");
    assert!(text.contains(",Lab_A") || text.contains("Lab_A,"), "{text}");
    assert!(text.contains("Lab_B"), "{text}");
    let (_, c) = s.get(&format!("/api/campaigns/{id}")).await;
    assert!(
        c["measurement_sets"][0]["filename"]
            .as_str()
            .unwrap()
            .contains("Lab_A.csv + Lab_B.csv"),
        "{c}"
    );
}

/// On the dashboard: two Landgraf files chosen at once, previewed and stored as one
/// campaign of two setups.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_uploads_two_landgraf_files_as_two_setups() {
    use super::browser::{self, browser, js, open_tab, screenshot, until, workspace};
    use fantoccini::Locator;
    if browser::skip() {
        return;
    }
    let corpus = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/landgraf");
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    for (seed, name) in [("seed-1.csv", "Lab_A.csv"), ("seed-2.csv", "Lab_B.csv")] {
        let p = dir.path().join(name);
        std::fs::copy(corpus.join(seed), &p).unwrap();
        paths.push(p.canonicalize().unwrap().to_str().unwrap().to_string());
    }
    let s = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let id = s.create_campaign("two setups").await;
    let profile = tempfile::tempdir().unwrap();
    let (_driver, c) = browser(profile.path()).await;
    open_tab(&c, &format!("{}/", s.base), id, "data").await;
    js(
        &c,
        "const f = document.querySelector('#upload-format'); f.value = 'landgraf&robot=ur10'; f.dispatchEvent(new Event('change')); return 0;",
    )
    .await;
    // Several files for one input: their paths on separate lines (WebDriver).
    c.find(Locator::Css("#upload-file"))
        .await
        .unwrap()
        .send_keys(&paths.join("\n"))
        .await
        .unwrap();
    until(
        &c,
        "the preview",
        "document.querySelector('#upload-preview[data-result=valid] #store-upload')",
    )
    .await;
    let preview = js(
        &c,
        "return document.querySelector('#upload-preview').innerText;",
    )
    .await;
    assert!(
        preview.as_str().unwrap().contains("Lab_A.csv + Lab_B.csv"),
        "{preview}"
    );
    browser::click(&c, "#store-upload").await;
    until(&c, "the stored set", "document.querySelector('#panel[data-ready=true]') && document.querySelector('#arm-select') && !document.querySelector('#store-upload')").await;
    screenshot(&c, "09-landgraf-two-setups").await;
    let (_, campaign) = s.get(&format!("/api/campaigns/{id}")).await;
    let file = campaign["measurement_sets"][0]["filename"]
        .as_str()
        .unwrap_or("");
    assert!(file.contains("one setup each"), "{campaign}");
    let _ = c.close().await;
}
