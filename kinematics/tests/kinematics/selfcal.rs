//! Self-calibration of the handling system (thesis section 6).

use kinematics::campaign::parse_selfcal;
use kinematics::runner::Sequential;
use kinematics::selfcal::identify::{identify, Problem, SelfcalIdentifyOptions, Solver};
use kinematics::selfcal::montecarlo::{simulate_readings, Noise, StudyOptions, Truth};
use kinematics::selfcal::object::{euler_zyx, euler_zyx_matrix, Pose};
use kinematics::selfcal::observability::{
    alpha_factor, candidates, min_alpha_s_deg, nominal_readings, select,
};
use kinematics::selfcal::system::{builtin, builtin_spec, System};
use kinematics::selfcal::{
    identify_report, readings_from_rows, simulate_report, write_poses_csv, PoseSet, SelfcalError,
    SimulationReport,
};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::SeedableRng;

#[test]
fn builtin_systems_are_valid_and_their_json_round_trips() {
    for arms in [3, 4] {
        let s = builtin(arms);
        assert_eq!(s.arms.len(), arms);
        let again = System::from_json(&s.to_json()).expect("reads back");
        assert_eq!(again.spec, s.spec);
        // the manual set keeps alpha_S >= 20 deg (thesis Figure 6-10)
        for p in &s.identification_poses {
            let a = min_alpha_s_deg(&s, p).expect("reachable");
            assert!(a >= 20.0, "alpha_S {a}");
        }
    }
}

#[test]
fn euler_zyx_round_trips() {
    let r = euler_zyx_matrix(0.3, -0.2, 0.1);
    let e = euler_zyx(&r);
    assert!((e[0] - 0.3).abs() < 1e-12 && (e[1] + 0.2).abs() < 1e-12 && (e[2] - 0.1).abs() < 1e-12);
}

fn noise_free_case(system: &System, seed: u64, solver: Solver) -> (Truth, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let truth = Truth::draw(system, 3.0, 0.48, &mut rng);
    let noise = Noise {
        arm_sigma_mm: [0.0; 3],
        encoder_sigma_deg: [0.0; 4],
    };
    let readings = simulate_readings(
        system,
        &truth,
        &system.identification_poses,
        &noise,
        &mut rng,
    )
    .expect("simulates");
    let opts = SelfcalIdentifyOptions {
        solver,
        ..Default::default()
    };
    let problem = Problem::new(system, &readings, &opts).expect("valid poses");
    (truth, identify(&problem).expect("identifies").x)
}

fn max_deviation(system: &System, truth: &Truth, x: &[f64]) -> (f64, f64) {
    let n = system.arms.len();
    let mut mm: f64 = 0.0;
    let mut deg: f64 = 0.0;
    for k in 0..n {
        let uv = Problem::uv(x, k);
        mm = mm
            .max((uv[0] - truth.surface_mm[k][0]).abs())
            .max((uv[1] - truth.surface_mm[k][1]).abs());
        deg = deg.max((x[2 * n + k] - truth.wrist_offset_deg[k]).abs());
    }
    (mm, deg)
}

#[test]
fn noise_free_grasp_points_and_offsets_are_recovered() {
    for arms in [3, 4] {
        let s = builtin(arms);
        for seed in 1..=5 {
            let (truth, x) = noise_free_case(&s, seed, Solver::LevenbergMarquardt);
            let (mm, deg) = max_deviation(&s, &truth, &x);
            assert!(mm < 1e-6, "{arms} arms, seed {seed}: {mm} mm");
            assert!(deg < 1e-6, "{arms} arms, seed {seed}: {deg} deg");
        }
    }
}

#[test]
fn nelder_mead_on_r_sc_gets_close_but_not_to_machine_precision() {
    let s = builtin(3);
    let (truth, x) = noise_free_case(&s, 1, Solver::NelderMead);
    let (mm, deg) = max_deviation(&s, &truth, &x);
    assert!(mm < 0.05 && deg < 0.01, "{mm} mm {deg} deg");
}

#[test]
fn a_csv_round_trip_recovers_the_truth() {
    let s = builtin(3);
    let mut rng = StdRng::seed_from_u64(7);
    let truth = Truth::draw(&s, 3.0, 0.48, &mut rng);
    let noise = Noise {
        arm_sigma_mm: [0.0; 3],
        encoder_sigma_deg: [0.0; 4],
    };
    let readings =
        simulate_readings(&s, &truth, &s.identification_poses, &noise, &mut rng).unwrap();
    let csv = write_poses_csv(&s, &readings);
    let rows = parse_selfcal(&csv).expect("the writer's file reads");
    let report =
        identify_report(&s, &rows, &SelfcalIdentifyOptions::default()).expect("identifies");
    for (k, arm) in report.arms.iter().enumerate() {
        for c in 0..2 {
            assert!((arm.surface_mm[c] - truth.surface_mm[k][c]).abs() < 1e-5);
        }
        assert!((arm.wrist_offset_deg - truth.wrist_offset_deg[k]).abs() < 1e-5);
        // grasp point = plane point + u, v along the surface + l_WJ along the normal
        let n = Vector3::from(s.arms[k].plane.normal);
        let b = Vector3::from(arm.grasp_mm);
        let c = Vector3::from(arm.contact_mm);
        assert!(((b - c) - n * 60.0).norm() < 1e-9);
    }
    assert!(report.residual.r_sc < 1e-6, "{}", report.residual.r_sc);
    assert_eq!(report.recommended_poses.poses.len(), 12);
    assert!(report.accuracy.after.ap_mean_mm < report.accuracy.before.ap_mean_mm);
}

#[test]
fn poses_in_the_wrist_singularity_are_rejected_with_the_reason() {
    let s = builtin(3);
    // Turn the object about z until the rear face looks straight at arm 1 and tilt it until
    // the face normal lies along link 2: alpha_S of arm 1 goes to 0.
    let mut worst = (f64::INFINITY, None);
    for a in 20..=45 {
        for b in -12..=12 {
            let pose = Pose {
                rot: euler_zyx_matrix((a as f64).to_radians(), (b as f64).to_radians(), 0.0),
                pos: s.home.pos,
            };
            if let Some(m) = min_alpha_s_deg(&s, &pose) {
                if m < worst.0 {
                    worst = (m, Some(pose));
                }
            }
        }
    }
    let (alpha_s, pose) = worst;
    assert!(alpha_s < 2.0, "no near-singular pose found: {alpha_s}");
    let mut poses = s.identification_poses.clone();
    poses[3] = pose.unwrap();
    let readings = nominal_readings(&s, &poses).expect("reachable");
    match Problem::new(&s, &readings, &SelfcalIdentifyOptions::default()) {
        Err(SelfcalError::Geometry(m)) => {
            assert!(m.contains("pose S04") && m.contains("alpha_S"), "{m}");
            assert!(m.contains("singular"), "{m}");
        }
        other => panic!("expected a rejection, got {:?}", other.map(|p| p.n_poses())),
    }
    // the same pose in a system file is refused too
    let mut spec = builtin_spec(3);
    spec.identification_poses[3] = pose.unwrap().to_spec();
    match System::new(spec) {
        Err(SelfcalError::Geometry(m)) => assert!(m.contains("identification_poses[3]"), "{m}"),
        other => panic!(
            "expected a rejection, got {:?}",
            other.map(|s| s.arms.len())
        ),
    }
}

#[test]
fn contact_planes_with_a_common_tangent_are_rejected() {
    let mut spec = builtin_spec(3);
    // The left face replaced by a chamfer between top and rear: all three normals are then
    // perpendicular to y, the object could slide along y unnoticed.
    let left = spec
        .object
        .planes
        .iter_mut()
        .find(|p| p.name == "left")
        .unwrap();
    left.normal = [-1.0, 0.0, 1.0];
    left.point_mm = [-100.0, 0.0, 50.0];
    let err = System::new(spec).map(|s| s.arms.len()).unwrap_err();
    match err {
        SelfcalError::Geometry(m) => {
            assert!(m.contains("share the tangent direction"), "{m}");
            // the tangent is the y axis
            assert!(
                m.contains("(0.000, 1.000,") || m.contains("(0.000, -1.000,"),
                "{m}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_readings_name_the_line_or_pose() {
    let s = builtin(3);
    let readings = nominal_readings(&s, &s.identification_poses).unwrap();
    let csv = write_poses_csv(&s, &readings);
    let rows = parse_selfcal(&csv).unwrap();
    // an arm the system does not have
    let mut bad = rows.clone();
    bad[4].arm = "7".into();
    let e = readings_from_rows(&s, &bad).unwrap_err().to_string();
    assert!(e.contains("line 6") && e.contains("arm '7'"), "{e}");
    // a pose without one of its arms
    let e = readings_from_rows(&s, &rows[1..]).unwrap_err().to_string();
    assert!(e.contains("pose S01") && e.contains("arm(s) 1"), "{e}");
    // too few poses
    let e = identify_report(&s, &rows[..6], &SelfcalIdentifyOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("at least 3"), "{e}");
    // bad system JSON: syntax and unknown fields
    let e = System::from_json("{\"name\": 1").unwrap_err().to_string();
    assert!(e.contains("line 1"), "{e}");
    let text = s.to_json().replace("\"yaw_deg\"", "\"yaw\"");
    let e = System::from_json(&text).unwrap_err().to_string();
    assert!(e.contains("yaw"), "{e}");
    let text = s
        .to_json()
        .replacen("\"plane\": \"rear\"", "\"plane\": \"back\"", 1);
    let e = System::from_json(&text).unwrap_err().to_string();
    assert!(e.contains("arms[0].plane") && e.contains("back"), "{e}");
}

#[test]
fn the_alpha_s_factor_and_the_selection() {
    assert_eq!(alpha_factor(10.0), 1.0);
    assert_eq!(alpha_factor(20.0), 1.0);
    assert!((alpha_factor(25.0) - 1.5).abs() < 1e-12);
    assert_eq!(alpha_factor(35.0), 2.0);
    let s = builtin(3);
    let cands = candidates(&s);
    assert!(cands.len() > 100, "{}", cands.len());
    let plain = select(&cands, 12, false).unwrap();
    let with_alpha = select(&cands, 12, true).unwrap();
    // O1 alone goes to poses near the wrist singularity; the factor keeps the set away from
    // it. The thesis found no loss of O1 for this; on the built-in geometry it costs about a
    // third (docs/selfcal.md).
    assert!(plain.quality.o1 >= with_alpha.quality.o1);
    assert!(with_alpha.quality.min_alpha_s_deg >= 30.0);
    assert!(plain.quality.min_alpha_s_deg < with_alpha.quality.min_alpha_s_deg);
    assert!(with_alpha.quality.o1 > 0.5 * plain.quality.o1);
}

fn study(system: &System, trials: usize, arm_sigma: Option<[f64; 3]>) -> SimulationReport {
    let mut opts = StudyOptions::thesis(system, trials, 11);
    if let Some(s) = arm_sigma {
        opts.arm_sigma_mm = s;
    }
    simulate_report(system, &opts, PoseSet::Manual, &Sequential).expect("study runs")
}

#[test]
fn verification_study_with_calibrated_arms_meets_the_thesis() {
    let s = builtin(3);
    let r = study(&s, 100, None);
    assert_eq!(r.failed_trials, 0, "{:?}", r.first_failure);
    let (before, after) = (&r.accuracy.before, &r.accuracy.after);
    // thesis Table 6-3: 2.108 mm -> 0.326 mm, 0.952 deg -> 0.121 deg
    assert!(
        before.ap_mean_mm >= 5.0 * after.ap_mean_mm,
        "{} -> {}",
        before.ap_mean_mm,
        after.ap_mean_mm
    );
    assert!(before.ao_mean_deg >= 5.0 * after.ao_mean_deg);
    assert!(after.ap_mean_mm < 0.4, "{}", after.ap_mean_mm);
    // thesis: about 0.15 mm remaining grasp point deviation
    assert!(
        r.grasp_deviation_mm.mean <= 0.3,
        "{}",
        r.grasp_deviation_mm.mean
    );
    assert!(
        r.wrist_deviation_deg.mean <= 0.2,
        "{}",
        r.wrist_deviation_deg.mean
    );
    // the nominal models are worse than the calibrated ones before self-calibration
    assert!(r.accuracy.nominal.ap_mean_mm > before.ap_mean_mm);
    assert_eq!(r.samples.after_ap_mean_mm.len(), 100);
}

#[test]
fn verification_study_with_nominal_arm_models_fails_as_in_the_thesis() {
    let s = builtin(3);
    let r = study(&s, 60, Some(s.spec.accuracy.nominal_mm));
    // thesis 6.6.2: 0.5 mm to 2 mm of grasp point deviation remain, unacceptable
    assert!(
        r.grasp_deviation_mm.mean > 0.5,
        "{}",
        r.grasp_deviation_mm.mean
    );
    assert!(r.improvement.ap_mean < 2.0, "{}", r.improvement.ap_mean);
}

#[test]
fn a_fourth_arm_identifies_twelve_parameters_and_meets_the_same_bounds() {
    let s4 = builtin(4);
    let r4 = study(&s4, 100, None);
    assert_eq!(r4.arms, 4);
    assert_eq!(r4.failed_trials, 0, "{:?}", r4.first_failure);
    assert!(r4.improvement.ap_mean >= 5.0, "{}", r4.improvement.ap_mean);
    assert!(r4.grasp_deviation_mm.mean <= 0.3);
    let r3 = study(&builtin(3), 100, None);
    // The fourth arm's TCP enters the object position (eq. 6.4 averaged): a better mean.
    assert!(
        r4.accuracy.after.ap_mean_mm < r3.accuracy.after.ap_mean_mm,
        "{} vs {}",
        r4.accuracy.after.ap_mean_mm,
        r3.accuracy.after.ap_mean_mm
    );
}
