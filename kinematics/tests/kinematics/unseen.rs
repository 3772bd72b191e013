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

use super::diagnose::{declared_ap, diagnose_samples};
use super::world::{Design, TrueEffect, World};

/// A 60-pose campaign of `world` as a lab's file.
pub fn campaign_file(world: &World, design: Design, seed: u64) -> Campaign {
    let poses = Workspace::default().random_deg(60, seed);
    let csv = world.campaign_csv(&poses, &reference_poses_deg(), design, seed);
    parse_campaign(&csv).expect("the world writes valid campaigns")
}

/// The same, read for the hybrid model.
pub fn campaign(world: &World, design: Design, seed: u64) -> ArmData {
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    arm_data(&campaign_file(world, design, seed), None, hybrid.as_ref()).unwrap()
}

/// The hybrid model with these library effects, identified on the campaign's identification
/// poses; returns the reference AP mean (mm) of the fit.
pub fn declared_fit_ap(data: &ArmData, effects: &[&str]) -> f64 {
    let joints: Vec<String> = ["phi0", "phi1", "phi4"].map(String::from).to_vec();
    let lib = library_effects();
    let effs: Vec<Effect> = effects
        .iter()
        .map(|n| {
            // The true structure, orders included: a transmission error is declared with
            // the harmonic order the world has (the effect's default, order 1, is not it).
            let orders = lib.iter().find(|(m, _)| m == n).and_then(|(_, e)| match e {
                TrueEffect::Transmission { order, .. } => Some(vec![*order]),
                _ => None,
            });
            let spec = EffectSpec {
                name: n.to_string(),
                orders,
                t0_c: Some(22.0),
            };
            Effect::from_spec(&spec, &joints).unwrap()
        })
        .collect();
    let m = Augmented::new("hybrid", effs).unwrap();
    declared_ap(&m, &data.identification, &data.reference)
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

pub fn run_diagnosis(data: &ArmData) -> kinematics::diagnose::DiagnoseReport {
    diagnose_samples("hybrid", &data.identification, &data.reference)
}

/// Whether a design can show the effect at all: the ISO cycle design has no payload and a
/// constant temperature.
fn observable(effect: &str, design: Design) -> bool {
    !(design == Design::IsoCycles && matches!(effect, "payload" | "thermal"))
}

/// One case of the matrix: a world with `truth` effects, diagnosed blind.
#[derive(Debug, Clone)]
pub struct CaseOutcome {
    pub design: Design,
    pub truth: Vec<&'static str>,
    pub seed: u64,
    pub found: Vec<String>,
    /// True effects not found but reported as a rival of an ambiguous step.
    pub as_rival: Vec<String>,
    pub ap_before: f64,
    pub ap_after: f64,
    pub ap_declared: f64,
    pub cmm_mm: Option<f64>,
    pub unexplained: bool,
}

impl CaseOutcome {
    /// Issue 15's acceptance of one case: the exact effects (a confusable one counts when the
    /// step says it is ambiguous with the true one among its rivals), reference AP after
    /// within 1.3x of the declared true structure and never above the AP before, nothing
    /// unexplained.
    pub fn right(&self) -> bool {
        let mut want: Vec<String> = self.truth.iter().map(|s| s.to_string()).collect();
        want.sort();
        let extra = self.found.iter().filter(|f| !want.contains(f)).count();
        let missing: Vec<&String> = want.iter().filter(|w| !self.found.contains(w)).collect();
        // Each missing true effect must stand as a rival of one extra effect found instead.
        let replaced = missing.iter().all(|m| self.as_rival.contains(m));
        replaced
            && extra <= missing.len()
            && self.ap_after <= 1.3 * self.ap_declared.max(1e-9)
            && self.ap_after <= self.ap_before + 1e-9
            && !self.unexplained
    }

    /// The CMM noise the diagnosis reports against the world's 0.02 mm: within 30 %.
    pub fn noise_right(&self) -> bool {
        self.cmm_mm.is_some_and(|c| (c / 0.02 - 1.0).abs() <= 0.3)
    }
}

pub fn run_case(truth: &[&'static str], design: Design, seed: u64) -> CaseOutcome {
    let lib = library_effects();
    let effects: Vec<TrueEffect> = truth
        .iter()
        .map(|n| {
            lib.iter()
                .find(|(m, _)| m == n)
                .expect("a library effect")
                .1
                .clone()
        })
        .collect();
    let world = World::new(effects);
    let data = campaign(&world, design, seed);
    let r = run_diagnosis(&data);
    let as_rival: Vec<String> = r
        .steps
        .iter()
        .filter(|s| s.ambiguous)
        .flat_map(|s| s.rivals.iter().map(|v| v.effect.clone()))
        .filter(|e| truth.contains(&e.as_str()))
        .collect();
    CaseOutcome {
        design,
        truth: truth.to_vec(),
        seed,
        found: r.effects.clone(),
        as_rival,
        ap_before: r.before.reference.ap_mean_mm,
        ap_after: r.after.reference.ap_mean_mm,
        ap_declared: declared_fit_ap(&data, truth),
        cmm_mm: r.cmm_noise_mm,
        unexplained: r.unexplained,
    }
}

/// The matrix' cases: no effect, every effect alone, every pair, in both designs, where the
/// design can show them; `seeds` seeds each.
pub fn matrix_cases(seeds: u64, pairs: bool) -> Vec<(Vec<&'static str>, Design, u64)> {
    let names: Vec<&'static str> = library_effects().iter().map(|(n, _)| *n).collect();
    let mut sets: Vec<Vec<&'static str>> = vec![vec![]];
    sets.extend(names.iter().map(|n| vec![*n]));
    if pairs {
        for i in 0..names.len() {
            for j in i + 1..names.len() {
                sets.push(vec![names[i], names[j]]);
            }
        }
    }
    let mut cases = Vec::new();
    for design in [Design::IsoCycles, Design::Shuffled] {
        for (k, set) in sets.iter().enumerate() {
            if !set.iter().all(|e| observable(e, design)) {
                continue;
            }
            for s in 0..seeds {
                cases.push((set.clone(), design, 1000 + 17 * k as u64 + s));
            }
        }
    }
    cases
}

/// Runs cases on two threads (the suite's machine has two cores).
pub fn run_cases(cases: &[(Vec<&'static str>, Design, u64)]) -> Vec<CaseOutcome> {
    let half = cases.len().div_ceil(2);
    std::thread::scope(|scope| {
        let handles: Vec<_> = cases
            .chunks(half.max(1))
            .map(|chunk| {
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|(t, d, s)| run_case(t, *d, *s))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a case panicked"))
            .collect()
    })
}

fn print_failures(outcomes: &[CaseOutcome]) {
    for o in outcomes.iter().filter(|o| !o.right() || !o.noise_right()) {
        eprintln!(
            "{:?} {:?} seed {}: found {:?} (rivals {:?}), AP {:.4} -> {:.4} (declared {:.4}), CMM {:?}, unexplained {}",
            o.design, o.truth, o.seed, o.found, o.as_rival, o.ap_before, o.ap_after, o.ap_declared, o.cmm_mm, o.unexplained
        );
    }
}

/// Issue 15's matrix, singles: no effect, every library effect alone, 5 seeds, both designs.
/// Bounds from the issue: >= 95 % right, the noise within 30 % in every case.
#[test]
fn matrix_of_single_effects_on_an_independent_simulator() {
    let outcomes = run_cases(&matrix_cases(5, false));
    print_failures(&outcomes);
    let right = outcomes.iter().filter(|o| o.right()).count();
    let n = outcomes.len();
    assert!(
        right as f64 >= 0.95 * n as f64,
        "{right} of {n} cases right"
    );
    let noise = outcomes.iter().filter(|o| o.noise_right()).count();
    assert_eq!(noise, n, "noise floor off in {} of {n} cases", n - noise);
}

#[test]
#[ignore = "the study of docs/diagnosis-matrix.md: cargo test --release -p kinematics --test kinematics matrix_study -- --ignored --nocapture"]
fn matrix_study() {
    let seeds = std::env::var("SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    // MATRIX_ONLY=scale,transmission: only the cases with an effect whose name contains one
    // of these (a quick look at one group).
    let only: Vec<String> = std::env::var("MATRIX_ONLY")
        .map(|s| s.split(',').map(str::to_string).collect())
        .unwrap_or_default();
    let cases: Vec<_> = matrix_cases(seeds, true)
        .into_iter()
        .filter(|(t, _, _)| {
            only.is_empty()
                || t.iter()
                    .any(|e| only.iter().any(|o| e.contains(o.as_str())))
        })
        .collect();
    let outcomes = run_cases(&cases);
    print_failures(&outcomes);
    for design in [Design::IsoCycles, Design::Shuffled] {
        let of: Vec<&CaseOutcome> = outcomes.iter().filter(|o| o.design == design).collect();
        for size in 0..=2 {
            let c: Vec<&&CaseOutcome> = of.iter().filter(|o| o.truth.len() == size).collect();
            if c.is_empty() {
                continue;
            }
            let right = c.iter().filter(|o| o.right()).count();
            let noise = c.iter().filter(|o| o.noise_right()).count();
            let ratio = |o: &&&CaseOutcome| o.ap_after / o.ap_declared;
            let worst = c.iter().map(ratio).fold(0.0, f64::max);
            let worst_right = c
                .iter()
                .filter(|o| o.right())
                .map(ratio)
                .fold(0.0, f64::max);
            let over = c.iter().filter(|o| ratio(o) > 1.3).count();
            let worse = c.iter().filter(|o| o.ap_after > o.ap_before).count();
            println!(
                "| {design:?} | {size} | {} | {right} ({:.1} %) | {noise} | {worst:.2} | {worst_right:.2} | {over} | {worse} |",
                c.len(),
                100.0 * right as f64 / c.len() as f64
            );
            for o in c.iter().filter(|o| ratio(o) > 1.3) {
                eprintln!(
                    "AP over 1.3x: {:?} {:?} seed {}: found {:?}, right {}, AP {:.4} -> {:.4} (declared {:.4})",
                    o.design, o.truth, o.seed, o.found, o.right(), o.ap_before, o.ap_after, o.ap_declared
                );
            }
        }
    }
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
    let lib = library_effects();
    let truth: Vec<TrueEffect> = ["gravity", "scale_phi1"]
        .iter()
        .map(|n| lib.iter().find(|(m, _)| m == n).unwrap().1.clone())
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

/// One case of the matrix, in detail: `CASE=transmission_phi1,drift DESIGN=iso SEED=1918
/// cargo test --release -p kinematics --test kinematics one_matrix_case -- --ignored
/// --nocapture`. Prints what was kept, each step's orders and held-out error, and the AP of
/// the declared structure beside the diagnosis' (docs/diagnosis-matrix.md, fifth session).
#[test]
#[ignore = "a look at one case of the matrix study (CASE, DESIGN=iso|shuffled, SEED)"]
fn one_matrix_case() {
    let names = std::env::var("CASE").unwrap_or_else(|_| "transmission_phi1,drift".into());
    let lib = library_effects();
    let truth: Vec<&'static str> = names
        .split(',')
        .map(|n| {
            lib.iter()
                .find(|(m, _)| *m == n)
                .expect("a library effect")
                .0
        })
        .collect();
    let design = match std::env::var("DESIGN").as_deref() {
        Ok("shuffled") => Design::Shuffled,
        _ => Design::IsoCycles,
    };
    let seed = std::env::var("SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1918);
    let effects: Vec<TrueEffect> = truth
        .iter()
        .map(|n| lib.iter().find(|(m, _)| m == n).unwrap().1.clone())
        .collect();
    let world = World::new(effects);
    let data = campaign(&world, design, seed);
    let r = run_diagnosis(&data);
    println!("truth {truth:?} {design:?} seed {seed}");
    println!("kept {:?} specs {:?}", r.effects, r.effect_specs);
    for s in &r.steps {
        println!(
            "step {} orders {:?} params {} held-out {:.4} ident {:.4} ambiguous {} rivals {:?}",
            s.effect,
            s.orders,
            s.params,
            s.heldout_rms_mm,
            s.ident_rms_mm,
            s.ambiguous,
            s.rivals.iter().map(|v| v.label()).collect::<Vec<_>>()
        );
    }
    println!(
        "AP before {:.4} after {:.4} declared {:.4}; unexplained {}",
        r.before.reference.ap_mean_mm,
        r.after.reference.ap_mean_mm,
        declared_fit_ap(&data, &truth),
        r.unexplained
    );
    println!(
        "noise {:?} ({:?}), residual p {:?}, poses flagged {:?}",
        r.cmm_noise_mm,
        r.noise_floor_source,
        r.residual_p_value,
        r.unexplained_poses
            .iter()
            .map(|p| format!("{} {:.4} mm p {:.1e}", p.pose, p.residual_mm, p.p_value))
            .collect::<Vec<_>>()
    );
    for p in &r.after.reference.points {
        println!("  {} AP {:.4}", p.pose, p.ap_mm);
    }
    // What the candidates not added showed at their best step (lowest BIC).
    for c in r.candidates.iter().filter(|c| c.applicable && !c.added) {
        if let Some(e) = &c.evidence {
            println!(
                "  not added {}: dBIC {:.1} p {:.1e} gain {:.3} breadth {:.3} sign p {:.1e} ({}/{})",
                c.effect,
                e.delta_bic,
                e.p_value,
                e.heldout_gain,
                e.breadth,
                e.sign_p_value,
                e.improved_poses,
                e.active_poses
            );
        }
    }
    // The diagnosis' own specs, fitted afresh with every sample: tells a different structure
    // (orders) from a different fit of the same structure.
    let joints: Vec<String> = ["phi0", "phi1", "phi4"].map(String::from).to_vec();
    let effs: Vec<Effect> = r
        .effect_specs
        .iter()
        .map(|spec| Effect::from_spec(spec, &joints).unwrap())
        .collect();
    let m = Augmented::new("hybrid", effs).unwrap();
    println!(
        "the kept specs fitted afresh: AP {:.4}",
        declared_ap(&m, &data.identification, &data.reference)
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
