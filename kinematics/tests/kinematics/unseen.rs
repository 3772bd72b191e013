//! The loop on campaigns it was not tuned to: campaigns of the independent simulator in
//! `world.rs` (its own closure and effect physics, read through `parse_campaign`), in the
//! ISO 9283 cycle order and shuffled with directions, payloads and times changing between the
//! cycles of a pose.

use kinematics::campaign::{parse_campaign, Campaign};
use kinematics::dataset::{arm_data, ArmData};
use kinematics::effects::{Augmented, Effect, EffectSpec};
use kinematics::identify::{identify, IdentifyOptions};
use kinematics::paragrip::{reference_poses_deg, Workspace};
use kinematics::ParameterSet;

use super::diagnose::{declared_ap, diagnose_samples, diagnose_samples_with};
use super::world::{Design, TrueEffect, World};

/// A 60-pose campaign of `world` as a lab's file.
pub fn campaign_file(world: &World, design: Design, seed: u64) -> Campaign {
    campaign_file_sized(world, design, seed, 60)
}

/// The same with `poses` identification poses.
pub fn campaign_file_sized(world: &World, design: Design, seed: u64, poses: usize) -> Campaign {
    let poses = Workspace::default().random_deg(poses, seed);
    let csv = world.campaign_csv(&poses, &reference_poses_deg(), design, seed);
    parse_campaign(&csv).expect("the world writes valid campaigns")
}

/// [`campaign`] with `poses` identification poses.
pub fn campaign_sized(world: &World, design: Design, seed: u64, poses: usize) -> ArmData {
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    arm_data(
        &campaign_file_sized(world, design, seed, poses),
        None,
        hybrid.as_ref(),
    )
    .unwrap()
}

/// The same, read for the hybrid model.
pub fn campaign(world: &World, design: Design, seed: u64) -> ArmData {
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    arm_data(&campaign_file(world, design, seed), None, hybrid.as_ref()).unwrap()
}

/// The hybrid model with these library effects, identified on the campaign's identification
/// poses; returns the reference AP mean (mm) of the fit.
pub fn declared_fit_ap(data: &ArmData, effects: &[&str]) -> f64 {
    let truth: Vec<TrueEffect> = effects.iter().map(|n| library_effect(n)).collect();
    declared_world_fit_ap(data, effects, &truth)
}

/// [`declared_fit_ap`] for world effects of any size and order: `names[i]` is the library
/// effect `truth[i]` is found as.
pub fn declared_world_fit_ap(data: &ArmData, names: &[&str], truth: &[TrueEffect]) -> f64 {
    let m = declared_world_model(names, truth);
    declared_ap(&m, &data.identification, &data.reference)
}

/// The hybrid model with the true structure declared: `names[i]` is the library effect
/// `truth[i]` is found as, a transmission error with the harmonic order the world has (the
/// effect's default, order 1, is not it).
pub fn declared_world_model(names: &[&str], truth: &[TrueEffect]) -> Augmented {
    let specs: Vec<EffectSpec> = names
        .iter()
        .zip(truth)
        .map(|(n, e)| EffectSpec {
            name: n.to_string(),
            orders: match e {
                TrueEffect::Transmission { order, .. } => Some(vec![*order]),
                _ => None,
            },
            t0_c: Some(22.0),
        })
        .collect();
    hybrid_with(&specs)
}

/// The hybrid model with these effects (a diagnosis' `effect_specs`, or a declared set).
pub fn hybrid_with(specs: &[EffectSpec]) -> Augmented {
    let joints: Vec<String> = ["phi0", "phi1", "phi4"].map(String::from).to_vec();
    let effs: Vec<Effect> = specs
        .iter()
        .map(|spec| Effect::from_spec(spec, &joints).unwrap())
        .collect();
    Augmented::new("hybrid", effs).unwrap()
}

/// The BIC of `m` identified on the campaign's identification poses, as the diagnosis
/// computes it: m ln(RSS / m) + k ln m over the 3 m scalar residuals, k the parameters
/// identified.
pub fn identification_bic(m: &Augmented, data: &ArmData) -> f64 {
    use kinematics::model::Model;
    let start = ParameterSet::nominal(m.parameters());
    let id = identify(m, &start, &data.identification, &IdentifyOptions::default()).unwrap();
    let p = id.params.si();
    let rss: f64 = data
        .identification
        .iter()
        .map(|s| (m.position(&p, &s.obs) - s.measured).norm_squared())
        .sum();
    let k = id.params.free.iter().filter(|f| **f).count() as f64;
    let n = 3.0 * data.identification.len() as f64;
    n * (rss / n).ln() + k * n.ln()
}

/// KINEMATICS.md: with an effect that changes between the cycles of a reference pose, the
/// model's point is the mean of the per-cycle points. Evaluated at one cycle's covariates the
/// right effect made AP grow (issue 15: backlash 0.076 -> 0.179 mm, drift 0.039 -> 0.285 mm,
/// payload 0.147 -> 0.437 mm). Bound: declaring the true effect must not raise AP above the
/// geometry-alone fit, and must bring it to the order of the noise: 30 cycles of 0.02 mm CMM
/// noise and Table 6-1 encoder noise average to a few micrometres, and the fit of 60 poses
/// adds its own uncertainty. 0.03 mm is a bound with room: the three cases gave 0.009 mm
/// each (2026-12-17); with the old one-cycle evaluation backlash gave 0.090 mm.
#[test]
fn declaring_an_effect_that_changes_between_cycles_lowers_the_reference_ap() {
    let cases: [(&str, TrueEffect); 3] = [
        (
            "backlash_phi1",
            TrueEffect::Backlash {
                joint: 1,
                b_deg: 0.03,
            },
        ),
        (
            "drift",
            TrueEffect::Drift {
                v_mm_per_h: [0.2, -0.1, 0.15],
            },
        ),
        (
            "payload",
            TrueEffect::Payload {
                c1_deg_per_nm: 0.002,
                c4_deg_per_nm: 0.003,
            },
        ),
    ];
    for (name, effect) in cases {
        let world = World::new(vec![effect]);
        let data = campaign(&world, Design::Shuffled, 7);
        let geometry = declared_fit_ap(&data, &[]);
        let declared = declared_fit_ap(&data, &[name]);
        eprintln!("{name}: reference AP geometry {geometry:.4} mm, declared {declared:.4} mm");
        assert!(
            declared < geometry,
            "{name}: AP {declared} with the effect against {geometry} without"
        );
        assert!(
            declared < 0.03,
            "{name}: AP {declared} mm with the true effect"
        );
    }
}

/// The library effect a world effect should be found as, and the world effect at a size a
/// lab would care about (tens of micrometres at the TCP, above 0.02 mm CMM noise).
pub fn library_effects() -> Vec<(&'static str, TrueEffect)> {
    vec![
        (
            "gravity",
            TrueEffect::Gravity {
                c1_deg_per_nm: 0.0015,
                c4_deg_per_nm: 0.0015,
                tilt_deg_per_nm: 3e-4,
            },
        ),
        (
            "payload",
            TrueEffect::Payload {
                c1_deg_per_nm: 0.002,
                c4_deg_per_nm: 0.003,
            },
        ),
        (
            "transmission_phi0",
            TrueEffect::Transmission {
                joint: 0,
                order: 2,
                a_deg: 0.02,
                b_deg: -0.015,
            },
        ),
        (
            "transmission_phi1",
            TrueEffect::Transmission {
                joint: 1,
                order: 3,
                a_deg: 0.02,
                b_deg: 0.015,
            },
        ),
        (
            "transmission_phi4",
            TrueEffect::Transmission {
                joint: 2,
                order: 3,
                a_deg: 0.025,
                b_deg: -0.015,
            },
        ),
        ("scale_phi0", TrueEffect::Scale { joint: 0, s: 8e-4 }),
        (
            "scale_phi1",
            TrueEffect::Scale {
                joint: 1,
                s: 1.5e-3,
            },
        ),
        (
            "scale_phi4",
            TrueEffect::Scale {
                joint: 2,
                s: 1.5e-3,
            },
        ),
        (
            "backlash_phi0",
            TrueEffect::Backlash {
                joint: 0,
                b_deg: 0.03,
            },
        ),
        (
            "backlash_phi1",
            TrueEffect::Backlash {
                joint: 1,
                b_deg: 0.03,
            },
        ),
        (
            "backlash_phi4",
            TrueEffect::Backlash {
                joint: 2,
                b_deg: 0.03,
            },
        ),
        (
            "drift",
            TrueEffect::Drift {
                v_mm_per_h: [0.2, -0.1, 0.15],
            },
        ),
        (
            "thermal",
            TrueEffect::Thermal {
                alpha_ppm_per_k: 30.0,
            },
        ),
    ]
}

/// The world effect of the library effect `name` at the matrix' size.
pub fn library_effect(name: &str) -> TrueEffect {
    library_effects()
        .into_iter()
        .find(|(m, _)| *m == name)
        .unwrap_or_else(|| panic!("{name} is not a library effect"))
        .1
}

pub fn run_diagnosis(data: &ArmData) -> kinematics::diagnose::DiagnoseReport {
    diagnose_samples("hybrid", &data.identification, &data.reference)
}

/// `evaluate --rebase`: a calibration made with the tracker in one place, checked on a
/// campaign measured with it elsewhere (the world's base frame moved by millimetres and
/// tenths of a degree) in another region of the workspace. Without the rebase the setup's
/// offset swamps the robot's error; with it the robot's error is back at the noise of the
/// identification (CMM 0.02 mm per axis, 0.035 mm as a 3D RMS, plus the calibration's own
/// uncertainty), and the rebase recovers the moved frame.
#[test]
fn evaluate_rebase_reregisters_only_the_base_frame() {
    use kinematics::workflow::{evaluate_campaign, evaluate_campaign_rebased};
    let world = World::new(vec![]);
    let train = campaign(&world, Design::IsoCycles, 21);
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    let start = ParameterSet::nominal(hybrid.parameters());
    let calib = identify(
        hybrid.as_ref(),
        &start,
        &train.identification,
        &IdentifyOptions::default(),
    )
    .unwrap()
    .params;
    let mut moved = world.clone();
    moved.geometry.dxyz = [
        moved.geometry.dxyz[0] + 4.0,
        moved.geometry.dxyz[1] - 2.5,
        moved.geometry.dxyz[2] + 1.5,
    ];
    moved.geometry.dalpha += 0.2;
    moved.geometry.dbeta -= 0.15;
    // Poses of the outer half of phi1's range only: another region than the training's.
    let ws = Workspace::default();
    let poses: Vec<[f64; 3]> = ws
        .random_deg(400, 77)
        .into_iter()
        .filter(|q| q[1] > 110.0)
        .take(40)
        .collect();
    assert!(poses.len() >= 30);
    let other =
        parse_campaign(&moved.campaign_csv(&poses, &reference_poses_deg(), Design::IsoCycles, 5))
            .unwrap();
    let plain = evaluate_campaign(hybrid.as_ref(), &calib, &other, None).unwrap();
    let rebased = evaluate_campaign_rebased(hybrid.as_ref(), &calib, &other, None, true).unwrap();
    eprintln!(
        "plain mean {:.4} mm, rebased {:.4} mm, rebase rms {:.4}",
        plain.identification.mean_mm,
        rebased.identification.mean_mm,
        rebased.rebase.as_ref().unwrap().rms_mm
    );
    assert!(plain.identification.mean_mm > 1.0);
    assert!(
        rebased.identification.rms_mm < 0.06,
        "{:?}",
        rebased.identification
    );
    let b = rebased.rebase.unwrap();
    assert_eq!(b.parameters.len(), 6);
    let value = |n: &str| b.parameters.iter().find(|p| p.name == n).unwrap().value;
    let was = |n: &str| calib.values[calib.specs.iter().position(|s| s.name == n).unwrap()];
    // The frame moved by (4, -2.5, 1.5) mm: recovered to 0.05 mm (40 poses, 0.02 mm noise).
    for (n, d) in [("dx", 4.0), ("dy", -2.5), ("dz", 1.5)] {
        assert!(
            (value(n) - was(n) - d).abs() < 0.05,
            "{n}: {} -> {}",
            was(n),
            value(n)
        );
    }
    // Too few poses for six parameters: refused with the reason.
    let few: Vec<[f64; 3]> = poses[..4].to_vec();
    let small = parse_campaign(&moved.campaign_csv(&few, &[], Design::IsoCycles, 5)).unwrap();
    let err = evaluate_campaign_rebased(hybrid.as_ref(), &calib, &small, None, true)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("rebase: 4 identification poses") && err.contains("6"),
        "{err}"
    );
}

/// The dashboard's demo campaign (`server/src/http/demo.rs`: the thesis' arm-1 truth, 15
/// boundary poses, 5 reference poses x 30, noise only) must show a newcomer a diagnosis that
/// adds nothing and calls nothing unexplained (issue 15: it had flagged a pose).
#[test]
fn the_demo_campaigns_noise_is_not_called_structure() {
    use kinematics::paragrip::boundary_poses_deg;
    use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
    let model = kinematics::model_by_name("hybrid").unwrap();
    let truth = thesis_arm1("hybrid", model.parameters()).unwrap();
    let poses = boundary_poses_deg(15).iter().map(|q| q.to_vec()).collect();
    let c = simulate(
        model.as_ref(),
        &truth.si(),
        &SimulationSpec::paragrip(poses, 1),
    )
    .unwrap();
    let data = arm_data(&c, None, model.as_ref()).unwrap();
    let r = run_diagnosis(&data);
    assert!(r.effects.is_empty(), "{:?}", r.effects);
    assert!(
        !r.unexplained,
        "{:?} p {:?}",
        r.unexplained_poses, r.residual_p_value
    );
}

/// The encoder noise the diagnosis assumes (thesis Table 6-1 for the PARAGRIP arm) is
/// tested on the repeated cycles. A lab whose readings are better than that (here exact)
/// cycles tighter than the assumption allows: before the test the CMM noise came out as 0
/// with one effective degree of freedom, and the tests of what is left lost their power (an
/// outside simulator's effect that no candidate explains was reported explained). Now the
/// encoder noise is scaled to what the cycles support and the CMM noise is recovered; where
/// the world draws the assumed noise the assumption stands; a stated noise is taken as given.
#[test]
fn the_encoder_noise_assumed_is_tested_on_the_cycles() {
    use kinematics::diagnose::{DiagnoseOptions, EncoderNoiseSource};
    let mut exact = World::new(vec![]);
    exact.encoder_deg = [0.0; 3];
    exact.cmm_mm = 0.01;
    let data = campaign(&exact, Design::IsoCycles, 4101);
    let r = run_diagnosis(&data);
    assert_eq!(
        r.encoder_noise_source,
        EncoderNoiseSource::Cycles,
        "{:?}",
        r.warnings
    );
    assert!(
        r.encoder_noise_deg.iter().all(|e| *e < 0.001),
        "{:?}",
        r.encoder_noise_deg
    );
    // The pure error of 5 x 30 reference cycles and the identification poses' lack of fit,
    // several hundred degrees of freedom: 20 % is beyond four standard errors.
    let cmm = r.cmm_noise_mm.unwrap();
    assert!((cmm / 0.01 - 1.0).abs() < 0.2, "CMM {cmm} mm for 0.01");
    assert!(r.effects.is_empty() && !r.unexplained, "{:?}", r.effects);
    assert!(r.warnings.iter().any(|w| w.contains("--encoder-noise-deg")));

    let stated = DiagnoseOptions {
        encoder_noise_deg: Some(vec![0.0; 3]),
        ..Default::default()
    };
    let r = diagnose_samples_with("hybrid", &data.identification, &data.reference, &stated);
    assert_eq!(r.encoder_noise_source, EncoderNoiseSource::Option);
    assert_eq!(r.encoder_noise_deg, vec![0.0; 3]);
    assert!((r.cmm_noise_mm.unwrap() / 0.01 - 1.0).abs() < 0.2);

    let assumed = World::new(vec![]);
    let r = run_diagnosis(&campaign(&assumed, Design::IsoCycles, 4101));
    assert_eq!(
        r.encoder_noise_source,
        EncoderNoiseSource::Model,
        "{:?}",
        r.warnings
    );
    assert!((r.encoder_noise_deg[0] - 0.003).abs() < 1e-12);
}

/// `diagnose --validate`: an effect the other campaign also has is kept and lowers the
/// error there; when the other campaign's robot lacks it (another robot's transmission,
/// say), the gate refuses it although the training campaign alone would keep it.
/// `diagnose` of `train` with `other` as its validation campaign (named `other.csv`).
fn validated(
    req: &kinematics::workflow::DiagnoseRequest,
    train: &Campaign,
    other: &Campaign,
) -> Result<kinematics::diagnose::DiagnoseReport, kinematics::workflow::WorkflowError> {
    kinematics::workflow::diagnose(
        req,
        train,
        Some(kinematics::workflow::ValidationCampaign {
            name: "other.csv",
            campaign: other,
        }),
        &kinematics::runner::Sequential,
        &|| 0.0,
    )
}

#[test]
fn validation_keeps_only_effects_that_improve_the_other_campaign() {
    use kinematics::workflow::{diagnose, DiagnoseRequest, Request};
    let (_, transmission) = library_effects()
        .into_iter()
        .find(|(n, _)| *n == "transmission_phi1")
        .unwrap();
    let with = World::new(vec![transmission]);
    let without = World::new(vec![]);
    let train = campaign_file(&with, Design::IsoCycles, 41);
    let req =
        DiagnoseRequest::from_json(serde_json::json!({"only": ["transmission_phi1", "drift"]}))
            .unwrap();
    let run = |other: &Campaign| validated(&req, &train, other).unwrap();
    let alone = diagnose(&req, &train, None, &kinematics::runner::Sequential, &|| 0.0).unwrap();
    assert_eq!(alone.effects, ["transmission_phi1"]);
    assert!(alone.validation.is_none());

    let same = run(&campaign_file(&with, Design::Shuffled, 42));
    assert_eq!(same.effects, ["transmission_phi1"]);
    let v = same.validation.as_ref().unwrap();
    assert_eq!(v.file, "other.csv");
    assert!(v.after.rms_mm < 0.8 * v.before.rms_mm, "{v:?}");
    assert!(same.steps[0].validation_rms_mm.is_some());

    let other = run(&campaign_file(&without, Design::Shuffled, 43));
    assert!(other.effects.is_empty(), "{:?}", other.effects);
    let v = other.validation.as_ref().unwrap();
    assert_eq!(v.before, v.after);
}

/// Gravity with an encoder gain error of phi1 (ISO design, seed 1326 of the matrix): gravity
/// is kept, and beside it the gain error adds too little for the BIC, because over phi1's
/// range gravity's parameters take up most of a gain error. The gain error passed every test
/// on its own in the first step, so the report names it beside gravity (`alongside`) and
/// calls the step ambiguous; before, it was dropped without a word.
#[test]
fn an_effect_taken_up_by_the_one_kept_is_named_beside_it() {
    let truth: Vec<TrueEffect> = ["gravity", "scale_phi1"]
        .iter()
        .map(|n| library_effect(n))
        .collect();
    let data = campaign(&World::new(truth), Design::IsoCycles, 1326);
    let r = run_diagnosis(&data);
    assert_eq!(r.effects, ["gravity"]);
    let step = &r.steps[0];
    assert!(step.ambiguous);
    let rival = step
        .rivals
        .iter()
        .find(|v| v.effect == "scale_phi1")
        .unwrap_or_else(|| panic!("{:?}", step.rivals));
    assert!(rival.alongside && !rival.passes, "{rival:?}");
    // Its held-out error beside gravity is computed for the report (the BIC screen had left
    // it without one).
    assert!(
        rival.heldout_rms_mm.is_finite() && rival.heldout_rms_mm > 0.0,
        "{rival:?}"
    );
}

/// A validation campaign measured in the setup diagnosed (`validate_same_setup`) keeps the
/// frame fitted here: the robot's error in another region or on another day, where one
/// measured elsewhere has its base frame re-registered first. Shown by moving the other
/// campaign's instrument by 2 mm along x: re-registered, the move disappears; taken as the
/// same setup, every pose keeps it.
#[test]
fn a_validation_campaign_of_the_same_setup_keeps_the_frame_fitted_here() {
    use kinematics::workflow::{diagnose, DiagnoseRequest, Request};
    let (_, transmission) = library_effects()
        .into_iter()
        .find(|(n, _)| *n == "transmission_phi1")
        .unwrap();
    let with = World::new(vec![transmission]);
    let train = campaign_file(&with, Design::IsoCycles, 41);
    let other = campaign_file(&with, Design::Shuffled, 42);
    let mut moved = other.clone();
    for r in &mut moved.rows {
        r.position_mm[0] += 2.0;
    }
    let run = |other: &Campaign, same_setup: bool| {
        let req = DiagnoseRequest::from_json(serde_json::json!({
            "only": ["transmission_phi1"],
            "validate_same_setup": same_setup,
        }))
        .unwrap();
        validated(&req, &train, other).unwrap()
    };
    // The world's frame is the same in both campaigns: the same setup, truly. The effect
    // transfers either way.
    let same = run(&other, true);
    assert_eq!(same.effects, ["transmission_phi1"]);
    let v = same.validation.as_ref().unwrap();
    assert!(!v.rebased);
    assert!(v.after.rms_mm < 0.8 * v.before.rms_mm, "{v:?}");
    // Moved by 2 mm: re-registered, the errors are those of the unmoved campaign (to the
    // fit's convergence, 1e-6 mm); as the same setup, each pose is off by about the move
    // (the CMM noise is 0.02 mm and the effect tens of micrometres).
    let rebased = run(&moved, false).validation.unwrap();
    let unmoved = run(&other, false).validation.unwrap();
    assert!(rebased.rebased);
    assert!((rebased.before.rms_mm - unmoved.before.rms_mm).abs() < 1e-6);
    assert!((rebased.after.rms_mm - unmoved.after.rms_mm).abs() < 1e-6);
    let kept = run(&moved, true).validation.unwrap();
    assert!(
        kept.before.mean_mm > 1.9 && kept.before.mean_mm < 2.1,
        "{kept:?}"
    );
    // Without a validation campaign, or with a setup the campaign diagnosed does not have,
    // the request is refused by field.
    let req = DiagnoseRequest::from_json(serde_json::json!({"validate_same_setup": true})).unwrap();
    let e = diagnose(&req, &train, None, &kinematics::runner::Sequential, &|| 0.0).unwrap_err();
    assert!(e.to_string().contains("validate_same_setup"), "{e}");
    let mut elsewhere = other.clone();
    for r in &mut elsewhere.rows {
        r.setup = "tracker-2".into();
    }
    let e = validated(&req, &train, &elsewhere).unwrap_err().to_string();
    assert!(
        e.contains("validate_same_setup") && e.contains("'tracker-2'"),
        "{e}"
    );
}

/// With several setups diagnosed, a same-setup validation row is taken in the frame of its
/// own setup: the diagnosed campaign's setup B is measured 2 mm off along x (its frame
/// takes that up), and validation rows labelled B carry the same 2 mm, rows labelled A none.
/// In the wrong frame either would be 2 mm off.
#[test]
fn a_same_setup_validation_row_takes_the_frame_of_its_own_setup() {
    use kinematics::workflow::{DiagnoseRequest, Request};
    let world = World::new(vec![]);
    let label = |c: &mut Campaign, of: &dyn Fn(usize) -> &'static str, shift_b: bool| {
        let poses: Vec<String> = {
            let mut p: Vec<String> = c.rows.iter().map(|r| r.pose.clone()).collect();
            p.dedup();
            p
        };
        for r in &mut c.rows {
            let k = poses.iter().position(|p| *p == r.pose).unwrap();
            r.setup = of(k).into();
            if shift_b && r.setup == "B" {
                r.position_mm[0] += 2.0;
            }
        }
    };
    let mut train = campaign_file(&world, Design::IsoCycles, 61);
    label(&mut train, &|k| if k % 2 == 0 { "A" } else { "B" }, true);
    let req = DiagnoseRequest::from_json(serde_json::json!({
        "only": ["drift"],
        "validate_same_setup": true,
    }))
    .unwrap();
    let run = |other: &Campaign| validated(&req, &train, other);
    let mut b = campaign_file(&world, Design::IsoCycles, 62);
    label(&mut b, &|_| "B", true);
    let mut a = campaign_file(&world, Design::IsoCycles, 62);
    label(&mut a, &|_| "A", false);
    // CMM noise 0.02 mm per axis and encoder noise: errors of a few hundredths, far from 2.
    for (name, c) in [("B", &b), ("A", &a)] {
        let v = run(c).unwrap().validation.unwrap();
        assert!(!v.rebased);
        assert!(v.before.mean_mm < 0.2, "setup {name}: {v:?}");
    }
    // A validation campaign without identification poses is refused by field.
    let mut empty = a.clone();
    empty
        .rows
        .retain(|r| r.role != kinematics::campaign::Role::Identification);
    let e = run(&empty).unwrap_err().to_string();
    assert!(
        e.contains("validate") && e.contains("no identification poses"),
        "{e}"
    );
}

/// Issue 19: level 3 on a sag it did not make. The world's gravity is lumped drive
/// compliances of phi1 and phi4 under assumed link masses and a tilt of the base bearing
/// (`world.rs`), not `ArmStiffness`. Level 3 (the stiffness model's sag added, eq. 4.51) must
/// not be worse than level 2 there, and the diagnosis' `gravity` effect must take the
/// reference AP to within 1.5x of the fit with the true structure declared. Three seeds of
/// the ISO design; the figures are printed for the README.
#[test]
fn level_3_and_the_gravity_effect_on_a_sag_the_stiffness_model_did_not_make() {
    use kinematics::accuracy::reference_accuracy;
    use kinematics::stiffness::arm::ArmStiffness;
    use kinematics::stiffness::level3::WithGravity;
    use kinematics::Model;
    let lib = library_effects();
    let gravity = lib.iter().find(|(n, _)| *n == "gravity").unwrap().1.clone();
    let world = World::new(vec![gravity]);
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    let level3 = WithGravity::new(
        kinematics::model_by_name("hybrid").unwrap(),
        ArmStiffness::default(),
    );
    let seeds = [3101u64, 3102, 3103];
    let (mut l2, mut l3, mut diag, mut declared) = (0.0, 0.0, 0.0, 0.0);
    for seed in seeds {
        let data = campaign(&world, Design::IsoCycles, seed);
        for (k, model) in [hybrid.as_ref() as &dyn Model, &level3]
            .into_iter()
            .enumerate()
        {
            let id = identify(
                model,
                &ParameterSet::nominal(model.parameters()),
                &data.identification,
                &IdentifyOptions::default(),
            )
            .unwrap();
            let ap = reference_accuracy(model, &id.params.si(), &data.reference).ap_mean_mm;
            if k == 0 {
                l2 += ap / 3.0;
            } else {
                l3 += ap / 3.0;
            }
        }
        let r = run_diagnosis(&data);
        assert!(
            r.effects.contains(&"gravity".to_string()),
            "seed {seed}: {:?}",
            r.effects
        );
        diag += r.after.reference.ap_mean_mm / 3.0;
        declared += declared_fit_ap(&data, &["gravity"]) / 3.0;
    }
    eprintln!(
        "reference AP mean over 3 seeds: level 2 {l2:.4} mm, level 3 {l3:.4} mm, diagnosis \
         (gravity effect) {diag:.4} mm, true structure declared {declared:.4} mm"
    );
    assert!(l3 <= l2, "level 3 {l3} is worse than level 2 {l2}");
    assert!(
        diag <= 1.5 * declared,
        "the gravity effect {diag} is not within 1.5x of the true structure {declared}"
    );
}

/// A drift too slow to pass the selection's breadth test on the identification poses (a
/// base frame takes up its mean over their 40 minutes) still moves the reference poses,
/// measured over the next 100 minutes: the case of the varied matrix (ISO design, a
/// backlash of phi1 at twice the matrix' size, a drift of 0.114 mm/h, seed 8019) where the
/// cycles' scatter had been taken for a CMM noise of 0.040 mm (the world's is 0.02 mm) and
/// nothing was called unexplained while the AP stayed four times the declared fit's.
/// Now the pure error takes a straight line in time out of each pose's cycles (the noise
/// within the matrix' 30 %), and the cycles' creep is reported as structure.
#[test]
fn a_drift_that_shows_in_the_reference_cycles_is_not_taken_for_noise() {
    use super::matrix::resized;
    let world = World::new(vec![
        resized(&library_effect("backlash_phi1"), 1.956, 1.0, 0),
        resized(&library_effect("drift"), 0.423, 1.0, 0),
    ]);
    let data = campaign(&world, Design::IsoCycles, 8019);
    let r = run_diagnosis(&data);
    let cmm = r.cmm_noise_mm.expect("a noise floor from the cycles");
    assert!((cmm / 0.02 - 1.0).abs() <= 0.3, "CMM noise {cmm} mm");
    let p = r.cycle_trend_p_value.expect("timed cycles are tested");
    assert!(p < 1e-5, "creep p {p:e}");
    assert!(r.unexplained);
    assert!(
        r.warnings.iter().any(|w| w.contains("creep with time")),
        "{:?}",
        r.warnings
    );
}

/// The reference poses judge the model they did not choose (`diagnose/reference.rs`): their
/// deviations against what the model's parameter uncertainty and the noise allow.
/// - Noise alone (ISO design, five seeds): the right model passes (p above 1e-3), and the AP
///   it expects is the AP seen. For a 3-D Gaussian E|d| is 0.92 sqrt(trace); the mean over
///   five poses scatters by about 0.17 of that, so the ratio lies within 0.92 +- 3 x 0.17.
/// - The same campaigns with the instrument bumped by 0.1 mm in x between the
///   identification poses and the reference cycles (as a tracker knocked between two
///   sessions): the identification residual cannot show it, the reference test must (below
///   1e-5, `unexplained`, the warning naming the reference poses).
#[test]
fn the_reference_poses_judge_the_model_they_did_not_choose() {
    let world = World::new(vec![]);
    for seed in 1000..1005 {
        let mut data = campaign(&world, Design::IsoCycles, seed);
        let r = run_diagnosis(&data);
        let p = r
            .reference_p_value
            .expect("reference poses and a noise floor");
        let expected = r.expected_ap_mm.expect("with the p value");
        let ratio = r.after.reference.ap_mean_mm / expected;
        assert!(p > 1e-3, "seed {seed}: p {p:e}");
        assert!(
            (0.92 - ratio).abs() < 3.0 * 0.17,
            "seed {seed}: AP / expected {ratio}"
        );
        assert!(!r.unexplained, "seed {seed}: {:?}", r.warnings);

        for s in data.reference.iter_mut() {
            s.measured.x += 1e-4;
        }
        let r = run_diagnosis(&data);
        let p = r
            .reference_p_value
            .expect("reference poses and a noise floor");
        assert!(p < 1e-5, "seed {seed}, bumped: p {p:e}");
        assert!(r.unexplained, "seed {seed}, bumped");
        assert!(
            r.warnings
                .iter()
                .any(|w| w.contains("reference poses deviate")),
            "seed {seed}: {:?}",
            r.warnings
        );
        assert!(
            r.residual_p_value.is_some_and(|p| p > 1e-3),
            "the identification poses are clean"
        );
    }
}

/// The diagnosis of a world with these library effects, checked for what every matrix case
/// must show: the true effects found (in any order), nothing unexplained, and the reference
/// AP within the 1.3x of the fit with the true structure declared up front.
fn found_right(truth: &[&str], design: Design, seed: u64) -> kinematics::diagnose::DiagnoseReport {
    let data = library_campaign(truth, design, seed);
    let r = run_diagnosis(&data);
    let mut found = r.effects.clone();
    found.sort();
    let mut expected: Vec<&str> = truth.to_vec();
    expected.sort();
    assert_eq!(found, expected, "{:?}", r.steps);
    assert!(!r.unexplained, "{:?}", r.warnings);
    let declared = declared_fit_ap(&data, truth);
    assert!(
        r.after.reference.ap_mean_mm <= 1.3 * declared,
        "AP {} against {declared} declared",
        r.after.reference.ap_mean_mm
    );
    r
}

/// A 60-pose campaign of a world with these library effects at their matrix sizes.
fn library_campaign(names: &[&str], design: Design, seed: u64) -> ArmData {
    let effects: Vec<TrueEffect> = names.iter().map(|n| library_effect(n)).collect();
    campaign(&World::new(effects), design, seed)
}

/// Two effects that each fail the selection's tests alone are found together: the matrix'
/// ISO case of a third-order transmission error of phi1 with a gain error of phi4 (seed
/// 1852), where each alone lowers the BIC by 36 and 46 and fails the breadth test (-0.05,
/// 0.09 against the bar 0.15), so nothing was added and the structure was called
/// unexplained with the AP at twice the declared fit's (0.0287 against 0.0145 mm). The pair
/// step tries the best candidates two at a time under the same tests.
#[test]
fn two_effects_that_fail_alone_are_found_together() {
    let r = found_right(
        &["transmission_phi1", "scale_phi4"],
        Design::IsoCycles,
        1852,
    );
    let together: Vec<(&str, Option<&str>)> = r
        .steps
        .iter()
        .map(|s| (s.effect.as_str(), s.together_with.as_deref()))
        .collect();
    assert!(
        together.contains(&("transmission_phi1", Some("scale_phi4")))
            && together.contains(&("scale_phi4", Some("transmission_phi1"))),
        "{together:?}"
    );
}

/// The pair step runs only while structure is left, and keeps a pair only when it leaves
/// none: the matrix' shuffled case of gravity with a gain error of phi1 (seed 1323), where
/// gravity alone leaves the lack of fit at p = 0.65 against the pure error and the gain
/// error is named beside it. Without that condition a pair of order-1 transmission errors
/// was added on top (`select::pair_step`, docs/diagnosis-matrix.md, twelfth session).
#[test]
fn no_pair_is_tried_when_nothing_is_left_to_explain() {
    let data = library_campaign(&["gravity", "scale_phi1"], Design::Shuffled, 1323);
    let r = run_diagnosis(&data);
    assert_eq!(r.effects, ["gravity"], "{:?}", r.steps);
    assert!(r.steps.iter().all(|s| s.together_with.is_none()));
    let gravity = &r.steps[0];
    assert!(
        gravity.ambiguous && gravity.rivals.iter().any(|v| v.effect == "scale_phi1"),
        "{:?}",
        gravity.rivals
    );
    assert!(!r.unexplained, "{:?}", r.warnings);
}

/// A true effect the sign test refuses is kept when it leaves nothing unexplained: the
/// matrix' ISO case of a gain error of phi1 beside a drift (seed 2279). Beside the drift
/// the gain error lowers the BIC by 70 and the held-out error by 17 %, but of the 7 poses
/// where it moves the TCP by more than the noise 4 improve (sign-test p = 0.5, bar 0.2), so
/// the drift was kept alone, the structure called unexplained and the AP left at 2.4 times
/// the declared fit's (0.084 against 0.035 mm). With it the lack of fit is at p = 0.60
/// (`select::closing_singles`).
#[test]
fn an_effect_the_sign_test_refuses_is_kept_when_it_closes_the_model() {
    let r = found_right(&["scale_phi1", "drift"], Design::IsoCycles, 2279);
    let gain = r.steps.iter().find(|s| s.effect == "scale_phi1").unwrap();
    assert!(gain.closes && gain.evidence.sign_p_value > 0.2, "{gain:?}");
    assert!(gain.rivals.iter().all(|v| !v.passes), "{:?}", gain.rivals);
}

/// `--max-effects` bounds the effects a pair step adds too: with room for one effect the
/// seed-1852 campaign, whose two effects are only found together, gets no pair.
#[test]
fn a_pair_is_not_tried_beyond_the_effects_allowed() {
    let data = library_campaign(
        &["transmission_phi1", "scale_phi4"],
        Design::IsoCycles,
        1852,
    );
    let opts = kinematics::diagnose::DiagnoseOptions {
        max_effects: 1,
        ..Default::default()
    };
    let r = diagnose_samples_with("hybrid", &data.identification, &data.reference, &opts);
    assert!(r.steps.len() <= 1, "{:?}", r.steps);
    assert!(r.steps.iter().all(|s| s.together_with.is_none()));
}

/// The effects of a varied-study world found, with nothing unexplained and the AP within
/// 1.3 times the fit with the true structure declared (the matrix' acceptance).
fn world_found_right(
    names: &[&str],
    truth: Vec<TrueEffect>,
    design: Design,
    seed: u64,
) -> kinematics::diagnose::DiagnoseReport {
    let data = campaign(&World::new(truth.clone()), design, seed);
    let r = run_diagnosis(&data);
    let mut found = r.effects.clone();
    found.sort();
    let mut expected: Vec<&str> = names.to_vec();
    expected.sort();
    assert_eq!(found, expected, "{:?} {:?}", r.steps, r.exchanges);
    assert!(!r.unexplained, "{:?}", r.warnings);
    let declared = declared_world_fit_ap(&data, names, &truth);
    assert!(
        r.after.reference.ap_mean_mm <= 1.3 * declared,
        "AP {} against {declared} declared",
        r.after.reference.ap_mean_mm
    );
    r
}

/// An effect the forward selection kept early is exchanged for one that fits better with no
/// more parameters (`diagnose/exchange.rs`): the varied study's shuffled gravity at 1.46x
/// with a gain error of phi4 at 2.2x (seed 8017). The first step kept an order-1
/// transmission error of phi4, which over phi4's range is nearly its gain error and took up
/// some of gravity too (BIC 517 below the geometry's, the gain error's 400); gravity came
/// second, and the gain error never passed beside them. The AP stayed at 0.0142 mm against
/// 0.0104 mm for the declared truth (1.37x). Replaced, the AP is the declared fit's.
#[test]
fn an_effect_kept_early_is_exchanged_for_one_that_fits_better() {
    let gravity = TrueEffect::Gravity {
        c1_deg_per_nm: 0.00218784,
        c4_deg_per_nm: 0.00218784,
        tilt_deg_per_nm: 0.000437568,
    };
    let gain = TrueEffect::Scale {
        joint: 2,
        s: 0.0033375,
    };
    let r = world_found_right(
        &["gravity", "scale_phi4"],
        vec![gravity, gain],
        Design::Shuffled,
        8017,
    );
    assert!(
        r.exchanges
            .iter()
            .any(|x| x.removed == "transmission_phi4" && x.added.as_deref() == Some("scale_phi4")),
        "{:?}",
        r.exchanges
    );
    let step = r.steps.iter().find(|s| s.effect == "scale_phi4").unwrap();
    assert_eq!(step.replaces.as_deref(), Some("transmission_phi4"));
    assert!(r
        .exchanges
        .iter()
        // The forward step's bar (bic_threshold, -10) and a lower held-out error.
        .all(|x| x.delta_bic < -10.0 && x.heldout_rms_after_mm < x.heldout_rms_before_mm));
}

/// An effect that the ones added after it take up is taken out: the varied study's shuffled
/// fourth-order transmission error of phi4 at 0.94x with a gain error of phi1 at 2.3x (seed
/// 8027). Gravity was kept first (it does part of what the two do), the two came after it,
/// and beside them gravity no longer earns its three parameters.
#[test]
fn an_effect_the_later_ones_take_up_is_taken_out() {
    let transmission = TrueEffect::Transmission {
        joint: 2,
        order: 4,
        a_deg: -0.0233985,
        b_deg: 0.0140391,
    };
    let gain = TrueEffect::Scale {
        joint: 1,
        s: -0.00338712,
    };
    let r = world_found_right(
        &["transmission_phi4", "scale_phi1"],
        vec![transmission, gain],
        Design::Shuffled,
        8027,
    );
    assert!(
        r.exchanges
            .iter()
            .any(|x| x.removed == "gravity" && x.added.is_none()),
        "{:?}",
        r.exchanges
    );
    assert!(r.steps.iter().all(|s| s.effect != "gravity"));
}

/// Orders the BIC cannot tell apart are told apart by a validation campaign. An order-2
/// transmission error of phi0 beside a backlash of phi4 (iso design, seed 1709): order 1
/// fits this campaign 0.6 BIC units better, within the refit's margin of 2, and is kept;
/// another campaign of the same robot (shuffled, other poses) is predicted better by order
/// 2, which then replaces it, and the reference AP comes down to the declared structure's.
/// Where the BIC does decide (seed 1708: order 2 worse by 11.6) the validation campaign
/// does not overrule it.
#[test]
fn a_validation_campaign_decides_between_orders_the_bic_cannot_tell_apart() {
    use kinematics::workflow::{diagnose, DiagnoseRequest, Request};
    let lib = library_effects();
    let pick = |n: &str| lib.iter().find(|(m, _)| *m == n).unwrap().1.clone();
    let names = ["transmission_phi0", "backlash_phi4"];
    let truth: Vec<TrueEffect> = names.iter().map(|n| pick(n)).collect();
    let world = World::new(truth.clone());
    let orders = |r: &kinematics::diagnose::DiagnoseReport| {
        r.effect_specs
            .iter()
            .find(|e| e.name == "transmission_phi0")
            .and_then(|e| e.orders.clone())
    };
    let req = DiagnoseRequest::from_json(serde_json::json!({"validate_same_setup": true})).unwrap();
    let train = campaign_file(&world, Design::IsoCycles, 1709);
    let alone = diagnose(
        &DiagnoseRequest::default(),
        &train,
        None,
        &kinematics::runner::Sequential,
        &|| 0.0,
    )
    .unwrap();
    assert_eq!(orders(&alone), Some(vec![1]));
    let with = validated(&req, &train, &campaign_file(&world, Design::Shuffled, 1710)).unwrap();
    assert_eq!(orders(&with), Some(vec![2]));
    // The step says that the validation campaign, not its evidence, chose the order.
    let step = |r: &kinematics::diagnose::DiagnoseReport| {
        r.steps
            .iter()
            .find(|s| s.effect == "transmission_phi0")
            .cloned()
            .expect("the transmission's step")
    };
    assert!(step(&alone)
        .reordered
        .is_none_or(|r| r.decided_by != kinematics::diagnose::ReorderBy::Validation));
    let r = step(&with)
        .reordered
        .expect("the order changed after the selection");
    eprintln!("{}", r.label());
    assert_eq!(r.from, vec![1]);
    assert_eq!(r.decided_by, kinematics::diagnose::ReorderBy::Validation);
    assert!(
        r.delta_bic.abs() <= 2.0,
        "within the margin: {}",
        r.delta_bic
    );
    let [old, new] = r.validation_rms_mm.expect("the validation errors");
    assert!(new < old, "{old} -> {new}");
    let data = kinematics::dataset::arm_data(
        &train,
        None,
        kinematics::model_by_name("hybrid").unwrap().as_ref(),
    )
    .unwrap();
    let declared = declared_world_fit_ap(&data, &names, &truth);
    let (before, after) = (
        alone.after.reference.ap_mean_mm,
        with.after.reference.ap_mean_mm,
    );
    eprintln!("reference AP {before:.4} -> {after:.4} mm, declared structure {declared:.4} mm");
    // The AP bound of the matrix' right cases (1.3 times the declared structure's).
    assert!(
        after <= 1.3 * declared && before > 1.2 * after,
        "{before} -> {after}, declared {declared}"
    );

    let train = campaign_file(&world, Design::IsoCycles, 1708);
    let with = validated(&req, &train, &campaign_file(&world, Design::Shuffled, 1709)).unwrap();
    assert_eq!(orders(&with), Some(vec![1]));
}

/// A same-setup validation campaign is judged by the model kept: a large backlash leaves
/// the geometric model far off it, which is no sign of another frame (an outside check: 21
/// of 90 runs were told to leave `--validate-same-setup` out). Moved by 2 mm it is. And a
/// validation campaign without approach directions is said to be so once, not per joint.
#[test]
fn a_same_setup_validation_is_judged_by_the_model_kept_and_missing_directions_said_once() {
    use kinematics::workflow::Request;
    let world = World::new(vec![TrueEffect::Backlash {
        joint: 2,
        b_deg: 0.1,
    }]);
    let req = kinematics::workflow::DiagnoseRequest::from_json(
        serde_json::json!({"validate_same_setup": true}),
    )
    .unwrap();
    let train = campaign_file(&world, Design::IsoCycles, 1801);
    let other = campaign_file(&world, Design::Shuffled, 1802);
    let frame = |r: &kinematics::diagnose::DiagnoseReport| {
        r.warnings
            .iter()
            .any(|w| w.contains("leave that option out"))
    };
    let same = validated(&req, &train, &other).unwrap();
    let v = same.validation.as_ref().unwrap();
    let floor = same.noise_floor_mm.unwrap();
    eprintln!(
        "kept {:?}; validation {:.4} -> {:.4} mm rms, floor {floor:.4} mm",
        same.effects, v.before.rms_mm, v.after.rms_mm
    );
    assert_eq!(same.effects, ["backlash_phi4"]);
    // The world's link stops b/2 short on the side it came from, as a gear's play does;
    // the fitted full width is positive for it (within the 10 % a 60-pose fit allows).
    let b = same
        .parameters
        .iter()
        .find(|p| p.name == "backlash_phi4.b")
        .unwrap()
        .value;
    assert!((b - 0.1).abs() < 0.01, "backlash_phi4.b = {b}");
    assert!(v.before.rms_mm > 10.0 * floor, "the geometry is far off it");
    assert!(!frame(&same), "{:?}", same.warnings);
    let mut moved = other.clone();
    for r in &mut moved.rows {
        r.position_mm[0] += 2.0;
    }
    let moved = validated(&req, &train, &moved).unwrap();
    assert!(frame(&moved), "{:?}", moved.warnings);
    let mut blind = other.clone();
    for r in &mut blind.rows {
        r.dir = vec![None; r.dir.len()];
    }
    let blind = validated(&req, &train, &blind).unwrap();
    let said: Vec<&String> = blind
        .warnings
        .iter()
        .filter(|w| w.contains("dir_"))
        .collect();
    eprintln!("{said:?}");
    assert_eq!(said.len(), 1, "{said:?}");
    assert!(
        said[0].contains("gives no dir_phi0, dir_phi1, dir_phi4"),
        "{}",
        said[0]
    );
}
