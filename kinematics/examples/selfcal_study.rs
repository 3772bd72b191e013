//! The numbers of docs/selfcal.md: the verification study (thesis Table 6-3, Figures 6-13,
//! 6-14), Nelder-Mead against least squares, the fourth arm and the one-factor-at-a-time
//! sensitivity. `cargo run --release -p kinematics --example selfcal_study [trials]`.

use std::time::Instant;

use kinematics::runner::Sequential;
use kinematics::selfcal::identify::Solver;
use kinematics::selfcal::montecarlo::StudyOptions;
use kinematics::selfcal::system::{builtin, System};
use kinematics::selfcal::{simulate_report, PoseSet, SimulationReport};

fn run(s: &System, o: &StudyOptions, set: PoseSet) -> (SimulationReport, f64) {
    let t = Instant::now();
    let r = simulate_report(s, o, set, &Sequential).expect("study");
    (r, t.elapsed().as_secs_f64() * 1e3)
}

fn main() {
    let trials: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1000);
    let s3 = builtin(3);
    let base = StudyOptions::thesis(&s3, trials, 1);

    println!("## Table 6-3 ({trials} trials, seed 1, least squares)\n");
    println!("| pose set | O1 | min alpha_S | nominal AP mean / max | before AP mean / max | after AP mean / max | nominal AO mean / max | before AO mean / max | after AO mean / max | R_sc | grasp dev | wrist dev |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for set in [
        PoseSet::Manual,
        PoseSet::Observability,
        PoseSet::ObservabilityAlpha,
    ] {
        let (r, _) = run(&s3, &base, set);
        let a = &r.accuracy;
        println!(
            "| {set:?} | {:.3} | {:.1} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.4} | {:.3} | {:.3} |",
            r.pose_set_quality.o1, r.pose_set_quality.min_alpha_s_deg,
            a.nominal.ap_mean_mm, a.nominal.ap_max_mm, a.before.ap_mean_mm, a.before.ap_max_mm,
            a.after.ap_mean_mm, a.after.ap_max_mm, a.nominal.ao_mean_deg, a.nominal.ao_max_deg,
            a.before.ao_mean_deg, a.before.ao_max_deg, a.after.ao_mean_deg, a.after.ao_max_deg,
            r.r_sc.mean, r.grasp_deviation_mm.mean, r.wrist_deviation_deg.mean
        );
        if set == PoseSet::Manual {
            let d = &a.after.distribution.ap_mean_mm;
            let b = &a.before.distribution.ap_mean_mm;
            println!("|  box after AP mean: q1 {:.3} median {:.3} q3 {:.3} whiskers {:.3}-{:.3}, {} outliers; before: median {:.3}; failed {} |", d.q1, d.median, d.q3, d.whisker_low, d.whisker_high, d.outliers.len(), b.median, r.failed_trials);
        }
    }

    let n_cmp = (trials / 5).max(20);
    println!("\n## Nelder-Mead on R_sc against least squares ({n_cmp} trials, manual set)\n");
    println!(
        "| solver | ms per trial | after AP mean | after AO mean | grasp dev | wrist dev | R_sc |"
    );
    println!("|---|---|---|---|---|---|---|");
    for solver in [Solver::LevenbergMarquardt, Solver::NelderMead] {
        let mut o = StudyOptions::thesis(&s3, n_cmp, 1);
        o.identify.solver = solver;
        let (r, ms) = run(&s3, &o, PoseSet::Manual);
        println!(
            "| {} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} |",
            solver.as_str(),
            ms / n_cmp as f64,
            r.accuracy.after.ap_mean_mm,
            r.accuracy.after.ao_mean_deg,
            r.grasp_deviation_mm.mean,
            r.wrist_deviation_deg.mean,
            r.r_sc.mean
        );
    }

    println!("\n## Arms ({trials} trials, manual set)\n");
    println!("| system | arm models | before AP mean | after AP mean | after AP max | after AO mean | grasp dev | wrist dev | improvement AP |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for arms in [3, 4] {
        let s = builtin(arms);
        for nominal in [false, true] {
            let mut o = StudyOptions::thesis(&s, trials, 1);
            if nominal {
                o.arm_sigma_mm = s.spec.accuracy.nominal_mm;
            }
            let (r, _) = run(&s, &o, PoseSet::Manual);
            println!(
                "| {arms} arms | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1} |",
                if nominal {
                    "nominal (Table 6-2)"
                } else {
                    "calibrated, serial level 2"
                },
                r.accuracy.before.ap_mean_mm,
                r.accuracy.after.ap_mean_mm,
                r.accuracy.after.ap_max_mm,
                r.accuracy.after.ao_mean_deg,
                r.grasp_deviation_mm.mean,
                r.wrist_deviation_deg.mean,
                r.improvement.ap_mean
            );
        }
    }

    let n_ofat = (trials / 3).max(20);
    println!("\n## One factor at a time ({n_ofat} trials per level, manual set)\n");
    println!("| factor | level | grasp dev mean (median, q3) | wrist dev mean | after AP mean (q1-q3) | after AO mean | before AP mean |");
    println!("|---|---|---|---|---|---|---|");
    let l2 = s3.spec.accuracy.calibrated_mm;
    let mean_l2 = (l2[0] + l2[1] + l2[2]) / 3.0;
    for scale in [0.0, 1.0, 2.5] {
        let mut o = StudyOptions::thesis(&s3, n_ofat, 2);
        o.encoder_sigma_deg = o.encoder_sigma_deg.map(|x| x * scale);
        let (r, _) = run(&s3, &o, PoseSet::Manual);
        row("encoder noise x", scale, &r);
    }
    for target in [0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.2, 1.6, 2.0, 2.4] {
        let mut o = StudyOptions::thesis(&s3, n_ofat, 2);
        o.arm_sigma_mm = l2.map(|x| x * target / mean_l2);
        let (r, _) = run(&s3, &o, PoseSet::Manual);
        row("arm accuracy mm", target, &r);
    }
}

fn row(factor: &str, level: f64, r: &SimulationReport) {
    let g = &r.grasp_deviation_mm;
    let a = &r.accuracy.after;
    println!(
        "| {factor} | {level} | {:.3} ({:.3}, {:.3}) | {:.3} | {:.3} ({:.3}-{:.3}) | {:.3} | {:.3} |",
        g.mean, g.median, g.q3, r.wrist_deviation_deg.mean, a.ap_mean_mm,
        a.distribution.ap_mean_mm.q1, a.distribution.ap_mean_mm.q3, a.ao_mean_deg,
        r.accuracy.before.ap_mean_mm
    );
}
