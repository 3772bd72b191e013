//! The CMM preprocessing view in a real browser (headless Chromium by chromedriver, as in
//! `dashboard.rs`, with the helpers of `browser.rs`): upload the raw files of a
//! campaign through the page (a bad one first: its errors in place, nothing stored), run
//! sphere_fit, register, reduce and drift from their buttons, assert that every picture is
//! drawn (marks and canvas pixels), store the reduced campaign, and screenshot to
//! `test-artifacts/dashboard/measure-*.png`.
//!
//! Needs `chromedriver`, `chromium` and the wasm module in `static/pkg` (`cargo xtask web`);
//! skipped without them unless PARACAL_REQUIRE_BROWSER=1.

use std::path::Path;
use std::time::Duration;

use fantoccini::Client;
use serde_json::json;

use super::browser::{
    self, assert_drawn, browser, click, js, open_dashboard, open_tab, screenshot, until, workspace,
};
use super::common::TestServer;
use super::measure_jobs::{leds_csv, marks_files, raw_bursts_csv, reference_csv, truth};

/// Chooses the kind and the file in the upload form of the view.
async fn choose_raw_file(c: &Client, kind: &str, path: &Path) {
    js(
        c,
        &format!("document.querySelector('#raw-kind').value = '{kind}'; return 0;"),
    )
    .await;
    browser::choose_file(c, "#raw-file", path).await;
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
    if browser::skip() {
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let campaign = server.create_campaign("CMM preprocessing").await;
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    let base = format!("{}/", server.base);
    open_dashboard(&c, &base).await;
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
    choose_raw_file(&c, "leds", &bad).await;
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
        choose_raw_file(&c, kind, &path).await;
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
