//! Diagnosis: each library effect found alone, two together, nothing on noise, an effect
//! outside the library left unexplained, the parallelogram found for the serial model.

use kinematics::accuracy::{reference_accuracy, Sample};
use kinematics::dataset::arm_data;
use kinematics::diagnose::{diagnose, DiagnoseOptions, DiagnoseReport};
use kinematics::effects::{Augmented, Effect, EffectSpec};
use kinematics::identify::{identify, IdentifyOptions};
use kinematics::paragrip::Workspace;
use kinematics::runner::Sequential;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use kinematics::{Model, ParameterSet};
use nalgebra::{Matrix3xX, Vector3};

/// An effect of the truth: its name, harmonic orders (transmission) and parameter values.
pub type TruthEffect<'a> = (&'a str, Option<Vec<u32>>, &'a [(&'a str, f64)]);

pub struct Scenario {
    pub identification: Vec<Sample>,
    pub reference: Vec<Sample>,
    pub truth_model: Augmented,
}

/// A 60-pose campaign (random poses in the workspace, 5 reference poses x 30 cycles) whose
/// truth is the hybrid (or serial) model with thesis arm-1 geometry plus `effects`.
pub fn scenario(model: &str, effects: &[TruthEffect], seed: u64) -> Scenario {
    scenario_with(model, effects, seed, None, &[])
}

/// A local distortion of the measuring volume: a Gaussian bump of displacement around a
/// point, outside every effect of the library.
struct LocalDistortion {
    inner: Augmented,
    center: Vector3<f64>,
    width_m: f64,
    amplitude_m: Vector3<f64>,
}

impl Model for LocalDistortion {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn parameters(&self) -> &[kinematics::ParamSpec] {
        self.inner.parameters()
    }
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names()
    }
    fn position(&self, p: &[f64], obs: &kinematics::Observation) -> Vector3<f64> {
        let r = self.inner.position(p, obs);
        let d2 = (r - self.center).norm_squared();
        r + self.amplitude_m * (-d2 / (2.0 * self.width_m * self.width_m)).exp()
    }
    fn position_jacobian(
        &self,
        p: &[f64],
        obs: &kinematics::Observation,
        c: &[usize],
    ) -> (Vector3<f64>, Matrix3xX<f64>) {
        let (_, j) = self.inner.position_jacobian(p, obs, c);
        (self.position(p, obs), j)
    }
    fn joint_jacobian(&self, p: &[f64], obs: &kinematics::Observation) -> Matrix3xX<f64> {
        self.inner.joint_jacobian(p, obs)
    }
}

fn scenario_with(
    model: &str,
    effects: &[TruthEffect],
    seed: u64,
    distortion: Option<(Vector3<f64>, f64, Vector3<f64>)>,
    geometry: &[(&str, f64)],
) -> Scenario {
    let base = kinematics::model_by_name(model).unwrap();
    let joints = base.joint_names();
    // A serial truth for a parallelogram test is a hybrid truth fitted with the serial model.
    let effs: Vec<Effect> = effects
        .iter()
        .map(|(n, orders, _)| {
            Effect::from_spec(
                &EffectSpec {
                    name: n.to_string(),
                    orders: orders.clone(),
                    t0_c: Some(22.0),
                },
                &joints,
            )
            .unwrap()
        })
        .collect();
    let truth_model = Augmented::new(model, effs).unwrap();
    let mut truth = ParameterSet::nominal(truth_model.parameters());
    let geo = thesis_arm1(model, base.parameters()).unwrap();
    for (i, s) in geo.specs.iter().enumerate() {
        truth.set(&s.name, geo.values[i]).unwrap();
    }
    for (_, _, values) in effects {
        for (n, v) in values.iter() {
            truth.set(n, *v).unwrap();
        }
    }
    for (n, v) in geometry {
        truth.set(n, *v).unwrap();
    }
    let poses: Vec<Vec<f64>> = Workspace::default()
        .random_deg(60, seed)
        .iter()
        .map(|q| q.to_vec())
        .collect();
    let mut spec = SimulationSpec::paragrip(poses, seed);
    spec.random_directions = true;
    spec.payloads_kg = vec![0.0, 2.0, 5.0];
    spec.temperature_c = Some((20.0, 4.0));
    // One measurement a minute: an hour of identification poses, as in the thesis' 1-2 h
    // campaigns, so drift and temperature have room to act.
    spec.seconds_per_measurement = 60.0;
    let c = match distortion {
        None => simulate(&truth_model, &truth.si(), &spec).unwrap(),
        Some((center, width_m, amplitude_m)) => {
            let d = LocalDistortion {
                inner: Augmented::new(truth_model.name(), truth_model.effects().to_vec()).unwrap(),
                center,
                width_m,
                amplitude_m,
            };
            simulate(&d, &truth.si(), &spec).unwrap()
        }
    };
    let data = arm_data(&c, None, base.as_ref()).unwrap();
    Scenario {
        identification: data.identification,
        reference: data.reference,
        truth_model,
    }
}

pub fn run(model: &str, s: &Scenario) -> DiagnoseReport {
    diagnose_samples(model, &s.identification, &s.reference)
}

/// The diagnosis with default options, from the nominal model.
pub fn diagnose_samples(
    model: &str,
    identification: &[Sample],
    reference: &[Sample],
) -> DiagnoseReport {
    diagnose_samples_with(
        model,
        identification,
        reference,
        &DiagnoseOptions::default(),
    )
}

/// [`diagnose_samples`] with options of its own.
pub fn diagnose_samples_with(
    model: &str,
    identification: &[Sample],
    reference: &[Sample],
    opts: &DiagnoseOptions,
) -> DiagnoseReport {
    let base = kinematics::model_by_name(model).unwrap();
    let start = ParameterSet::nominal(base.parameters());
    diagnose(
        base.as_ref(),
        &start,
        "1",
        identification,
        reference,
        opts,
        &Sequential,
    )
    .unwrap()
}

/// Reference AP mean of a fit with the true structure declared up front.
fn true_structure_ap(s: &Scenario) -> f64 {
    let m = Augmented::new(s.truth_model.name(), s.truth_model.effects().to_vec()).unwrap();
    declared_ap(&m, &s.identification, &s.reference)
}

/// Reference AP mean (mm) of `m` identified from the nominal model on `identification`.
pub fn declared_ap(m: &dyn Model, identification: &[Sample], reference: &[Sample]) -> f64 {
    let start = ParameterSet::nominal(m.parameters());
    let id = identify(m, &start, identification, &IdentifyOptions::default()).unwrap();
    reference_accuracy(m, &id.params.si(), reference).ap_mean_mm
}

fn check_single(name: &str, orders: Option<Vec<u32>>, values: &[(&str, f64)], seed: u64) {
    let s = scenario("hybrid", &[(name, orders, values)], seed);
    let r = run("hybrid", &s);
    let best = true_structure_ap(&s);
    eprintln!(
        "{name}: effects {:?} steps {:?} ref AP before {:.4} after {:.4} true-structure {:.4} unexplained {}",
        r.effects,
        r.steps.iter().map(|st| (st.effect.clone(), st.evidence.delta_bic, st.evidence.sign_p_value)).collect::<Vec<_>>(),
        r.before.reference.ap_mean_mm,
        r.after.reference.ap_mean_mm,
        best,
        r.unexplained
    );
    let mut c: Vec<_> = r
        .candidates
        .iter()
        .filter_map(|c| c.best_delta_bic.map(|b| (c.effect.clone(), b as i64)))
        .collect();
    c.sort_by_key(|x| x.1);
    eprintln!("{name}: candidates {:?}", &c[..c.len().min(6)]);
    assert_eq!(
        r.effects,
        vec![name.to_string()],
        "{name}: found {:?}",
        r.effects
    );
    assert!(
        r.after.reference.ap_mean_mm <= 1.5 * best,
        "{name}: AP after {} vs true structure {}",
        r.after.reference.ap_mean_mm,
        best
    );
}

#[test]
fn backlash_alone_is_found() {
    check_single("backlash_phi1", None, &[("backlash_phi1.b", 0.03)], 11);
}

#[test]
fn transmission_alone_is_found_with_its_order() {
    check_single(
        "transmission_phi4",
        Some(vec![3]),
        &[
            ("transmission_phi4.a3", 0.025),
            ("transmission_phi4.b3", -0.015),
        ],
        12,
    );
}

#[test]
fn scale_alone_is_found() {
    check_single("scale_phi0", None, &[("scale_phi0.s", 8e-4)], 13);
}

#[test]
fn drift_alone_is_found() {
    check_single(
        "drift",
        None,
        &[("drift.vx", 0.25), ("drift.vz", -0.15)],
        14,
    );
}

#[test]
fn thermal_alone_is_found() {
    check_single("thermal", None, &[("thermal.alpha", 50.0)], 15);
}

#[test]
fn gravity_alone_is_found() {
    // The truth sags as the stiffness model says (the level-3 truth of thesis eq. 4.51).
    check_single("gravity", None, &[("gravity.scale", 1.0)], 19);
}

#[test]
fn gravity_through_drive_compliance_alone_is_found() {
    check_single(
        "gravity",
        None,
        &[("gravity.k_phi1", 0.04), ("gravity.k_phi4", 0.05)],
        16,
    );
}

#[test]
fn payload_alone_is_found() {
    check_single(
        "payload",
        None,
        &[("payload.c_phi1", 2.0), ("payload.c_phi4", 3.0)],
        17,
    );
}

#[test]
fn noise_only_adds_nothing_in_19_of_20_seeds() {
    let mut added = 0;
    for seed in 0..20 {
        let s = scenario("hybrid", &[], 100 + seed);
        let r = run("hybrid", &s);
        if !r.effects.is_empty() {
            eprintln!(
                "seed {seed}: added {:?} {:?}",
                r.effects,
                r.steps.iter().map(|s| &s.evidence).collect::<Vec<_>>()
            );
            added += 1;
        }
    }
    assert!(
        added <= 1,
        "{added} of 20 noise-only campaigns got an effect"
    );
}

#[test]
fn two_effects_together_are_both_found() {
    let s = scenario(
        "hybrid",
        &[
            ("backlash_phi4", None, &[("backlash_phi4.b", 0.03)]),
            ("drift", None, &[("drift.vy", 0.25)]),
        ],
        21,
    );
    let r = run("hybrid", &s);
    let mut found = r.effects.clone();
    found.sort();
    assert_eq!(
        found,
        vec!["backlash_phi4".to_string(), "drift".to_string()],
        "{:?}",
        r.steps
    );
    assert!(r.after.heldout.rms_mm < r.before.heldout.rms_mm);
}

#[test]
fn a_local_distortion_is_left_unexplained() {
    // A 0.25 mm bump of 80 mm width around the TCP of one identification pose.
    let q = Workspace::default().random_deg(60, 31)[7];
    let serial = kinematics::model_by_name("serial").unwrap();
    let p0 = ParameterSet::nominal(serial.parameters()).si();
    let center = serial.position(
        &p0,
        &kinematics::Observation::from_joints(q.iter().map(|d| d.to_radians()).collect()),
    );
    let s = scenario_with(
        "hybrid",
        &[],
        31,
        Some((center, 0.08, Vector3::new(0.0, 0.15e-3, -0.2e-3))),
        &[],
    );
    let r = run("hybrid", &s);
    eprintln!(
        "distortion: effects {:?} unexplained {} poses {:?}",
        r.effects, r.unexplained, r.unexplained_poses
    );
    assert!(r.effects.is_empty(), "claimed {:?}", r.effects);
    assert!(r.unexplained);
    assert!(!r.unexplained_poses.is_empty());
}

#[test]
fn the_serial_model_on_a_non_ideal_parallelogram_finds_the_parallelogram() {
    let s = scenario_with("hybrid", &[], 41, None, &[("dl2", -0.6), ("dl3", 0.8)]);
    let r = run("serial", &s);
    assert_eq!(
        r.effects,
        vec!["parallelogram".to_string()],
        "{:?}",
        r.steps
    );
    assert!(r.after.reference.ap_mean_mm < r.before.reference.ap_mean_mm);
}
