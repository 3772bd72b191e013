//! The effect matrix of docs/diagnosis-matrix.md: every library effect alone and every pair,
//! in the ISO 9283 cycle order and shuffled, made by the independent simulator of `world.rs`
//! and diagnosed blind; the suite's test of the single effects, the full study, the study at
//! other sizes and orders, and a look at one case.

use super::diagnose::declared_ap;
use super::unseen::{
    campaign, declared_world_fit_ap, declared_world_model, hybrid_with, identification_bic,
    library_effect, library_effects, run_diagnosis,
};
use super::world::{Design, TrueEffect, World};

/// A study's knob from the environment (`SEEDS=10`), or its default.
fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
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
    /// BIC of the true structure declared minus that of the structure found, both fitted
    /// afresh on the identification poses: above -10 (the selection's bar), those data do
    /// not prefer the truth to what was found.
    pub truth_bic_minus_found: f64,
    /// The reference poses' consistency test with the model found, and the AP it expects.
    pub reference_p: Option<f64>,
    pub expected_ap: Option<f64>,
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

    /// Whether the identification poses prefer the true structure to the one found by more
    /// than the selection's BIC bar of 10: a wrong case where they do not is one the data
    /// of the selection cannot tell from what was found (a limit of the campaign, not of
    /// the search; the reference poses, which tell them apart, are not the selection's).
    pub fn truth_preferred(&self) -> bool {
        self.truth_bic_minus_found < -10.0
    }

    /// The CMM noise the diagnosis reports against the world's 0.02 mm: within 30 %.
    pub fn noise_right(&self) -> bool {
        self.cmm_mm.is_some_and(|c| (c / 0.02 - 1.0).abs() <= 0.3)
    }
}

pub fn run_case(truth: &[&'static str], design: Design, seed: u64) -> CaseOutcome {
    let effects: Vec<TrueEffect> = truth.iter().map(|n| library_effect(n)).collect();
    run_world_case(truth, effects, design, seed)
}

/// One case with world effects of any size and order; `truth[i]` names the library effect
/// `effects[i]` should be found as.
pub fn run_world_case(
    truth: &[&'static str],
    effects: Vec<TrueEffect>,
    design: Design,
    seed: u64,
) -> CaseOutcome {
    let world = World::new(effects.clone());
    let data = campaign(&world, design, seed);
    let r = run_diagnosis(&data);
    let truth_bic_minus_found = identification_bic(&declared_world_model(truth, &effects), &data)
        - identification_bic(&hybrid_with(&r.effect_specs), &data);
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
        ap_declared: declared_world_fit_ap(&data, truth, &effects),
        cmm_mm: r.cmm_noise_mm,
        unexplained: r.unexplained,
        truth_bic_minus_found,
        reference_p: r.reference_p_value,
        expected_ap: r.expected_ap_mm,
    }
}

/// How the reference poses' consistency test splits the cases: right ones it would flag,
/// and wrong ones with the AP over 1.3x the declared fit's that it flags, at three levels.
pub fn print_reference_test(outcomes: &[&CaseOutcome]) {
    for level in [1e-2, 1e-3, 1e-5] {
        let flagged = |o: &&&&CaseOutcome| o.reference_p.is_some_and(|p| p < level);
        let right: Vec<&&CaseOutcome> = outcomes.iter().filter(|o| o.right()).collect();
        let over: Vec<&&CaseOutcome> = outcomes
            .iter()
            .filter(|o| o.ap_after > 1.3 * o.ap_declared)
            .collect();
        println!(
            "reference test p < {level:e}: right cases flagged {} of {}, AP over 1.3x flagged {} of {}",
            right.iter().filter(flagged).count(),
            right.len(),
            over.iter().filter(flagged).count(),
            over.len()
        );
    }
    for o in outcomes {
        eprintln!(
            "REF {:?} {:?} seed {} right {} AP {:.4} declared {:.4} expected {:?} p {:?}",
            o.design,
            o.truth,
            o.seed,
            o.right(),
            o.ap_after,
            o.ap_declared,
            o.expected_ap,
            o.reference_p
        );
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
    on_two_threads(cases, |(t, d, s)| run_case(t, *d, *s))
}

/// `f` of each item, in order, the items split between two threads.
fn on_two_threads<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let half = items.len().div_ceil(2);
    let f = &f;
    std::thread::scope(|scope| {
        let handles: Vec<_> = items
            .chunks(half.max(1))
            .map(|chunk| scope.spawn(move || chunk.iter().map(f).collect::<Vec<_>>()))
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
            "{:?} {:?} seed {}: found {:?} (rivals {:?}), AP {:.4} -> {:.4} (declared {:.4}), CMM {:?}, unexplained {}, BIC truth - found {:.1}",
            o.design, o.truth, o.seed, o.found, o.as_rival, o.ap_before, o.ap_after, o.ap_declared, o.cmm_mm, o.unexplained, o.truth_bic_minus_found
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
    let seeds = env_or("SEEDS", 5);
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
    print_reference_test(&outcomes.iter().collect::<Vec<_>>());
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
            let unpreferred = c
                .iter()
                .filter(|o| !o.right() && !o.truth_preferred())
                .count();
            println!(
                "| {design:?} | {size} | {} | {right} ({:.1} %) | {noise} | {worst:.2} | {worst_right:.2} | {over} | {worse} | {unpreferred} |",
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

/// A library effect at another size and, for a transmission error, another harmonic order:
/// `factor` scales every coefficient, `sign` flips those that may take either sign (a
/// backlash, a compliance and a payload's bending stay positive).
pub fn resized(effect: &TrueEffect, factor: f64, sign: f64, order: u32) -> TrueEffect {
    let f = factor;
    let fs = factor * sign;
    match *effect {
        TrueEffect::Backlash { joint, b_deg } => TrueEffect::Backlash {
            joint,
            b_deg: b_deg * f,
        },
        TrueEffect::Transmission {
            joint,
            a_deg,
            b_deg,
            ..
        } => TrueEffect::Transmission {
            joint,
            order,
            a_deg: a_deg * fs,
            b_deg: b_deg * fs,
        },
        TrueEffect::Scale { joint, s } => TrueEffect::Scale { joint, s: s * fs },
        TrueEffect::Drift { v_mm_per_h } => TrueEffect::Drift {
            v_mm_per_h: v_mm_per_h.map(|v| v * fs),
        },
        TrueEffect::Thermal { alpha_ppm_per_k } => TrueEffect::Thermal {
            alpha_ppm_per_k: alpha_ppm_per_k * fs,
        },
        TrueEffect::Gravity {
            c1_deg_per_nm,
            c4_deg_per_nm,
            tilt_deg_per_nm,
        } => TrueEffect::Gravity {
            c1_deg_per_nm: c1_deg_per_nm * f,
            c4_deg_per_nm: c4_deg_per_nm * f,
            tilt_deg_per_nm: tilt_deg_per_nm * f,
        },
        TrueEffect::Payload {
            c1_deg_per_nm,
            c4_deg_per_nm,
        } => TrueEffect::Payload {
            c1_deg_per_nm: c1_deg_per_nm * f,
            c4_deg_per_nm: c4_deg_per_nm * f,
        },
    }
}

/// The matrix at sizes and orders it was not run at: every library effect alone and
/// `VARIED_PAIRS` random pairs per design (default 30), each effect scaled by a factor drawn
/// log-uniformly in 0.4..3 with a random sign, each transmission error of a random order 1 to
/// 4 (the matrix has orders 2 and 3 only). The same acceptance as the matrix. Not in the
/// suite: a study of how far the diagnosis carries beyond the sizes it was tried at.
#[test]
#[ignore = "cargo test --release -p kinematics --test kinematics varied_matrix_study -- --ignored --nocapture"]
fn varied_matrix_study() {
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    let seeds: u64 = env_or("SEEDS", 3);
    let pairs: usize = env_or("VARIED_PAIRS", 30);
    let lib = library_effects();
    let mut rng = StdRng::seed_from_u64(7000);
    let draw = |e: &TrueEffect, rng: &mut StdRng| {
        let factor = (rng.random_range(0.4f64.ln()..3f64.ln())).exp();
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        resized(e, factor, sign, rng.random_range(1..=4))
    };
    let mut cases: Vec<(Vec<&'static str>, Vec<TrueEffect>, Design, u64)> = Vec::new();
    for design in [Design::IsoCycles, Design::Shuffled] {
        for (k, (name, e)) in lib.iter().enumerate() {
            if !observable(name, design) {
                continue;
            }
            for s in 0..seeds {
                let eff = draw(e, &mut rng);
                cases.push((vec![*name], vec![eff], design, 7000 + 31 * k as u64 + s));
            }
        }
        let mut n = 0;
        while n < pairs {
            let i = rng.random_range(0..lib.len());
            let j = rng.random_range(0..lib.len());
            if i == j || !observable(lib[i].0, design) || !observable(lib[j].0, design) {
                continue;
            }
            let effs = vec![draw(&lib[i].1, &mut rng), draw(&lib[j].1, &mut rng)];
            cases.push((vec![lib[i].0, lib[j].0], effs, design, 8000 + n as u64));
            n += 1;
        }
    }
    let outcomes: Vec<(CaseOutcome, Vec<TrueEffect>)> = on_two_threads(&cases, |(t, e, d, s)| {
        (run_world_case(t, e.clone(), *d, *s), e.clone())
    });
    print_reference_test(&outcomes.iter().map(|(o, _)| o).collect::<Vec<_>>());
    for (o, e) in outcomes
        .iter()
        .filter(|(o, _)| !o.right() || !o.noise_right())
    {
        eprintln!(
            "{:?} {:?} seed {}: found {:?} (rivals {:?}), AP {:.4} -> {:.4} (declared {:.4}), CMM {:?}, unexplained {}, BIC truth - found {:.1}\n    world {:?}",
            o.design, o.truth, o.seed, o.found, o.as_rival, o.ap_before, o.ap_after, o.ap_declared, o.cmm_mm, o.unexplained, o.truth_bic_minus_found, e
        );
    }
    for design in [Design::IsoCycles, Design::Shuffled] {
        for size in 1..=2 {
            let c: Vec<&CaseOutcome> = outcomes
                .iter()
                .map(|(o, _)| o)
                .filter(|o| o.design == design && o.truth.len() == size)
                .collect();
            let right = c.iter().filter(|o| o.right()).count();
            let noise = c.iter().filter(|o| o.noise_right()).count();
            let over = c
                .iter()
                .filter(|o| o.ap_after > 1.3 * o.ap_declared)
                .count();
            let unpreferred = c
                .iter()
                .filter(|o| !o.right() && !o.truth_preferred())
                .count();
            println!(
                "| {design:?} | {size} | {} | {right} ({:.1} %) | {noise} | {over} | {unpreferred} |",
                c.len(),
                100.0 * right as f64 / c.len().max(1) as f64
            );
        }
    }
}

/// One case of the matrix, in detail: `CASE=transmission_phi1,drift DESIGN=iso SEED=1918
/// cargo test --release -p kinematics --test kinematics one_matrix_case -- --ignored
/// --nocapture`. Prints what was kept, each step's orders and held-out error, and the AP of
/// the declared structure beside the diagnosis' (docs/diagnosis-matrix.md, fifth session).
#[test]
#[ignore = "a look at one case of the matrix study (CASE, DESIGN=iso|shuffled, SEED, CSV)"]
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
    let seed = env_or("SEED", 1918);
    // RESIZE=factor:sign:order,... gives each effect another size and order ([`resized`]),
    // as the varied study prints them.
    let resize: Vec<(f64, f64, u32)> = std::env::var("RESIZE")
        .map(|s| {
            s.split(',')
                .map(|t| {
                    let v: Vec<&str> = t.split(':').collect();
                    let num = |i: usize| v.get(i).and_then(|x| x.parse::<f64>().ok());
                    (
                        num(0).unwrap_or(1.0),
                        num(1).unwrap_or(1.0),
                        num(2).unwrap_or(0.0) as u32,
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let effects: Vec<TrueEffect> = truth
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let e = library_effect(n);
            match (resize.get(i), &e) {
                (Some(&(f, sign, order)), TrueEffect::Transmission { order: own, .. }) => {
                    resized(&e, f, sign, if order == 0 { *own } else { order })
                }
                (Some(&(f, sign, _)), _) => resized(&e, f, sign, 0),
                (None, _) => e,
            }
        })
        .collect();
    let world = World::new(effects.clone());
    // CSV=path writes the campaign as a lab's file, to upload to the dashboard or diagnose
    // with `paracal diagnose`.
    if let Ok(path) = std::env::var("CSV") {
        let poses = kinematics::paragrip::Workspace::default().random_deg(60, seed);
        let csv = world.campaign_csv(
            &poses,
            &kinematics::paragrip::reference_poses_deg(),
            design,
            seed,
        );
        std::fs::write(&path, csv).expect("CSV: the campaign file is written");
    }
    let data = campaign(&world, design, seed);
    let r = run_diagnosis(&data);
    println!("truth {truth:?} {design:?} seed {seed} world {effects:?}");
    println!("kept {:?} specs {:?}", r.effects, r.effect_specs);
    for s in &r.steps {
        println!(
            "step {} orders {:?} params {} held-out {:.4} ident {:.4} dBIC {:.1} gain {:.3} breadth {:.3} sign p {:.1e} together with {:?} closes {} ambiguous {} rivals {:?}",
            s.effect,
            s.orders,
            s.params,
            s.heldout_rms_mm,
            s.ident_rms_mm,
            s.evidence.delta_bic,
            s.evidence.heldout_gain,
            s.evidence.breadth,
            s.evidence.sign_p_value,
            s.together_with,
            s.closes,
            s.ambiguous,
            s.rivals.iter().map(|v| v.label()).collect::<Vec<_>>()
        );
    }
    for x in &r.exchanges {
        println!("exchange: {}", x.label());
    }
    println!(
        "AP before {:.4} after {:.4} declared {:.4}; unexplained {}",
        r.before.reference.ap_mean_mm,
        r.after.reference.ap_mean_mm,
        declared_world_fit_ap(&data, &truth, &effects),
        r.unexplained
    );
    println!(
        "noise {:?} ({:?}: {}), residual p {:?}, cycles' creep p {:?}, poses flagged {:?}",
        r.cmm_noise_mm,
        r.noise_floor_source,
        r.noise_source,
        r.residual_p_value,
        r.cycle_trend_p_value,
        r.unexplained_poses
            .iter()
            .map(|p| format!("{} {:.4} mm p {:.1e}", p.pose, p.residual_mm, p.p_value))
            .collect::<Vec<_>>()
    );
    for w in &r.warnings {
        println!("  warning: {w}");
    }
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
    let m = hybrid_with(&r.effect_specs);
    println!(
        "the kept specs fitted afresh: AP {:.4}",
        declared_ap(&m, &data.identification, &data.reference)
    );
}

/// The cycles' creep test and the noise estimate on campaigns with nothing that creeps:
/// the creep test's p values over many noise-only worlds, both designs (a look at its
/// calibration), and the CMM noise estimate against the world's 0.02 mm, pooled with the
/// lack of fit and from the cycles alone (the value the report's `noise_source` gives
/// beside the pooled one).
#[test]
#[ignore = "cargo test --release -p kinematics --test kinematics creep_calibration -- --ignored --nocapture"]
fn creep_calibration() {
    let n: u64 = env_or("SEEDS", 60);
    // CASE=backlash_phi0,...: the same with library effects that do not creep.
    let effects: Vec<TrueEffect> = std::env::var("CASE")
        .map(|c| c.split(',').map(library_effect).collect())
        .unwrap_or_default();
    let stats = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)).sqrt();
        let within = v.iter().filter(|x| (*x / 0.02 - 1.0).abs() <= 0.3).count();
        let (lo, hi) = v
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
        format!(
            "{m:.4} +- {sd:.4} mm, {lo:.4}..{hi:.4}, within 30 %: {within} of {}",
            v.len()
        )
    };
    for design in [Design::IsoCycles, Design::Shuffled] {
        let (mut ps, mut reported, mut cycles) = (Vec::new(), Vec::new(), Vec::new());
        for s in 0..n {
            let data = campaign(&World::new(effects.clone()), design, 9000 + s);
            let r = run_diagnosis(&data);
            ps.extend(r.cycle_trend_p_value);
            let Some(est) = r.cmm_noise_mm else { continue };
            reported.push(est);
            // "..., 0.0110 mm from the cycles, ...": the pure error before the pooling.
            let alone = r
                .noise_source
                .split(" mm from the cycles")
                .next()
                .filter(|head| head.len() < r.noise_source.len())
                .and_then(|head| head.rsplit(' ').next())
                .and_then(|v| v.parse::<f64>().ok());
            cycles.push(alone.unwrap_or(est));
        }
        ps.sort_by(f64::total_cmp);
        let below = |x: f64| ps.iter().filter(|p| **p < x).count();
        println!(
            "{design:?}: {} campaigns tested, p < 0.1: {}, < 0.01: {}, < 0.001: {}, smallest {:?}",
            ps.len(),
            below(0.1),
            below(0.01),
            below(0.001),
            ps.first()
        );
        println!("  CMM noise reported: {}", stats(&reported));
        println!("  from the cycles alone: {}", stats(&cycles));
    }
}

/// The single effects and noise alone in campaigns of another size and instrument:
/// `POSES` identification poses (default 30) and `CMM_MM` noise per axis (default 0.05),
/// both designs, 3 seeds. Prints how many are right and the noise estimates against the
/// world's.
#[test]
#[ignore = "cargo test --release -p kinematics --test kinematics other_campaigns_study -- --ignored --nocapture"]
fn other_campaigns_study() {
    use super::unseen::campaign_sized;
    let poses: usize = env_or("POSES", 30);
    let cmm: f64 = env_or("CMM_MM", 0.05);
    let lib = library_effects();
    let mut sets: Vec<(Vec<&'static str>, Vec<TrueEffect>)> = vec![(vec![], vec![])];
    sets.extend(lib.iter().map(|(n, e)| (vec![*n], vec![e.clone()])));
    for design in [Design::IsoCycles, Design::Shuffled] {
        let (mut n, mut right, mut noise_ok) = (0, 0, 0);
        for (k, (names, effects)) in sets.iter().enumerate() {
            if !names.iter().all(|e| observable(e, design)) {
                continue;
            }
            for s in 0..3u64 {
                let seed = 6000 + 13 * k as u64 + s;
                let mut world = World::new(effects.clone());
                world.cmm_mm = cmm;
                let data = campaign_sized(&world, design, seed, poses);
                let r = run_diagnosis(&data);
                let mut found = r.effects.clone();
                found.sort();
                let ok = found == names.iter().map(|s| s.to_string()).collect::<Vec<_>>()
                    && !r.unexplained;
                let est = r.cmm_noise_mm.unwrap_or(f64::NAN);
                let nz = (est / cmm - 1.0).abs() <= 0.3;
                n += 1;
                right += ok as usize;
                noise_ok += nz as usize;
                if !ok || !nz {
                    eprintln!(
                        "{design:?} {names:?} seed {seed}: found {:?}, unexplained {}, CMM {est:.4} mm, AP {:.4} -> {:.4}",
                        r.effects, r.unexplained, r.before.reference.ap_mean_mm, r.after.reference.ap_mean_mm
                    );
                }
            }
        }
        println!("{design:?}, {poses} poses, CMM {cmm} mm: {right} of {n} right, noise within 30 % in {noise_ok}");
    }
}
