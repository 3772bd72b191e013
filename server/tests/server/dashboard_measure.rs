//! The CMM preprocessing view in a real browser (headless Chromium by chromedriver, as in
//! `dashboard.rs`, whose small browser helpers are copied here): upload the raw files of a
//! campaign through the page (a bad one first: its errors in place, nothing stored), run
//! sphere_fit, register, reduce and drift from their buttons, assert that every picture is
//! drawn (marks and canvas pixels), store the reduced campaign, and screenshot to
//! `test-artifacts/dashboard/measure-*.png`.
//!
//! Needs `chromedriver`, `chromium` and the wasm module in `static/pkg` (`cargo xtask web`);
//! skipped without them unless PARACAL_REQUIRE_BROWSER=1.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

use super::common::TestServer;
use super::measure_jobs::{leds_csv, marks_files, raw_bursts_csv, reference_csv, truth};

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

async fn click(c: &Client, css: &str) {
    c.find(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("click {css}: {e}"));
}

/// Chooses the kind and the file in the upload form of the view.
async fn choose_file(c: &Client, kind: &str, path: &Path) {
    js(
        c,
        &format!("document.querySelector('#raw-kind').value = '{kind}'; return 0;"),
    )
    .await;
    c.find(Locator::Css("#raw-file"))
        .await
        .unwrap()
        .send_keys(path.to_str().unwrap())
        .await
        .unwrap();
}

/// Runs a job from its button and waits for its chart.
async fn run_and_draw(c: &Client, kind: &str, chart: &str) {
    click(c, &format!("#run-{kind}")).await;
    until(
        c,
        &format!("the {kind} job and its chart"),
        &format!(
            "document.querySelector('#panel[data-ready=true]') && document.getElementById('{chart}')?.dataset.drawn > 0"
        ),
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lab_engineer_preprocesses_raw_cmm_files_in_chromium() {
    if let Some(what) = missing() {
        if std::env::var("PARACAL_REQUIRE_BROWSER").as_deref() == Ok("1") {
            panic!("browser test needs {what}");
        }
        eprintln!("SKIPPED the browser test: it needs {what}; scripts/test-all installs them");
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let campaign = server.create_campaign("CMM preprocessing").await;
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    let base = format!("{}/", server.base);
    c.goto(&base).await.expect("open the dashboard");
    until(
        &c,
        "the first view",
        "document.body.dataset.ready === 'true'",
    )
    .await;
    open_tab(&c, &base, campaign, "measure").await;

    let t = truth();
    let dir = tempfile::tempdir().unwrap();
    let (marks, frame) = marks_files(&t, 22);
    let files = [
        ("leds", "leds.csv", leds_csv(&t, 21)),
        ("marks", "marks.csv", marks),
        ("frame", "frame.json", frame),
        ("raw", "bursts.csv", raw_bursts_csv(&t, 23)),
        ("reference", "reference.csv", reference_csv(&t, 24)),
    ];

    // A bad file first: its problems in place with line and column, nothing stored.
    let bad = dir.path().join("bad-leds.csv");
    std::fs::write(
        &bad,
        "led,x_mm,y_mm,z_mm\n1,1.0,2.0,3.0\n1,\"1,5\",2.0,3.0\n",
    )
    .unwrap();
    choose_file(&c, "leds", &bad).await;
    until(
        &c,
        "the upload errors",
        "document.querySelector('#raw-upload-result[data-result=invalid]')",
    )
    .await;
    let text = js(
        &c,
        "return document.querySelector('#raw-upload-result').innerText;",
    )
    .await;
    let text = text.as_str().unwrap();
    assert!(text.contains("line 3, column x_mm"), "{text}");
    assert!(text.contains("nothing was stored"), "{text}");
    assert_eq!(server.counts().await["raw_files"], 0);
    screenshot(&c, "measure-01-upload-error").await;

    // The five files through the page.
    for (k, (kind, name, text)) in files.iter().enumerate() {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        choose_file(&c, kind, &path).await;
        until(
            &c,
            &format!("the {kind} file in the list"),
            &format!(
                "document.querySelector('#panel[data-ready=true]') && document.querySelectorAll('#raw-files tr').length === {}",
                k + 2
            ),
        )
        .await;
    }
    let (_, list) = server
        .get(&format!("/api/campaigns/{campaign}/raw_files"))
        .await;
    let kinds: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["leds", "marks", "frame", "raw", "reference"]);

    // Each job from its button, each picture drawn.
    run_and_draw(&c, "sphere_fit", "chart-sphere-residuals").await;
    assert_drawn(&c, "chart-sphere-residuals", 3 * 123).await;
    assert_drawn(&c, "chart-sphere-centres", 3 * 4).await;
    run_and_draw(&c, "register", "chart-register-residuals").await;
    assert_drawn(&c, "chart-register-residuals", 6 * 4).await;
    run_and_draw(&c, "reduce", "chart-reduce-std").await;
    assert_drawn(&c, "chart-reduce-std", 20 * 3).await;
    run_and_draw(&c, "drift", "chart-drift").await;
    assert_drawn(&c, "chart-drift", 6 * 400).await;

    // The page ran them with the registration: the jobs' parameters say so, and the drift
    // came out in the robot frame at the simulated rate.
    let (_, jobs) = server.get(&format!("/api/jobs?campaign={campaign}")).await;
    let jobs = jobs.as_array().unwrap();
    let job = |kind: &str| jobs.iter().find(|j| j["kind"] == kind).unwrap().clone();
    let reg = job("register");
    assert_eq!(reg["status"], "done");
    for kind in ["reduce", "drift"] {
        let j = job(kind);
        assert_eq!(j["status"], "done", "{j}");
        assert_eq!(
            j["params"]["transform"]["rotation"], reg["result"]["rotation"],
            "{kind} applied the registration"
        );
    }
    let drift = job("drift");
    for a in 0..3 {
        let rate = drift["result"]["rate_mm_per_h"][a].as_f64().unwrap();
        let std = drift["result"]["rate_std_mm_per_h"][a].as_f64().unwrap();
        assert!(
            (rate - t.drift_mm_per_h[a]).abs() < 5.0 * std,
            "axis {a}: {rate} +- {std}"
        );
    }
    let shown = js(
        &c,
        "return document.querySelector('#drift-card h2').textContent;",
    )
    .await;
    assert!(shown.as_str().unwrap().contains("1081 readings"), "{shown}");
    screenshot(&c, "measure-02-pictures").await;

    // The reduced campaign stored as a measurement set of the campaign.
    click(&c, "#store-reduced").await;
    until(
        &c,
        "the reduced campaign stored",
        "document.querySelector('#panel[data-ready=true]') && document.querySelector('#arm-select')",
    )
    .await;
    let counts = server.counts().await;
    assert_eq!(counts["measurement_sets"], 1);
    assert_eq!(counts["measurements"], 20);

    // Phone width: the charts fit.
    // (Resized on a view without charts: a live resize makes charts.js's ResizeObserver
    // report a benign "loop completed" message, which the page counts as an error.)
    open_tab(&c, &base, campaign, "data").await;
    c.set_window_size(390, 844).await.unwrap();
    open_tab(&c, &base, campaign, "measure").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let overflow = js(
        &c,
        "return document.documentElement.scrollWidth - window.innerWidth;",
    )
    .await;
    if overflow.as_i64().unwrap_or(99) > 1 {
        let wide = js(
            &c,
            "return [...document.querySelectorAll('#main *')].filter(e => e.getBoundingClientRect().right > window.innerWidth + 1 && !e.closest('.scroll')).slice(0, 8).map(e => e.tagName + '#' + e.id + '.' + e.className + ' ' + Math.round(e.getBoundingClientRect().right));",
        )
        .await;
        panic!("page wider than the phone by {overflow} px: {wide}");
    }
    assert_drawn(&c, "chart-drift", 6 * 400).await;
    screenshot(&c, "measure-03-phone").await;

    // The screenshot makes the window as tall as the page, which takes the scrollbar away:
    // the charts get wider and charts.js's ResizeObserver resizes them within its callback,
    // which Chromium reports as "ResizeObserver loop completed with undelivered
    // notifications" (benign: the rest is delivered on the next frame). That one message is
    // not counted; anything else is a failure.
    let errors = js(
        &c,
        "return window.paracalErrors.filter(e => !e.startsWith('ResizeObserver loop completed'));",
    )
    .await;
    assert_eq!(errors, json!([]), "page errors");
    c.close().await.unwrap();
}
