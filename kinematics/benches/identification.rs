//! Speed of the calibration core (issue targets on the 2-core machine: hybrid 15 poses under
//! 2 ms, serial 12 poses under 0.5 ms). Data: simulated campaigns with the thesis arm-1 truth,
//! CMM noise 0.02 mm and encoder noise of Table 6-1.

use criterion::{criterion_group, criterion_main, Criterion};
use kinematics::accuracy::Sample;
use kinematics::dataset::arm_data;
use kinematics::identify::{identify, IdentifyOptions};
use kinematics::observability::{observability, select_poses, SelectOptions};
use kinematics::paragrip::{boundary_poses_deg, Workspace};
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use kinematics::{Model, Observation, ParameterSet};

fn campaign(model: &dyn Model, poses: Vec<Vec<f64>>) -> Vec<Sample> {
    let truth = thesis_arm1(model.name(), model.parameters()).expect("thesis truth");
    let mut spec = SimulationSpec::paragrip(poses, 1);
    spec.reference_poses_deg.clear();
    let c = simulate(model, &truth.si(), &spec).expect("simulate");
    arm_data(&c, None, model).expect("arm data").identification
}

fn obs(q: &[f64]) -> Observation {
    Observation::from_joints(q.iter().map(|d| d.to_radians()).collect())
}

fn benches(c: &mut Criterion) {
    let hybrid = kinematics::model_by_name("hybrid").expect("hybrid");
    let serial = kinematics::model_by_name("serial").expect("serial");
    let opts = IdentifyOptions::default();
    let boundary = |n| {
        boundary_poses_deg(n)
            .iter()
            .map(|q| q.to_vec())
            .collect::<Vec<_>>()
    };

    let h15 = campaign(hybrid.as_ref(), boundary(15));
    let hstart = ParameterSet::nominal(hybrid.parameters());
    c.bench_function("identify hybrid, 15 poses", |b| {
        b.iter(|| identify(hybrid.as_ref(), &hstart, &h15, &opts).expect("identify"))
    });

    let s12 = campaign(serial.as_ref(), boundary(12));
    let sstart = ParameterSet::nominal(serial.parameters());
    c.bench_function("identify serial, 12 poses", |b| {
        b.iter(|| identify(serial.as_ref(), &sstart, &s12, &opts).expect("identify"))
    });

    let random: Vec<Vec<f64>> = Workspace::default()
        .random_deg(1000, 5)
        .iter()
        .map(|q| q.to_vec())
        .collect();
    let h1000 = campaign(hybrid.as_ref(), random);
    c.bench_function("identify hybrid, 1000 poses", |b| {
        b.iter(|| identify(hybrid.as_ref(), &hstart, &h1000, &opts).expect("identify"))
    });

    let p = hstart.si();
    let cols = hstart.free_indices();
    let poses15: Vec<Observation> = boundary_poses_deg(15).iter().map(|q| obs(q)).collect();
    c.bench_function("observability, 15 poses", |b| {
        b.iter(|| observability(hybrid.as_ref(), &p, &poses15, &cols))
    });

    let grid: Vec<Observation> = Workspace::default()
        .grid_deg(2000)
        .iter()
        .map(|q| obs(q))
        .collect();
    let sel = SelectOptions {
        count: 15,
        min_distance_m: 0.05,
        max_passes: 20,
    };
    let mut g = c.benchmark_group("pose selection");
    g.sample_size(10);
    g.bench_function(format!("15 of {} candidates", grid.len()), |b| {
        b.iter(|| select_poses(hybrid.as_ref(), &p, &grid, &cols, &sel).expect("select"))
    });
    g.finish();

    // Diagnosis of a 60-pose campaign (random workspace poses, 5 x 30 reference cycles,
    // approach directions recorded) with the whole candidate library, one thread.
    let poses: Vec<Vec<f64>> = Workspace::default()
        .random_deg(60, 9)
        .iter()
        .map(|q| q.to_vec())
        .collect();
    let mut spec = SimulationSpec::paragrip(poses, 9);
    spec.random_directions = true;
    let truth = thesis_arm1("hybrid", hybrid.parameters()).expect("truth");
    let diag_campaign = simulate(hybrid.as_ref(), &truth.si(), &spec).expect("simulate");
    let d = arm_data(&diag_campaign, None, hybrid.as_ref()).expect("arm data");
    let mut g = c.benchmark_group("diagnosis");
    g.sample_size(10);
    g.bench_function("60 poses, all candidates, 1 thread", |b| {
        b.iter(|| {
            kinematics::diagnose::diagnose(
                &kinematics::paragrip::HybridModel::new(),
                &hstart,
                "1",
                &d.identification,
                &d.reference,
                &kinematics::diagnose::DiagnoseOptions::default(),
                &kinematics::runner::Sequential,
            )
            .expect("diagnose")
        })
    });
    g.finish();
}

criterion_group!(core, benches);
criterion_main!(core);
