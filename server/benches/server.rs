//! Server benchmarks of issue 7, run with `cargo bench -p paracal --bench server`:
//!
//! 1. a 100,000-row upload (validation of the whole file and storage of the file and its rows
//!    in one transaction), target under 2 s;
//! 2. `GET /api/campaigns` with 50 concurrent clients, target p99 under 10 ms: measured with
//!    `wrk` (Debian's package) or `oha` (crates.io) when one is on the PATH, and always with
//!    the built-in loop below (50 keep-alive clients) as a cross-check.
//!
//! The server runs in this process on 127.0.0.1:0 with a temporary database file, like the
//! tests. All traffic is loopback, bounded in count and time.

use std::process::Command;
use std::time::{Duration, Instant};

use kinematics::campaign::write_campaign;
use kinematics::paragrip::Workspace;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use paracal::http::{app, AppState, Config};
use serde_json::{json, Value};

const CLIENTS: usize = 50;
const LOAD_SECONDS: u64 = 10;

fn main() {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("runtime");
    runtime.block_on(run());
}

fn big_csv(rows: usize) -> String {
    let model = kinematics::model_by_name("hybrid").expect("hybrid");
    let truth = thesis_arm1("hybrid", model.parameters()).expect("truth");
    // The five reference poses with 30 cycles make 150 rows; the rest are random poses.
    let poses = Workspace::default()
        .random_deg(rows - 150, 1)
        .iter()
        .map(|q| q.to_vec())
        .collect();
    let spec = SimulationSpec::paragrip(poses, 1);
    let campaign = simulate(model.as_ref(), &truth.si(), &spec).expect("simulate");
    assert_eq!(campaign.rows.len(), rows);
    write_campaign(&campaign)
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

async fn run() {
    // The upload handler logs how its time splits (reading, validation, storage).
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new(
            "paracal::http::measurements=debug",
        ))
        .with_writer(std::io::stdout)
        .with_ansi(false)
        .without_time()
        .with_target(false)
        .try_init();
    let dir = tempfile::tempdir().expect("temp dir");
    let mut config = Config::new(format!(
        "sqlite://{}",
        dir.path().join("bench.db").display()
    ));
    config.static_dir = dir.path().join("static");
    let state = AppState::new(config).await.expect("state");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let base = format!("http://{}", listener.local_addr().expect("addr"));
    let router = app(state.clone());
    tokio::spawn(async move {
        let _ = axum::serve(listener, router).await;
    });
    let client = reqwest::Client::builder()
        .no_proxy()
        .build()
        .expect("client");

    // --- 1. 100,000-row upload --------------------------------------------------------
    let csv = big_csv(100_000);
    println!(
        "upload: 100000 rows, {:.1} MB, {} cores",
        csv.len() as f64 / 1e6,
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    );
    let t = Instant::now();
    let r = client
        .post(format!("{base}/api/validate"))
        .header("content-type", "text/csv")
        .body(csv.clone())
        .send()
        .await
        .expect("validate");
    assert_eq!(r.status(), 200);
    println!(
        "  validate only (POST /api/validate): {:.0} ms",
        ms(t.elapsed())
    );
    let mut times = Vec::new();
    for k in 0..3 {
        let r = client
            .post(format!("{base}/api/campaigns"))
            .json(&json!({"name": format!("big {k}")}))
            .send()
            .await
            .expect("campaign");
        let id = r.json::<Value>().await.expect("json")["id"]
            .as_i64()
            .expect("id");
        let t = Instant::now();
        let r = client
            .post(format!("{base}/api/campaigns/{id}/measurements"))
            .header("content-type", "text/csv")
            .body(csv.clone())
            .send()
            .await
            .expect("upload");
        let dt = t.elapsed();
        assert_eq!(r.status(), 201, "{}", r.text().await.unwrap_or_default());
        println!(
            "  upload {} (POST .../measurements, stored): {:.0} ms",
            k + 1,
            ms(dt)
        );
        times.push(dt);
    }
    times.sort();
    println!(
        "  => median {:.0} ms, worst {:.0} ms (target < 2000 ms)",
        ms(times[1]),
        ms(times[2])
    );

    // --- 2. GET /api/campaigns under load ---------------------------------------------
    // A lab-sized list: the demo, the three big campaigns and 46 small ones with a file and
    // a job each.
    let small = {
        let model = kinematics::model_by_name("hybrid").expect("hybrid");
        let truth = thesis_arm1("hybrid", model.parameters()).expect("truth");
        let poses = kinematics::paragrip::boundary_poses_deg(15)
            .iter()
            .map(|q| q.to_vec())
            .collect();
        let c = simulate(
            model.as_ref(),
            &truth.si(),
            &SimulationSpec::paragrip(poses, 2),
        )
        .expect("simulate");
        write_campaign(&c)
    };
    for k in 0..46 {
        let r = client
            .post(format!("{base}/api/campaigns"))
            .json(&json!({"name": format!("campaign {k}")}))
            .send()
            .await
            .expect("campaign");
        let id = r.json::<Value>().await.expect("json")["id"]
            .as_i64()
            .expect("id");
        let r = client
            .post(format!("{base}/api/campaigns/{id}/measurements"))
            .header("content-type", "text/csv")
            .body(small.clone())
            .send()
            .await
            .expect("upload");
        assert_eq!(r.status(), 201);
        let r = client
            .post(format!("{base}/api/campaigns/{id}/jobs"))
            .json(&json!({"kind": "identify"}))
            .send()
            .await
            .expect("job");
        assert_eq!(r.status(), 202);
    }
    // Let the jobs finish so the load test measures reads alone.
    let t = Instant::now();
    loop {
        let r = client
            .get(format!("{base}/api/jobs?status=queued"))
            .send()
            .await
            .expect("jobs");
        let queued: Vec<Value> = r.json().await.expect("json");
        let r = client
            .get(format!("{base}/api/jobs?status=running"))
            .send()
            .await
            .expect("jobs");
        let running: Vec<Value> = r.json().await.expect("json");
        if queued.is_empty() && running.is_empty() || t.elapsed() > Duration::from_secs(120) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let url = format!("{base}/api/campaigns");
    let body = client
        .get(&url)
        .send()
        .await
        .expect("get")
        .bytes()
        .await
        .expect("body");
    println!(
        "\nGET /api/campaigns: 50 campaigns, {} bytes per answer, {CLIENTS} concurrent clients, {LOAD_SECONDS} s",
        body.len()
    );

    // An external load tool, when installed (it runs in its own process, so it blocks
    // nothing here; the server keeps serving on this runtime).
    let tool = ["wrk", "oha"]
        .into_iter()
        .find(|t| Command::new(t).arg("--version").output().is_ok());
    match tool {
        Some("wrk") => {
            let url = url.clone();
            let out = tokio::task::spawn_blocking(move || {
                Command::new("wrk")
                    .args([
                        "-t2",
                        &format!("-c{CLIENTS}"),
                        &format!("-d{LOAD_SECONDS}s"),
                    ])
                    .args(["--latency", &url])
                    .output()
            })
            .await
            .expect("join")
            .expect("wrk");
            println!("--- wrk -t2 -c{CLIENTS} -d{LOAD_SECONDS}s --latency");
            print!("{}", String::from_utf8_lossy(&out.stdout));
        }
        Some(tool) => {
            let url = url.clone();
            let out = tokio::task::spawn_blocking(move || {
                Command::new(tool)
                    .args([
                        "-c",
                        &CLIENTS.to_string(),
                        "-z",
                        &format!("{LOAD_SECONDS}s"),
                    ])
                    .args(["--no-tui", &url])
                    .output()
            })
            .await
            .expect("join")
            .expect("oha");
            println!("--- oha -c {CLIENTS} -z {LOAD_SECONDS}s");
            print!("{}", String::from_utf8_lossy(&out.stdout));
        }
        None => println!("(no wrk or oha on the PATH: built-in loop only)"),
    }

    // Built-in: 50 clients, each its own keep-alive connection, for LOAD_SECONDS.
    let end = Instant::now() + Duration::from_secs(LOAD_SECONDS);
    let tasks: Vec<_> = (0..CLIENTS)
        .map(|_| {
            let url = url.clone();
            tokio::spawn(async move {
                let client = reqwest::Client::builder()
                    .no_proxy()
                    .pool_max_idle_per_host(1)
                    .build()
                    .expect("client");
                let mut lat = Vec::new();
                while Instant::now() < end {
                    let t = Instant::now();
                    let r = client.get(&url).send().await.expect("get");
                    assert_eq!(r.status(), 200);
                    let _ = r.bytes().await.expect("body");
                    lat.push(t.elapsed());
                }
                lat
            })
        })
        .collect();
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.expect("join"));
    }
    all.sort();
    println!(
        "--- built-in loop ({CLIENTS} reqwest clients in the server's own process)\n  \
         {} requests, {:.0} req/s, p50 {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.2} ms \
         (target p99 < 10 ms)",
        all.len(),
        all.len() as f64 / LOAD_SECONDS as f64,
        ms(percentile(&all, 0.5)),
        ms(percentile(&all, 0.9)),
        ms(percentile(&all, 0.99)),
        ms(*all.last().expect("requests"))
    );
}
