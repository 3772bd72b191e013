//! Core: spec test vectors, Jacobians against finite differences, identification round
//! trips, redundancy, accuracy and observability.

use approx::assert_abs_diff_eq;
use kinematics::accuracy::{reference_accuracy, Sample};
use kinematics::campaign::parse_campaign;
use kinematics::dataset::arm_data;
use kinematics::identify::{
    identify, identify_with_replicates, rank_analysis, stacked_jacobian, IdentifyOptions, Residual,
};
use kinematics::model::fd_column;
use kinematics::observability::{
    indices_from_singular_values, observability, select_poses, SelectOptions,
};
use kinematics::paragrip::{
    boundary_poses_deg, nominal_inverse, reference_poses_deg, HybridModel, SerialModel, Workspace,
};
use kinematics::simulate::{random_truth, simulate, thesis_arm1, SimulationSpec};
use kinematics::{Model, Observation, ParameterSet};
use nalgebra::Vector3;
use proptest::prelude::*;

/// The deviations of the spec's test vectors (KINEMATICS.md), deg and mm.
fn spec_deviations(model: &dyn Model) -> ParameterSet {
    let d = [
        ("dphi0", 0.1),
        ("dphi1", -0.2),
        ("dphi4", 0.15),
        ("dl1", 0.3),
        ("dl2", -0.4),
        ("dl3", 0.5),
        ("dlk", -0.6),
        ("dx", 0.7),
        ("dy", -0.8),
        ("dz", 0.9),
        ("dytcp", -1.0),
        ("dalpha", 0.05),
        ("dbeta", -0.07),
        ("dxaxis", 0.2),
    ];
    let mut set = ParameterSet::nominal(model.parameters());
    for (n, v) in d {
        if set.index_of(n).is_some() {
            set.set(n, v).unwrap();
        }
    }
    set
}

fn obs_deg(q: &[f64]) -> Observation {
    Observation::from_joints(q.iter().map(|d| d.to_radians()).collect())
}

/// (phi0, phi1, phi4) deg, serial r, hybrid r (mm), hybrid phi2 (deg): KINEMATICS.md table.
/// One row of the table: joints, serial r, hybrid r, hybrid phi2.
type TestVector = ([f64; 3], [f64; 3], [f64; 3], f64);

const VECTORS: [TestVector; 5] = [
    (
        [0.0, 90.0, 0.0],
        [630.928296, -0.271272, 352.293569],
        [631.126238, -0.269889, 353.143221],
        0.227448,
    ),
    (
        [35.0, 45.0, 3.1],
        [718.426133, 502.575018, 282.135114],
        [718.439127, 502.586073, 285.296229],
        3.538593,
    ),
    (
        [-15.0, 146.0, 26.51],
        [263.843920, -71.155810, 479.749338],
        [264.026677, -71.204407, 479.770954],
        26.662215,
    ),
    (
        [24.567, 66.052, 4.204],
        [701.348274, 320.173737, 367.272680],
        [701.400220, 320.199122, 369.135558],
        4.524289,
    ),
    (
        [-46.848, 111.417, 25.828],
        [300.894679, -320.059860, 602.971134],
        [300.737151, -319.890516, 603.853902],
        26.067533,
    ),
];

#[test]
fn serial_and_hybrid_models_reproduce_the_spec_test_vectors() {
    let serial = SerialModel::new();
    let hybrid = HybridModel::new();
    let ps = spec_deviations(&serial).si();
    let ph = spec_deviations(&hybrid).si();
    for (q, rs, rh, phi2) in VECTORS {
        let o = obs_deg(&q);
        let s = serial.position(&ps, &o) * 1e3;
        let h = hybrid.position(&ph, &o) * 1e3;
        for i in 0..3 {
            // The table has 6 decimals: agreement to its rounding (5e-7) plus float noise.
            assert_abs_diff_eq!(s[i], rs[i], epsilon = 1e-6);
            assert_abs_diff_eq!(h[i], rh[i], epsilon = 1e-6);
        }
        assert_abs_diff_eq!(
            hybrid.phi2(&ph, &o.joints).to_degrees(),
            phi2,
            epsilon = 1e-6
        );
    }
}

#[test]
fn both_models_agree_with_all_deviations_zero() {
    let serial = SerialModel::new();
    let hybrid = HybridModel::new();
    let ps = ParameterSet::nominal(serial.parameters()).si();
    let ph = ParameterSet::nominal(hybrid.parameters()).si();
    for q in Workspace::default().grid_deg(200) {
        let o = obs_deg(&q);
        let d = (serial.position(&ps, &o) - hybrid.position(&ph, &o)).norm();
        assert!(d < 1e-12, "pose {q:?}: {d} m apart");
    }
}

#[test]
fn nominal_inverse_kinematics_of_reference_point_1() {
    let q = nominal_inverse(&Vector3::new(0.5, 0.0, 0.506)).unwrap();
    assert_abs_diff_eq!(q[0].to_degrees(), 0.0, epsilon = 1e-6);
    assert_abs_diff_eq!(q[1].to_degrees(), 107.505466, epsilon = 1e-6);
    assert_abs_diff_eq!(q[2].to_degrees(), 15.881689, epsilon = 1e-6);
    // Round trip over the workspace: FK(IK(x)) = x.
    let m = SerialModel::new();
    let p = ParameterSet::nominal(m.parameters()).si();
    for q in Workspace::default().grid_deg(100) {
        let x = m.position(&p, &obs_deg(&q));
        let back = nominal_inverse(&x).unwrap();
        for i in 0..3 {
            assert_abs_diff_eq!(back[i].to_degrees(), q[i], epsilon = 1e-9);
        }
    }
    assert!(
        nominal_inverse(&Vector3::new(2.0, 0.0, 0.0)).is_none(),
        "out of reach"
    );
}

#[test]
fn data_md_example_rows_come_from_the_hybrid_model_with_thesis_arm1() {
    let text = "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,t_s\n\
                1,P01,1,identification,-40.000000,130.000000,35.000000,226.8093,-187.9482,627.9810,12.0\n\
                1,R1,1,reference,0.000000,107.505466,15.881689,503.8688,1.5751,501.8868,3600.0\n";
    let c = parse_campaign(text).unwrap();
    let m = HybridModel::new();
    let truth = thesis_arm1("hybrid", m.parameters()).unwrap().si();
    for row in &c.rows {
        let r = m.position(&truth, &obs_deg(&row.joints_deg)) * 1e3;
        for i in 0..3 {
            assert_abs_diff_eq!(r[i], row.position_mm[i], epsilon = 1e-4);
        }
    }
}

fn check_jacobians(model: &dyn Model, p: &[f64], q: &[f64]) -> Result<(), TestCaseError> {
    let o = obs_deg(q);
    let cols: Vec<usize> = (0..p.len()).collect();
    let (r, j) = model.position_jacobian(p, &o, &cols);
    prop_assert!((r - model.position(p, &o)).norm() < 1e-15);
    for c in cols {
        let fd = fd_column(model, p, &o, c, 1e-6);
        for i in 0..3 {
            // Central differences with h = 1e-6 (rad or m) are accurate to ~1e-9 here.
            prop_assert!(
                (j[(i, c)] - fd[i]).abs() < 1e-7,
                "param {c} row {i}: {} vs {}",
                j[(i, c)],
                fd[i]
            );
        }
    }
    let jq = model.joint_jacobian(p, &o);
    for k in 0..3 {
        let mut qp = o.clone();
        qp.joints[k] += 1e-6;
        let mut qm = o.clone();
        qm.joints[k] -= 1e-6;
        let fd = (model.position(p, &qp) - model.position(p, &qm)) / 2e-6;
        for i in 0..3 {
            prop_assert!((jq[(i, k)] - fd[i]).abs() < 1e-7);
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn ad_jacobians_match_central_differences(
        q0 in -50.0..50.0f64, q1 in 60.0..150.0f64, q4 in -20.0..45.0f64, seed in 0u64..1000,
    ) {
        prop_assume!((40.0..=140.0).contains(&(q1 - q4)));
        for model in [&SerialModel::new() as &dyn Model, &HybridModel::new()] {
            let mut truth = random_truth(model.parameters(), seed);
            if let Some(i) = truth.index_of("dl4") { truth.values[i] = 0.1; }
            check_jacobians(model, &truth.si(), &[q0, q1, q4])?;
        }
    }
}

fn spec_for(model: &str, seed: u64) -> SimulationSpec {
    let count = if model == "serial" { 12 } else { 15 };
    SimulationSpec::paragrip(
        boundary_poses_deg(count)
            .iter()
            .map(|q| q.to_vec())
            .collect(),
        seed,
    )
}

fn noise_free(mut spec: SimulationSpec) -> SimulationSpec {
    spec.cmm_noise_mm = [0.0; 3];
    spec.encoder_noise_deg = vec![0.0; 3];
    spec.repeatability_deg = 0.0;
    spec
}

#[test]
fn noise_free_round_trip_recovers_the_truth_for_both_models() {
    for name in ["serial", "hybrid"] {
        let model = kinematics::model_by_name(name).unwrap();
        for seed in 0..3 {
            let truth = random_truth(model.parameters(), 100 + seed);
            let c = simulate(
                model.as_ref(),
                &truth.si(),
                &noise_free(spec_for(name, seed)),
            )
            .unwrap();
            let data = arm_data(&c, None, model.as_ref()).unwrap();
            let start = ParameterSet::nominal(model.parameters());
            let id = identify(
                model.as_ref(),
                &start,
                &data.identification,
                &IdentifyOptions::default(),
            )
            .unwrap();
            for i in 0..truth.len() {
                assert_abs_diff_eq!(id.params.values[i], truth.values[i], epsilon = 1e-4);
            }
            assert!(id.rinf_mm < 1e-4, "{name}: residual {} mm", id.rinf_mm);
            assert!(id.solver.converged);
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn noisy_round_trip_parameters_within_three_sigma_and_reference_accuracy() {
    for name in ["hybrid", "serial"] {
        let model = kinematics::model_by_name(name).unwrap();
        let mut ap_means = Vec::new();
        let mut nominal_ap = Vec::new();
        let mut outside = 0;
        let mut outside_seed0 = 0;
        let mut total = 0;
        for seed in 0..10 {
            let truth = thesis_arm1(name, model.parameters()).unwrap();
            let c = simulate(model.as_ref(), &truth.si(), &spec_for(name, seed)).unwrap();
            let data = arm_data(&c, None, model.as_ref()).unwrap();
            let start = ParameterSet::nominal(model.parameters());
            let replicates: Vec<Sample> = data
                .identification
                .iter()
                .chain(&data.reference)
                .cloned()
                .collect();
            let id = identify_with_replicates(
                model.as_ref(),
                &start,
                &data.identification,
                &replicates,
                &IdentifyOptions::default(),
            )
            .unwrap();
            for i in 0..truth.len() {
                if let Some(s) = id.std[i] {
                    total += 1;
                    if (id.params.values[i] - truth.values[i]).abs() > 3.0 * s {
                        outside += 1;
                        outside_seed0 += usize::from(seed == 0);
                    }
                }
            }
            ap_means.push(
                reference_accuracy(model.as_ref(), &id.params.si(), &data.reference).ap_mean_mm,
            );
            nominal_ap
                .push(reference_accuracy(model.as_ref(), &start.si(), &data.reference).ap_mean_mm);
        }
        // Within 3 sigma: 0.27 % outside for a normal estimate; examples/uncertainty_coverage
        // measured 0.43 % (hybrid) and 0.36 % (serial) over 300 seeds, i.e. about 0.6 of the
        // ~140 checks here. Seed 0 must be clean.
        assert!(
            outside <= 2,
            "{name}: {outside} of {total} parameters outside 3 sigma"
        );
        assert_eq!(
            outside_seed0, 0,
            "{name}: seed 0 has parameters outside 3 sigma"
        );
        let med = median(ap_means.clone());
        assert!(
            med < 0.04,
            "{name}: median reference AP mean {med} mm ({ap_means:?})"
        );
        assert!(
            median(nominal_ap.clone()) > 2.0,
            "nominal is several mm off: {nominal_ap:?}"
        );
    }
}

#[test]
fn serial_fit_on_a_non_ideal_parallelogram_leaves_a_larger_residual() {
    let hybrid = HybridModel::new();
    let serial = SerialModel::new();
    let mut truth = thesis_arm1("hybrid", hybrid.parameters()).unwrap();
    // A parallelogram that is clearly not ideal: link 2 0.6 mm short, link 3 0.8 mm long.
    truth.set("dl2", -0.6).unwrap();
    truth.set("dl3", 0.8).unwrap();
    let c = simulate(&hybrid, &truth.si(), &spec_for("hybrid", 7)).unwrap();
    let dh = arm_data(&c, None, &hybrid).unwrap();
    let ds = arm_data(&c, None, &serial).unwrap();
    let opts = IdentifyOptions::default();
    let h = identify(
        &hybrid,
        &ParameterSet::nominal(hybrid.parameters()),
        &dh.identification,
        &opts,
    )
    .unwrap();
    let s = identify(
        &serial,
        &ParameterSet::nominal(serial.parameters()),
        &ds.identification,
        &opts,
    )
    .unwrap();
    let rh = h.r2_mm;
    let rs = s.r2_mm;
    assert!(rs > 3.0 * rh, "serial R2 {rs} mm vs hybrid {rh} mm");
}

#[test]
fn freeing_dl2_and_dl4_together_is_reported_as_redundant() {
    let m = HybridModel::new();
    let mut start = ParameterSet::nominal(m.parameters());
    start.set_free("dl4", true).unwrap();
    let truth = thesis_arm1("hybrid", m.parameters()).unwrap();
    let c = simulate(&m, &truth.si(), &spec_for("hybrid", 1)).unwrap();
    let data = arm_data(&c, None, &m).unwrap();
    let id = identify(
        &m,
        &start,
        &data.identification,
        &IdentifyOptions::default(),
    )
    .unwrap();
    assert_eq!(id.redundant.len(), 1, "{:?}", id.redundant);
    assert_eq!(id.redundant[0].parameter, "dl4");
    assert!(
        id.redundant[0].with.contains(&"dl2".to_string()),
        "{:?}",
        id.redundant[0]
    );
    assert!(!id.params.free[id.params.index_of("dl4").unwrap()]);
    assert!(id.warnings.iter().any(|w| w.contains("dl4")));
    assert!(id.params.values.iter().all(|v| v.is_finite()));
}

#[test]
fn rank_analysis_flags_parameters_the_poses_cannot_separate() {
    // All poses at phi0 = 0 with dy free: dphi0, dy, dytcp and dbeta ... the y direction
    // has too few independent effects.
    let m = SerialModel::new();
    let p = ParameterSet::nominal(m.parameters()).si();
    let samples: Vec<Sample> = [
        [0.0, 90.0, 10.0],
        [0.0, 120.0, 30.0],
        [0.0, 70.0, 0.0],
        [0.0, 140.0, 40.0],
        [0.0, 100.0, -10.0],
    ]
    .iter()
    .map(|q| Sample {
        pose: "p".into(),
        cycle: 1,
        obs: obs_deg(q),
        measured: Vector3::zeros(),
        std_m: None,
    })
    .collect();
    let cols: Vec<usize> = (0..m.parameters().len()).collect();
    let names: Vec<String> = m.parameters().iter().map(|s| s.name.clone()).collect();
    let x = stacked_jacobian(&m, &p, &samples, &cols);
    let (kept, red) = rank_analysis(&x, &cols, &names, 1e-6);
    assert!(!red.is_empty());
    assert_eq!(kept.len() + red.len(), cols.len());
    // Every flagged parameter names what it depends on.
    assert!(red.iter().all(|r| !r.reason.is_empty()));
}

#[test]
fn too_few_poses_is_a_clear_error_not_nan() {
    let m = HybridModel::new();
    let truth = thesis_arm1("hybrid", m.parameters()).unwrap();
    let mut spec = spec_for("hybrid", 1);
    spec.identification_poses_deg.truncate(3);
    let c = simulate(&m, &truth.si(), &spec).unwrap();
    let data = arm_data(&c, None, &m).unwrap();
    let err = identify(
        &m,
        &ParameterSet::nominal(m.parameters()),
        &data.identification,
        &IdentifyOptions::default(),
    );
    assert!(err.is_err());
    let msg = err.unwrap_err().to_string();
    assert!(msg.contains("too few"), "{msg}");
}

#[test]
fn linf_residual_lowers_the_maximum_error_below_the_l2_fit() {
    let m = SerialModel::new();
    let truth = thesis_arm1("serial", m.parameters()).unwrap();
    let c = simulate(&m, &truth.si(), &spec_for("serial", 4)).unwrap();
    let data = arm_data(&c, None, &m).unwrap();
    let start = ParameterSet::nominal(m.parameters());
    let l2 = identify(
        &m,
        &start,
        &data.identification,
        &IdentifyOptions::default(),
    )
    .unwrap();
    let linf = identify(
        &m,
        &start,
        &data.identification,
        &IdentifyOptions {
            residual: Residual::Linf,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(
        linf.rinf_mm <= l2.rinf_mm + 1e-9,
        "linf {} vs l2 {}",
        linf.rinf_mm,
        l2.rinf_mm
    );
    assert!(
        linf.r2_mm >= l2.r2_mm - 1e-9,
        "l2 is the least-squares optimum"
    );
    assert!(linf.solver.method.contains("nelder-mead"));
}

#[test]
fn iso_9283_ap_and_rp_on_a_hand_computed_example() {
    // Model point at the origin-shifted nominal position; 3 cycles at known offsets.
    let m = SerialModel::new();
    let p = ParameterSet::nominal(m.parameters()).si();
    let q = [0.0, 107.505466, 15.881689];
    let base = m.position(&p, &obs_deg(&q));
    let offsets = [
        Vector3::new(1e-4, 0.0, 0.0),
        Vector3::new(3e-4, 0.0, 0.0),
        Vector3::new(2e-4, 3e-4, 0.0),
    ];
    let samples: Vec<Sample> = offsets
        .iter()
        .enumerate()
        .map(|(i, d)| Sample {
            pose: "R1".into(),
            cycle: i as u32 + 1,
            obs: obs_deg(&q),
            measured: base + d,
            std_m: None,
        })
        .collect();
    let acc = reference_accuracy(&m, &p, &samples);
    // Mean offset (0.2, 0.1, 0) mm -> AP = sqrt(0.05) mm.
    assert_abs_diff_eq!(acc.points[0].ap_mm, 0.05f64.sqrt(), epsilon = 1e-9);
    // Distances from the mean: |(-0.1,-0.1)|, |(0.1,-0.1)|, |(0,0.2)| mm.
    let l = [0.02f64.sqrt(), 0.02f64.sqrt(), 0.2];
    let lm = l.iter().sum::<f64>() / 3.0;
    let s = (l.iter().map(|x| (x - lm).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert_abs_diff_eq!(acc.points[0].rp_mm, lm + 3.0 * s, epsilon = 1e-9);
    assert_eq!(acc.points[0].cycles, 3);

    // The same three cycles again from a second instrument setup whose frame is 100 mm
    // away: each cycle's distance is from its own setup's mean, so RP sees the scatter and
    // not the frames' offset (it had been about 100 mm).
    let mut both = samples.clone();
    both.extend(samples.iter().map(|s| {
        let mut s = s.clone();
        s.cycle += 3;
        s.obs.setup = 1;
        s.measured += Vector3::new(0.1, 0.0, 0.0);
        s
    }));
    let acc = reference_accuracy(&m, &p, &both);
    let s6 = (2.0 * l.iter().map(|x| (x - lm).powi(2)).sum::<f64>() / 5.0).sqrt();
    assert_abs_diff_eq!(acc.points[0].rp_mm, lm + 3.0 * s6, epsilon = 1e-9);
    assert_eq!(acc.points[0].cycles, 6);
}

#[test]
fn observability_indices_closed_form() {
    let s = [4.0, 2.0, 1.0];
    let o = indices_from_singular_values(&s, 4);
    assert_abs_diff_eq!(o.o1, 2.0 / 2.0, epsilon = 1e-12); // (4*2*1)^(1/3) / sqrt(4)
    assert_abs_diff_eq!(o.o2, 0.25, epsilon = 1e-12);
    assert_abs_diff_eq!(o.o3, 1.0, epsilon = 1e-12);
    assert_abs_diff_eq!(o.o4, 0.25, epsilon = 1e-12);
    assert_abs_diff_eq!(o.o5, 1.0 / 1.75, epsilon = 1e-12);
}

#[test]
fn pose_selection_beats_the_boundary_set_and_respects_the_minimum_distance() {
    let m = HybridModel::new();
    let start = ParameterSet::nominal(m.parameters());
    let p = start.si();
    let cols = start.free_indices();
    let boundary: Vec<Observation> = boundary_poses_deg(15).iter().map(|q| obs_deg(q)).collect();
    let grid: Vec<Observation> = Workspace::default()
        .grid_deg(1000)
        .iter()
        .map(|q| obs_deg(q))
        .collect();
    let opts = SelectOptions {
        count: 15,
        min_distance_m: 0.05,
        max_passes: 20,
    };
    let sel = select_poses(&m, &p, &grid, &cols, &opts).unwrap();
    let ob = observability(&m, &p, &boundary, &cols);
    assert_eq!(sel.chosen.len(), 15);
    assert_eq!(sel.observability.rank, 14);
    assert!(
        sel.observability.indices.o1 > ob.indices.o1,
        "{} vs {}",
        sel.observability.indices.o1,
        ob.indices.o1
    );
    for (a, &i) in sel.chosen.iter().enumerate() {
        for &j in &sel.chosen[a + 1..] {
            let d = (m.position(&p, &grid[i]) - m.position(&p, &grid[j])).norm();
            assert!(d >= 0.05 - 1e-12, "poses {i} and {j} only {d} m apart");
        }
    }
}

#[test]
fn boundary_and_reference_sets_lie_in_the_workspace() {
    let ws = Workspace::default();
    for n in [12, 15] {
        let set = boundary_poses_deg(n);
        assert_eq!(set.len(), n);
        assert!(set.iter().all(|q| ws.contains_deg(q)), "{set:?}");
    }
    let refs = reference_poses_deg();
    assert_eq!(refs.len(), 5);
    assert!(refs.iter().all(|q| ws.contains_deg(q)), "{refs:?}");
}

#[test]
fn simulated_campaign_survives_the_csv_round_trip() {
    let m = HybridModel::new();
    let truth = thesis_arm1("hybrid", m.parameters()).unwrap();
    let c = simulate(&m, &truth.si(), &spec_for("hybrid", 2)).unwrap();
    let text = kinematics::campaign::write_campaign(&c);
    let back = parse_campaign(&text).unwrap();
    assert_eq!(back.rows.len(), c.rows.len());
    for (a, b) in back.rows.iter().zip(&c.rows) {
        assert_eq!(a.joints_deg, b.joints_deg);
        assert_eq!(a.position_mm, b.position_mm);
        assert_eq!(a.role, b.role);
    }
    assert_eq!(c.rows.len(), 15 + 5 * 30);
}

#[test]
fn a_campaign_that_does_not_fit_gives_finite_parameters_and_a_warning() {
    let m = HybridModel::new();
    let truth = thesis_arm1("hybrid", m.parameters()).unwrap();
    let c = simulate(&m, &truth.si(), &spec_for("hybrid", 3)).unwrap();
    let mut data = arm_data(&c, None, &m).unwrap();
    // Positions of the wrong poses: a file whose columns were mixed up.
    let n = data.identification.len();
    let measured: Vec<Vector3<f64>> = data.identification.iter().map(|s| s.measured).collect();
    for (i, s) in data.identification.iter_mut().enumerate() {
        s.measured = measured[(i * 7 + 3) % n];
    }
    match identify(
        &m,
        &ParameterSet::nominal(m.parameters()),
        &data.identification,
        &IdentifyOptions::default(),
    ) {
        Ok(id) => {
            assert!(id.params.values.iter().all(|v| v.is_finite()));
            assert!(
                id.warnings.iter().any(|w| w.contains("poor fit")),
                "{:?}",
                id.warnings
            );
        }
        Err(e) => assert!(e.to_string().contains("identification failed"), "{e}"),
    }
}
