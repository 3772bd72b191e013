//! Speed of the self-calibration (issue targets on the 2-core machine: one identification
//! under 5 ms; a 1,000-trial Monte Carlo study under 10 s on 2 cores). Data: the built-in
//! 3-arm system, the thesis' tolerances (grasp points 3 mm, wrist offsets 0.48 deg, encoder
//! noise of Table 6-1, arm accuracy of Table 6-2, serial level 2), the 12 manual poses.

use criterion::{criterion_group, criterion_main, Criterion};
use kinematics::campaign::parse_selfcal;
use kinematics::selfcal::identify::{identify, Problem, SelfcalIdentifyOptions, Solver};
use kinematics::selfcal::montecarlo::{simulate_readings, Noise, StudyOptions, Truth};
use kinematics::selfcal::system::builtin;
use kinematics::selfcal::{identify_report, simulate_report, write_poses_csv, PoseSet};
use rand::rngs::StdRng;
use rand::SeedableRng;

mod common;

use common::Scoped;
use kinematics::runner::Sequential;

fn benches(c: &mut Criterion) {
    let system = builtin(3);
    let mut rng = StdRng::seed_from_u64(1);
    let truth = Truth::draw(&system, 3.0, 0.48, &mut rng);
    let noise = Noise {
        arm_sigma_mm: system.spec.accuracy.calibrated_mm,
        encoder_sigma_deg: kinematics::selfcal::montecarlo::ENCODER_SIGMA_DEG,
    };
    let readings = simulate_readings(
        &system,
        &truth,
        &system.identification_poses,
        &noise,
        &mut rng,
    )
    .expect("simulate");
    for (name, solver) in [
        ("lm", Solver::LevenbergMarquardt),
        ("nm", Solver::NelderMead),
    ] {
        let opts = SelfcalIdentifyOptions {
            solver,
            ..Default::default()
        };
        c.bench_function(&format!("selfcal identify 3 arms 12 poses, {name}"), |b| {
            b.iter(|| {
                let p = Problem::new(&system, &readings, &opts).expect("problem");
                identify(&p).expect("identify")
            })
        });
    }
    let rows = parse_selfcal(&write_poses_csv(&system, &readings)).expect("csv");
    let opts = SelfcalIdentifyOptions::default();
    c.bench_function(
        "selfcal identify report (with prediction and recommended poses)",
        |b| b.iter(|| identify_report(&system, &rows, &opts).expect("report")),
    );

    let mut group = c.benchmark_group("selfcal study");
    group.sample_size(10);
    let study = StudyOptions::thesis(&system, 1000, 1);
    group.bench_function("1000 trials, 2 threads", |b| {
        b.iter(|| simulate_report(&system, &study, PoseSet::Manual, &Scoped(2)).expect("study"))
    });
    group.bench_function("1000 trials, 1 thread", |b| {
        b.iter(|| simulate_report(&system, &study, PoseSet::Manual, &Sequential).expect("study"))
    });
    group.finish();
}

criterion_group!(selfcal, benches);
criterion_main!(selfcal);
