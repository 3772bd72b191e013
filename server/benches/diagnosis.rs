//! Speed of the loop (issue 15), run with `cargo bench -p paracal --bench diagnosis`:
//!
//! 1. `diagnose --model ur10` on the 8,337 poses of Landgraf's series A, target under 30 s on
//!    2 cores. The file is read from `../shared/data` (not part of the repository); without
//!    it this case says so and is skipped.
//! 2. The diagnosis of a 60-pose PARAGRIP campaign (hybrid model, random poses simulated
//!    with the thesis' arm 1 truth and its CMM and encoder noise), target under 1 s.
//! 3. `identify` of 15 hybrid poses, target under 0.6 ms (`elapsed_ms`, the figure the
//!    report gives).
//!
//! Each case runs through the workflow functions the CLI and the jobs call, with the
//! server's thread pool, and prints every run's wall time and the median.

use std::path::PathBuf;
use std::time::Instant;

use kinematics::campaign::Campaign;
use kinematics::paragrip::Workspace;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use kinematics::workflow::{diagnose, identify, DiagnoseRequest, IdentifyRequest};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn clock() -> impl Fn() -> f64 {
    let t0 = Instant::now();
    move || t0.elapsed().as_secs_f64() * 1e3
}

fn time_diagnosis(
    label: &str,
    req: &DiagnoseRequest,
    campaign: &Campaign,
    runs: usize,
    target_s: f64,
) {
    let threads = paracal::parallel::Threads::default();
    let mut wall = Vec::new();
    for run in 0..runs {
        let t0 = Instant::now();
        let report = diagnose(req, campaign, None, &threads, &clock()).expect("diagnose");
        let s = t0.elapsed().as_secs_f64();
        println!(
            "{label}: run {} {:.2} s wall, effects {:?}, unexplained {}",
            run + 1,
            s,
            report.effects,
            report.unexplained
        );
        wall.push(s);
    }
    let m = median(wall);
    println!(
        "{label}: median {m:.2} s over {runs} runs (target under {target_s} s): {}",
        if m < target_s { "met" } else { "NOT met" }
    );
}

fn ur10_series_a() -> Option<Campaign> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/ur10-landgraf/Series_A/measurements_grid_train.csv");
    let text = std::fs::read_to_string(&path).ok()?;
    let model = kinematics::mdh::builtin("ur10").expect("ur10");
    let imported = kinematics::import::landgraf(&text, &model).expect("series A imports");
    Some(imported.campaign)
}

fn paragrip_campaign(poses: usize) -> Campaign {
    let model = kinematics::model_by_name("hybrid").expect("hybrid");
    let truth = thesis_arm1("hybrid", model.parameters()).expect("truth");
    let q = Workspace::default()
        .random_deg(poses, 7)
        .iter()
        .map(|q| q.to_vec())
        .collect();
    let mut spec = SimulationSpec::paragrip(q, 1);
    spec.reference_poses_deg.clear();
    simulate(model.as_ref(), &truth.si(), &spec).expect("simulate")
}

fn main() {
    println!(
        "threads: {} (available parallelism)",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    match ur10_series_a() {
        Some(c) => {
            let req = DiagnoseRequest {
                model: Some("ur10".into()),
                ..Default::default()
            };
            println!("UR10 series A: {} poses", c.rows.len());
            time_diagnosis("diagnose ur10, series A", &req, &c, 3, 30.0);
        }
        None => println!(
            "diagnose ur10, series A: SKIPPED, ../shared/data/ur10-landgraf/Series_A is absent"
        ),
    }

    let c60 = paragrip_campaign(60);
    let req = DiagnoseRequest {
        model: Some("hybrid".into()),
        ..Default::default()
    };
    time_diagnosis("diagnose hybrid, 60 poses", &req, &c60, 5, 1.0);

    let c15 = paragrip_campaign(15);
    let req = IdentifyRequest {
        model: Some("hybrid".into()),
        ..Default::default()
    };
    let mut ms = Vec::new();
    for _ in 0..200 {
        ms.push(identify(&req, &c15, &clock()).expect("identify").elapsed_ms);
    }
    let m = median(ms.clone());
    let first = ms[0];
    println!(
        "identify hybrid, 15 poses: elapsed_ms median {m:.3} ms over 200 runs, first run \
         {first:.3} ms (target under 0.6 ms): {}",
        if m < 0.6 { "met" } else { "NOT met" }
    );
}
