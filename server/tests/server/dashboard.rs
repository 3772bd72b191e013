//! The dashboard in a real browser: headless Chromium driven by chromedriver (fantoccini)
//! against a real server on 127.0.0.1:0 serving the built `static/`. A person's path:
//! create a campaign, drop a bad file and read its errors, store a good one, run an
//! identification and watch its progress, look at every view (asserting on what is drawn:
//! canvas pixels and mark counts, not only that an element exists), edit the observability
//! poses and see the indices change, and the same at a phone's width. Screenshots of every
//! view go to `test-artifacts/dashboard/`.
//!
//! Needs `chromedriver` and `chromium` (Debian's chromium-driver and chromium) and the wasm
//! module in `static/pkg` (`cargo xtask web`); `scripts/test-all` installs and builds them and
//! sets PARACAL_REQUIRE_BROWSER=1, so in CI a missing piece fails instead of skipping.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

use super::common::{campaign_csv, TestServer};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn which(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|d| Path::new(d).join(name))
        .find(|p| p.is_file())
}

/// What is missing to run the browser tests, if anything.
fn missing() -> Option<String> {
    let mut out = Vec::new();
    if which("chromedriver").is_none() {
        out.push("chromedriver (apt install chromium-driver)".to_string());
    }
    if which("chromium").is_none() {
        out.push("chromium (apt install chromium)".to_string());
    }
    if !workspace().join("static/pkg/paracal_web_bg.wasm").is_file() {
        out.push("the wasm module in static/pkg (cargo xtask web)".to_string());
    }
    (!out.is_empty()).then(|| out.join(", "))
}

struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

async fn browser(profile: &Path) -> (Driver, Client) {
    let port = free_port();
    let child = Command::new("chromedriver")
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start chromedriver");
    let driver = Driver(child);
    let url = format!("http://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "chromedriver did not start");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": which("chromium").expect("chromium"),
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader",
                "--window-size=1280,800",
                format!("--user-data-dir={}", profile.display()),
            ]
        }),
    );
    let client = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&url)
        .await
        .expect("a chromedriver session");
    (driver, client)
}

async fn js(c: &Client, script: &str) -> Value {
    c.execute(script, vec![]).await.expect(script)
}

/// Waits until `script` (a JS expression) is truthy; returns its value.
async fn until(c: &Client, what: &str, script: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let v = js(c, &format!("return {script};")).await;
        let truthy = match &v {
            Value::Null => false,
            Value::Bool(b) => *b,
            Value::Number(n) => n.as_f64() != Some(0.0),
            Value::String(s) => !s.is_empty(),
            _ => true,
        };
        if truthy {
            return v;
        }
        if Instant::now() > deadline {
            let errors = js(c, "return window.paracalErrors || [];").await;
            panic!("timed out waiting for {what} ({script}); page errors: {errors}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// A screenshot of the whole page: the window is made as tall as the page for the picture,
/// then set back.
async fn screenshot(c: &Client, name: &str) {
    let dir = workspace().join("test-artifacts/dashboard");
    std::fs::create_dir_all(&dir).expect("artifact dir");
    let (w, h) = c.get_window_size().await.expect("window size");
    let page = js(c, "return document.documentElement.scrollHeight;").await;
    let tall = page.as_u64().unwrap_or(h).clamp(h, 6000)
        + (h.saturating_sub(
            js(c, "return window.innerHeight;")
                .await
                .as_u64()
                .unwrap_or(h),
        ));
    c.set_window_size(w as u32, tall as u32)
        .await
        .expect("resize");
    tokio::time::sleep(Duration::from_millis(250)).await;
    let png = c.screenshot().await.expect("screenshot");
    std::fs::write(dir.join(format!("{name}.png")), png).expect("write screenshot");
    c.set_window_size(w as u32, h as u32)
        .await
        .expect("resize back");
    tokio::time::sleep(Duration::from_millis(100)).await;
}

async fn open_tab(c: &Client, base: &str, campaign: i64, tab: &str) {
    c.goto(&format!("{base}#/campaigns/{campaign}/{tab}"))
        .await
        .expect("navigate");
    until(
        c,
        &format!("the {tab} view"),
        &format!(
            "document.querySelector('#tab-{tab}[aria-selected=true]') && document.querySelector('#panel[data-ready=true]')"
        ),
    )
    .await;
}

/// Marks drawn and non-background pixels of a chart.
async fn chart_ink(c: &Client, id: &str) -> (i64, i64) {
    let drawn = js(
        c,
        &format!("return Number(document.getElementById('{id}')?.dataset.drawn || 0);"),
    )
    .await;
    let ink = js(c, &format!("return window.paracalInk('#{id}');")).await;
    (drawn.as_i64().unwrap_or(0), ink.as_i64().unwrap_or(0))
}

async fn assert_drawn(c: &Client, id: &str, min_marks: i64) {
    let (marks, ink) = chart_ink(c, id).await;
    assert!(
        marks >= min_marks,
        "chart {id}: {marks} marks drawn, expected at least {min_marks}"
    );
    assert!(ink > 2000, "chart {id}: only {ink} non-background pixels");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lab_engineer_uploads_identifies_and_reads_every_view_in_chromium() {
    if let Some(what) = missing() {
        if std::env::var("PARACAL_REQUIRE_BROWSER").as_deref() == Ok("1") {
            panic!("browser test needs {what}");
        }
        eprintln!("SKIPPED the browser test: it needs {what}; scripts/test-all installs them");
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    let base = format!("{}/", server.base);

    // First view.
    c.goto(&base).await.expect("open the dashboard");
    until(
        &c,
        "the first view",
        "document.body.dataset.ready === 'true'",
    )
    .await;
    let ready_ms = js(&c, "return window.paracalReadyMs;").await;
    let wasm_bytes = std::fs::metadata(workspace().join("static/pkg/paracal_web_bg.wasm"))
        .map(|m| m.len())
        .unwrap_or(0);
    eprintln!("first view interactive after {ready_ms} ms (loopback, cold profile); wasm module {wasm_bytes} bytes");
    screenshot(&c, "00-home").await;

    // Create a campaign with the form.
    c.find(Locator::Css("#new-campaign-name"))
        .await
        .unwrap()
        .send_keys("browser test arm")
        .await
        .unwrap();
    c.find(Locator::Css("#new-campaign button[type=submit]"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let hash = until(&c, "the new campaign's page", "location.hash.match(/campaigns\\/(\\d+)\\/data/) && document.querySelector('#panel[data-ready=true]') && location.hash").await;
    let campaign: i64 = hash
        .as_str()
        .unwrap()
        .split('/')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();

    // A bad file: every error with its line, nothing stored.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
         1,P1,1,identification,abc,90,0,500,0,400\n\
         1,P2,1,identification,0,90,0,500,0\n",
    )
    .unwrap();
    c.find(Locator::Css("#upload-file"))
        .await
        .unwrap()
        .send_keys(bad.to_str().unwrap())
        .await
        .unwrap();
    until(
        &c,
        "the validation errors",
        "document.querySelector('#upload-preview[data-result=invalid]')",
    )
    .await;
    let errors = js(
        &c,
        "return document.querySelector('#upload-preview').innerText;",
    )
    .await;
    let errors = errors.as_str().unwrap();
    assert!(errors.contains("line 2, column phi0_deg"), "{errors}");
    assert!(errors.contains("line 3"), "{errors}");
    assert!(errors.contains("nothing was stored"), "{errors}");
    screenshot(&c, "01-upload-errors").await;
    let stored = server.counts().await;
    assert_eq!(stored.get("measurements"), Some(&0));

    // A good file: preview, then store.
    let good = dir.path().join("campaign.csv");
    std::fs::write(&good, campaign_csv("1", 7, 30)).unwrap();
    c.find(Locator::Css("#upload-file"))
        .await
        .unwrap()
        .send_keys(good.to_str().unwrap())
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
        preview.as_str().unwrap().contains("identification"),
        "{preview}"
    );
    screenshot(&c, "02-upload-preview").await;
    c.find(Locator::Css("#store-upload"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(&c, "the stored set", "document.querySelector('#panel[data-ready=true]') && document.querySelector('#arm-select') && !document.querySelector('#store-upload')").await;

    // Run an identification and watch the progress bar.
    js(&c, "document.querySelector('#job-kind').value = 'identify'; document.querySelector('#job-kind').dispatchEvent(new Event('change')); return 0;").await;
    js(&c, r#"
        window.paracalSeen = [];
        new MutationObserver(() => {
            const l = document.querySelector('#job-live .job-message');
            if (l) window.paracalSeen.push(l.textContent);
        }).observe(document.querySelector('#panel'), {subtree: true, childList: true, characterData: true, attributes: true});
        return 0;"#).await;
    c.find(Locator::Css("#run-job"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(&c, "the identification to finish", "[...document.querySelectorAll('#panel table td')].some(td => td.textContent.startsWith('AP mean'))").await;
    let seen = js(&c, "return window.paracalSeen;").await;
    let seen: Vec<String> = serde_json::from_value(seen).unwrap();
    assert!(
        seen.iter().any(|s| s.starts_with("done")),
        "progress seen: {seen:?}"
    );
    screenshot(&c, "03-data-and-jobs").await;

    // Each view, with its pictures drawn.
    open_tab(&c, &base, campaign, "deviations").await;
    until(
        &c,
        "the 3D view",
        "document.getElementById('arm3d')?.dataset.drawn > 0",
    )
    .await;
    let ink3d = js(
        &c,
        "return window.paracalArmView ? window.paracalArmView.ink() : -1;",
    )
    .await;
    assert!(ink3d.as_i64().unwrap() > 1000, "3D view pixels: {ink3d}");
    assert_drawn(&c, "dev-bars", 30).await; // 15 poses x (nominal, identified)
    screenshot(&c, "04-deviations-3d").await;

    open_tab(&c, &base, campaign, "accuracy").await;
    assert_drawn(&c, "chart-residual-accuracy", 3).await;
    assert_drawn(&c, "chart-iso", 10).await; // 5 reference poses x (before, after)
    screenshot(&c, "05-accuracy").await;

    open_tab(&c, &base, campaign, "parameters").await;
    assert_drawn(&c, "chart-params-0", 5).await;
    assert_drawn(&c, "chart-params-1", 5).await;
    screenshot(&c, "06-parameters").await;

    // Observability: edit the poses, the indices follow (computed in wasm).
    open_tab(&c, &base, campaign, "observability").await;
    assert_drawn(&c, "chart-singular-values", 14).await;
    let o1 = |v: Value| {
        v.as_str()
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let before = o1(js(&c, "return document.getElementById('obs-kpi').dataset.o1;").await);
    assert!(before > 0.0, "O1 of the campaign's poses: {before}");
    let input = c
        .find(Locator::Css("#pose-editor tr[data-row='0'] input"))
        .await
        .unwrap();
    input.clear().await.unwrap();
    input.send_keys("-20").await.unwrap();
    let edited = o1(js(&c, "return document.getElementById('obs-kpi').dataset.o1;").await);
    assert!(
        edited > 0.0 && (edited - before).abs() > 1e-9 * before,
        "O1 {before} -> {edited} after moving a pose"
    );
    c.find(Locator::Css("#pose-editor tr[data-row='1'] button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let removed = o1(js(&c, "return document.getElementById('obs-kpi').dataset.o1;").await);
    assert!(
        (removed - edited).abs() > 1e-9 * edited,
        "O1 {edited} -> {removed} after removing a pose"
    );
    c.find(Locator::Css("#add-pose"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let rows = js(
        &c,
        "return document.querySelectorAll('#pose-editor tr[data-row]').length;",
    )
    .await;
    assert_eq!(rows.as_i64(), Some(15));
    screenshot(&c, "07-observability").await;

    // The diagnosis, run from its view.
    open_tab(&c, &base, campaign, "diagnosis").await;
    c.find(Locator::Css("#panel button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(
        &c,
        "the diagnosis",
        "document.getElementById('chart-diag-bars')?.dataset.drawn > 0",
    )
    .await;
    assert_drawn(&c, "chart-diag-bars", 8).await;
    assert_drawn(&c, "chart-evidence-0", 15).await;
    screenshot(&c, "08-diagnosis").await;

    // Self-calibration: the verification study, run from its view, drawn as box plots.
    open_tab(&c, &base, campaign, "selfcal").await;
    c.find(Locator::Css("#run-selfcal_simulate"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(
        &c,
        "the Monte Carlo study",
        "document.getElementById('chart-selfcal-box-ap')?.dataset.drawn > 0",
    )
    .await;
    assert_drawn(&c, "chart-selfcal-box-ap", 3).await; // nominal, before, after
    assert_drawn(&c, "chart-selfcal-box-ao", 3).await;
    assert_drawn(&c, "chart-selfcal_simulate-accuracy", 12).await;
    screenshot(&c, "09-selfcal").await;

    // Stiffness: the gravity sag map and the load cases, run from their view.
    open_tab(&c, &base, campaign, "stiffness").await;
    c.find(Locator::Css("#run-loadcases"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(
        &c,
        "the load cases",
        "document.getElementById('chart-loadcases')?.dataset.drawn > 0",
    )
    .await;
    assert_drawn(&c, "chart-loadcases", 16).await; // 8 cases x (measured, modelled)
    c.find(Locator::Css("#run-gravity_map"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(
        &c,
        "the gravity map",
        "document.getElementById('chart-gravity-map')?.dataset.drawn > 0",
    )
    .await;
    assert_drawn(&c, "chart-gravity-map", 500).await;
    assert_drawn(&c, "chart-gravity-vertical", 500).await;
    screenshot(&c, "09-stiffness").await;

    // Keyboard: the tabs are reachable and move with the arrow keys.
    open_tab(&c, &base, campaign, "data").await;
    js(&c, "document.querySelector('#tab-data').focus(); document.querySelector('#tab-data').dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowRight', bubbles: true})); return 0;").await;
    until(
        &c,
        "the next tab by keyboard",
        "document.querySelector('#tab-deviations[aria-selected=true]')",
    )
    .await;

    // Phone width: no horizontal scrolling of the page, charts fit.
    c.set_window_size(390, 844).await.unwrap();
    open_tab(&c, &base, campaign, "accuracy").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let overflow = js(
        &c,
        "return document.documentElement.scrollWidth - window.innerWidth;",
    )
    .await;
    assert!(
        overflow.as_i64().unwrap_or(99) <= 1,
        "page wider than the phone by {overflow} px"
    );
    assert_drawn(&c, "chart-iso", 10).await;
    screenshot(&c, "10-phone-accuracy").await;

    let errors = js(&c, "return window.paracalErrors;").await;
    assert_eq!(errors, json!([]), "page errors");
    c.close().await.unwrap();
}
