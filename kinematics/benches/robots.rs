//! Speed of the serial-robot path (issue target: UR5 identification on 1000 poses under
//! 100 ms). Data: a simulated UR5 campaign, random truth of the default free parameters,
//! tracker noise 0.015 mm, encoder noise 0.001 deg, random joint configurations.

use criterion::{criterion_group, criterion_main, Criterion};
use kinematics::dataset::arm_data;
use kinematics::identify::{identify, IdentifyOptions};
use kinematics::mdh::builtin;
use kinematics::simulate::{random_truth, simulate, SimulationSpec};
use kinematics::{Model, Observation, ParameterSet};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn benches(c: &mut Criterion) {
    let ur5 = builtin("ur5").expect("ur5");
    let mut rng = StdRng::seed_from_u64(1);
    let poses: Vec<Vec<f64>> = (0..1000)
        .map(|_| (0..6).map(|_| rng.random_range(-160.0..160.0)).collect())
        .collect();
    let truth = random_truth(ur5.parameters(), 3);
    let spec = SimulationSpec {
        identification_poses_deg: poses,
        reference_poses_deg: vec![],
        cmm_noise_mm: [0.015; 3],
        encoder_noise_deg: vec![0.001; 6],
        repeatability_deg: 0.0,
        ..SimulationSpec::paragrip(vec![], 2)
    };
    let campaign = simulate(&ur5, &truth.si(), &spec).expect("simulate");
    let samples = arm_data(&campaign, None, &ur5)
        .expect("arm data")
        .identification;
    let start = ParameterSet::nominal(ur5.parameters());
    let opts = IdentifyOptions::default();
    c.bench_function("identify ur5, 1000 poses", |b| {
        b.iter(|| identify(&ur5, &start, &samples, &opts).expect("identify"))
    });

    let p = truth.si();
    let cols = start.free_indices();
    let obs = Observation::from_joints(vec![0.3, -1.2, 1.0, -0.5, 0.8, 0.1]);
    c.bench_function("ur5 position_jacobian, 25 columns", |b| {
        b.iter(|| ur5.position_jacobian(&p, &obs, &cols))
    });
}

criterion_group!(robots, benches);
criterion_main!(robots);
