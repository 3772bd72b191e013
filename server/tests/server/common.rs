//! Helpers: a real server on 127.0.0.1:0 with a temporary database file (in this process, or
//! the built `paracal` binary as a child), simulated campaign files, polling.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use kinematics::campaign::write_campaign;
use kinematics::paragrip::boundary_poses_deg;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use paracal::http::{app, db, AppState, Config};
use serde_json::Value;

/// Held by the tests that measure a time (a cancel within a second) and by the load test,
/// so that the one never runs beside the other on a 2-core machine.
pub static QUIET: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

pub fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .no_proxy()
        .timeout(Duration::from_secs(120))
        .build()
        .expect("client")
}

/// A server in this process: the real router and job runner on a real socket.
pub struct TestServer {
    pub base: String,
    pub client: reqwest::Client,
    pub state: AppState,
    pub dir: tempfile::TempDir,
}

impl TestServer {
    /// No demo campaign (so counts start at zero), otherwise the defaults.
    pub async fn start() -> TestServer {
        Self::start_with(|_| {}).await
    }

    pub async fn start_with(change: impl FnOnce(&mut Config)) -> TestServer {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut config = Config::new(super::engine::new_database(dir.path()));
        config.demo = false;
        config.static_dir = dir.path().join("static");
        change(&mut config);
        Self::start_config(config, dir).await
    }

    pub async fn start_config(config: Config, dir: tempfile::TempDir) -> TestServer {
        // The server's log in the test's output, with RUST_LOG=paracal=debug say.
        if std::env::var_os("RUST_LOG").is_some() {
            let _ = tracing_subscriber::fmt()
                .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
                .with_test_writer()
                .try_init();
        }
        let state = AppState::new(config).await.expect("state");
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let router =
            app(state.clone()).into_make_service_with_connect_info::<std::net::SocketAddr>();
        tokio::spawn(async move {
            let _ = axum::serve(listener, router).await;
        });
        TestServer {
            base: format!("http://{addr}"),
            client: client(),
            state,
            dir,
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// Rows of every table, read from the database file.
    pub async fn counts(&self) -> BTreeMap<String, i64> {
        db::table_counts(&self.state.db)
            .await
            .expect("counts")
            .into_iter()
            .collect()
    }

    pub async fn create_campaign(&self, name: &str) -> i64 {
        let r = self
            .client
            .post(self.url("/api/campaigns"))
            .json(&serde_json::json!({"name": name, "description": "test"}))
            .send()
            .await
            .expect("create");
        assert_eq!(r.status(), 201);
        r.json::<Value>().await.expect("json")["id"]
            .as_i64()
            .expect("id")
    }

    pub async fn upload(&self, campaign: i64, csv: &str) -> reqwest::Response {
        self.client
            .post(self.url(&format!("/api/campaigns/{campaign}/measurements")))
            .header("content-type", "text/csv")
            .body(csv.to_string())
            .send()
            .await
            .expect("upload")
    }

    pub async fn submit(&self, campaign: i64, body: Value) -> reqwest::Response {
        self.client
            .post(self.url(&format!("/api/campaigns/{campaign}/jobs")))
            .json(&body)
            .send()
            .await
            .expect("submit")
    }

    pub async fn get(&self, path: &str) -> (u16, Value) {
        get_json(&self.client, &self.url(path)).await
    }

    /// Submits a job and waits until it is done (failing the test otherwise); its view.
    pub async fn run_job(&self, campaign: i64, body: Value) -> Value {
        let r = self.submit(campaign, body.clone()).await;
        let status = r.status();
        let text = r.text().await.expect("body");
        assert_eq!(status, 202, "{body}: {text}");
        let id = serde_json::from_str::<Value>(&text).expect("json")["id"]
            .as_i64()
            .expect("id");
        let done = self.wait_job(id, Duration::from_secs(180)).await;
        assert_eq!(done["status"], "done", "{body}: {done}");
        done
    }

    pub async fn wait_job(&self, id: i64, timeout: Duration) -> Value {
        wait_job(&self.client, &self.base, id, timeout).await
    }
}

pub async fn get_json(client: &reqwest::Client, url: &str) -> (u16, Value) {
    let r = client.get(url).send().await.expect("get");
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

/// Polls a job until it is done, failed or cancelled.
pub async fn wait_job(client: &reqwest::Client, base: &str, id: i64, timeout: Duration) -> Value {
    let t = Instant::now();
    loop {
        let (status, job) = get_json(client, &format!("{base}/api/jobs/{id}")).await;
        assert_eq!(status, 200, "job {id}: {job}");
        if matches!(
            job["status"].as_str(),
            Some("done" | "failed" | "cancelled")
        ) {
            return job;
        }
        assert!(
            t.elapsed() < timeout,
            "job {id} not finished after {timeout:?}: {job}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Polls until the job has the status.
pub async fn wait_status(
    client: &reqwest::Client,
    base: &str,
    id: i64,
    status: &str,
    timeout: Duration,
) -> Value {
    let t = Instant::now();
    loop {
        let (_, job) = get_json(client, &format!("{base}/api/jobs/{id}")).await;
        if job["status"] == status {
            return job;
        }
        assert!(
            t.elapsed() < timeout,
            "job {id} not {status} after {timeout:?}: {job}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A simulated PARAGRIP campaign: the thesis' arm-1 truth, 15 boundary poses, the five
/// reference poses with `reference_cycles` cycles.
pub fn campaign_csv(arm: &str, seed: u64, reference_cycles: u32) -> String {
    let model = kinematics::model_by_name("hybrid").expect("hybrid");
    let truth = thesis_arm1("hybrid", model.parameters()).expect("truth");
    let poses = boundary_poses_deg(15).iter().map(|q| q.to_vec()).collect();
    let mut spec = SimulationSpec::paragrip(poses, seed);
    spec.arm = arm.to_string();
    spec.reference_cycles = reference_cycles;
    let campaign = simulate(model.as_ref(), &truth.si(), &spec).expect("simulate");
    write_campaign(&campaign)
}

/// The `paracal` binary as a child process serving a database file.
pub struct ChildServer {
    pub child: Child,
    pub base: String,
}

impl ChildServer {
    /// Serves the database at `url` (from [`temp_db`]).
    pub fn spawn(url: &str, extra: &[&str]) -> ChildServer {
        let mut child = Command::new(env!("CARGO_BIN_EXE_paracal"))
            .args(["serve", "--bind", "127.0.0.1:0", "--database", url])
            .args(extra)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn paracal serve");
        let base = read_listening(&mut child);
        ChildServer { child, base }
    }

    /// Like a power cut or `kill -9`: no shutdown code runs.
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for ChildServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Reads the child's `listening on http://ADDR` line (waiting at most 60 s).
pub fn read_listening(child: &mut Child) -> String {
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut lines = BufReader::new(stdout).lines();
        if let Some(Ok(line)) = lines.next() {
            let _ = tx.send(line);
        }
        // Keep draining so the child never blocks on a full pipe.
        for _ in lines {}
    });
    let line = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the server printed no 'listening on' line");
    let addr = line
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("unexpected first line: {line}"));
    assert!(addr.starts_with("http://127.0.0.1:"), "{addr}");
    assert!(!addr.ends_with(":0"), "the real port is printed: {addr}");
    addr.to_string()
}

/// Every row of every table as text (each column cast to TEXT, `NULL` for null), the rows of
/// a table sorted; the columns named in `skip` left out of the jobs table (those a running
/// job keeps changing).
pub async fn table_rows(db: &db::Db, skip: &[&str]) -> BTreeMap<String, Vec<String>> {
    let mut out = BTreeMap::new();
    for (table, _) in db::table_counts(db).await.expect("counts") {
        let exprs: Vec<String> = db::columns(db, &table)
            .await
            .expect("columns")
            .into_iter()
            .filter(|c| table != "jobs" || !skip.contains(&c.as_str()))
            .map(|c| format!("COALESCE(CAST({c} AS TEXT), 'NULL')"))
            .collect();
        let sql = format!("SELECT {} FROM {table}", exprs.join(" || '|' || "));
        let got: Vec<(String,)> = sqlx::query_as(&sql).fetch_all(db).await.expect(&sql);
        let mut rows: Vec<String> = got.into_iter().map(|(r,)| r).collect();
        rows.sort();
        out.insert(table, rows);
    }
    out
}

/// A temporary folder and the URL of a new empty database of the test engine.
pub fn temp_db() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().expect("temp dir");
    let url = super::engine::new_database(dir.path());
    (dir, url)
}

/// Runs the `paracal` binary; asserts that it succeeded and returns its standard output.
pub fn paracal(args: &[&str]) -> Vec<u8> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "paracal {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// [`paracal`] for a command that prints JSON.
pub fn paracal_json(args: &[&str]) -> serde_json::Value {
    serde_json::from_slice(&paracal(args)).unwrap()
}
