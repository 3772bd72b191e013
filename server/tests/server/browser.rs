//! Helpers of the browser tests (`dashboard.rs`, `dashboard_measure.rs`): chromedriver on a
//! free port driving headless Debian Chromium with a fresh profile, JavaScript evaluation and
//! waiting, full-page screenshots into `test-artifacts/dashboard/`, and the checks that a
//! chart was drawn (its mark count and its canvas pixels).

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn which(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|d| Path::new(d).join(name))
        .find(|p| p.is_file())
}

/// What is missing to run the browser tests, if anything.
pub fn missing() -> Option<String> {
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

pub struct Driver(Child);

/// chromedriver runs in a process group of its own, and the whole group goes with it: the
/// Chromium it started would otherwise outlive it (three browsers were left running by each
/// run of the suite, from the tests that end without closing their session).
///
/// The group is signalled by the system call, not by the `kill` command: procps-ng 4.0.2
/// reads `kill -KILL -12998` as two signal options and no pid, and sends SIGKILL to pid -1,
/// every process the caller may signal. As root that was the whole machine: the CI runner
/// died with exit -1 at the browser tests (strace showed `kill(-1, SIGKILL)` from it).
impl Drop for Driver {
    fn drop(&mut self) {
        if let Ok(group) = libc::pid_t::try_from(self.0.id()) {
            // A group id of 0 or 1 would mean this process's own group or every process.
            if group > 1 {
                // SAFETY: kill(2) takes two integers and touches no memory of ours.
                unsafe { libc::kill(-group, libc::SIGKILL) };
            }
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

pub async fn browser(profile: &Path) -> (Driver, Client) {
    let port = free_port();
    let child = Command::new("chromedriver")
        .arg(format!("--port={port}"))
        .process_group(0)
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

pub async fn js(c: &Client, script: &str) -> Value {
    c.execute(script, vec![]).await.expect(script)
}

/// Waits until `script` (a JS expression) is truthy; returns its value.
pub async fn until(c: &Client, what: &str, script: &str) -> Value {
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
pub async fn screenshot(c: &Client, name: &str) {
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

pub async fn open_tab(c: &Client, base: &str, campaign: i64, tab: &str) {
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
pub async fn chart_ink(c: &Client, id: &str) -> (i64, i64) {
    let drawn = js(
        c,
        &format!("return Number(document.getElementById('{id}')?.dataset.drawn || 0);"),
    )
    .await;
    let ink = js(c, &format!("return window.paracalInk('#{id}');")).await;
    (drawn.as_i64().unwrap_or(0), ink.as_i64().unwrap_or(0))
}

/// Opens the dashboard at `base` and waits until its first view is ready.
pub async fn open_dashboard(c: &Client, base: &str) {
    c.goto(base).await.expect("open the dashboard");
    until(
        c,
        "the first view",
        "document.body.dataset.ready === 'true'",
    )
    .await;
}

/// Signs in on the closed server's sign-in page with `token`; returns who is then shown as
/// signed in.
pub async fn sign_in(c: &Client, token: &str) -> Value {
    until(c, "the sign-in", "document.querySelector('#sign-in-main')").await;
    let input = c.find(Locator::Css("#sign-in-main-token")).await.unwrap();
    input.clear().await.unwrap();
    input.send_keys(token).await.unwrap();
    click(c, "#sign-in-main button[type=submit]").await;
    until(
        c,
        "who is signed in",
        "document.querySelector('#signed-in-as')?.textContent",
    )
    .await
}

/// Clicks the first element matching `css`.
pub async fn click(c: &Client, css: &str) {
    c.find(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("click {css}: {e}"));
}

/// Chooses the file at `path` in the file input matching `css` (as a person picking it in
/// the file dialog: the input's change event fires).
pub async fn choose_file(c: &Client, css: &str, path: &Path) {
    let file = path.to_str().expect("a UTF-8 path");
    c.find(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .send_keys(file)
        .await
        .unwrap_or_else(|e| panic!("choose {file} in {css}: {e}"));
}

/// Clicks a view's run button (`#run-<kind>`) and waits until the chart `chart` is drawn.
pub async fn run_from_view(c: &Client, kind: &str, what: &str, chart: &str) {
    click(c, &format!("#run-{kind}")).await;
    until(
        c,
        what,
        &format!("document.getElementById('{chart}')?.dataset.drawn > 0"),
    )
    .await;
}

pub async fn assert_drawn(c: &Client, id: &str, min_marks: i64) {
    let (marks, ink) = chart_ink(c, id).await;
    assert!(
        marks >= min_marks,
        "chart {id}: {marks} marks drawn, expected at least {min_marks}"
    );
    assert!(ink > 2000, "chart {id}: only {ink} non-background pixels");
}

/// Whether the browser test must be skipped: it prints why. With PARACAL_REQUIRE_BROWSER=1
/// (set by `scripts/test-all`) a missing piece is a failure instead.
pub fn skip() -> bool {
    let Some(what) = missing() else {
        return false;
    };
    if std::env::var("PARACAL_REQUIRE_BROWSER").as_deref() == Ok("1") {
        panic!("browser test needs {what}");
    }
    eprintln!("SKIPPED the browser test: it needs {what}; scripts/test-all installs them");
    true
}
