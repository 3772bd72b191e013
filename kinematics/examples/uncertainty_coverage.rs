//! How well the reported standard deviations cover the truth: 300 simulated campaigns
//! (thesis arm-1 truth, boundary poses, CMM 0.02 mm, encoder noise of Table 6-1 scaled by the
//! first argument), RMS of the z-scores (value - truth) / std per parameter, and the count
//! outside 3 std. Run: cargo run --release -p kinematics --example uncertainty_coverage -- 1 hybrid
#![allow(clippy::needless_range_loop)]

use kinematics::dataset::arm_data;
use kinematics::identify::{identify_with_replicates, IdentifyOptions};
use kinematics::paragrip::boundary_poses_deg;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use kinematics::ParameterSet;
fn main() {
    let enc: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(1.0);
    let name = std::env::args().nth(2).unwrap_or("hybrid".into());
    let model = kinematics::model_by_name(&name).unwrap();
    let n = model.parameters().len();
    let mut sum2 = vec![0.0; n];
    let mut cnt = 0;
    let mut over3 = 0;
    let mut tot = 0;
    for seed in 0..300 {
        let truth = thesis_arm1(&name, model.parameters()).unwrap();
        let count = if name == "serial" { 12 } else { 15 };
        let mut spec = SimulationSpec::paragrip(
            boundary_poses_deg(count)
                .iter()
                .map(|q| q.to_vec())
                .collect(),
            seed,
        );
        spec.encoder_noise_deg = spec.encoder_noise_deg.iter().map(|s| s * enc).collect();
        let c = simulate(model.as_ref(), &truth.si(), &spec).unwrap();
        let d = arm_data(&c, None, model.as_ref()).unwrap();
        let rep: Vec<_> = d
            .identification
            .iter()
            .chain(&d.reference)
            .cloned()
            .collect();
        let id = identify_with_replicates(
            model.as_ref(),
            &ParameterSet::nominal(model.parameters()),
            &d.identification,
            &rep,
            &IdentifyOptions::default(),
        )
        .unwrap();
        for i in 0..n {
            if let Some(s) = id.std[i] {
                let z = (id.params.values[i] - truth.values[i]) / s;
                sum2[i] += z * z;
                tot += 1;
                if z.abs() > 3.0 {
                    over3 += 1;
                }
            }
        }
        cnt += 1;
    }
    for i in 0..n {
        println!(
            "{:8} z_rms {:.3}",
            model.parameters()[i].name,
            (sum2[i] / cnt as f64).sqrt()
        );
    }
    println!("over3 {over3} of {tot}");
}
