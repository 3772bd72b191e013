//! The rivals of the effects kept (issue 15): candidates that predict the held-out poses
//! as well as the one kept, within the cross-validation's scatter (a paired test over poses,
//! two standard errors), so that the report says the data cannot tell them apart. Three
//! checks after the forward selection: a gain error beside a transmission error of the
//! same joint (and adopted when it passes the forward steps' bar), the swap check (each
//! effect kept replaced in turn), and the candidates that help beside the final model.

use super::*;

/// The steps after a transmission error of `joint` is replaced by the gain error beside
/// the harmonic `orders`: the transmission's first step takes the orders (steps that only
/// added orders to it are gone with them), and the gain error is one more step, with its
/// evidence against the model before it.
#[allow(clippy::too_many_arguments)]
pub(super) fn adopt_gain_error(
    steps: &mut Vec<Step>,
    before: &CandidateFit,
    chosen: &mut CandidateFit,
    joint: usize,
    orders: Vec<u32>,
    joints: &[String],
    data: &Data,
    m: usize,
) {
    let tname = Effect::Transmission {
        joint,
        orders: vec![],
    }
    .name(joints);
    retake_orders(steps, &tname, &orders);
    if let Some(step) = step_against(
        before,
        chosen,
        Effect::Scale { joint }.name(joints),
        None,
        data,
        m,
    ) {
        steps.push(step);
    }
}

/// The step that takes the model from `before` to `chosen` outside the forward selection
/// (a gain error adopted, an effect exchanged), with its evidence against `before`: the BIC
/// difference, the F test of the extra sum of squares (one degree of freedom when the
/// parameter count did not grow), the held-out gain, breadth and sign test over every
/// pose. `None` when either was not cross-validated.
pub(super) fn step_against(
    before: &CandidateFit,
    chosen: &CandidateFit,
    effect: String,
    orders: Option<Vec<u32>>,
    data: &Data,
    m: usize,
) -> Option<Step> {
    let (Some(cv), Some(cur_cv)) = (chosen.cv_pose_sq.as_ref(), before.cv_pose_sq.as_ref()) else {
        return None;
    };
    let n = data.poses.len();
    let cur_sum: f64 = cur_cv.iter().sum();
    let sum: f64 = cv.iter().sum();
    let dk = chosen.k.saturating_sub(before.k).max(1);
    let dof = m.saturating_sub(chosen.k).max(1);
    let fstat =
        ((before.rss - chosen.rss).max(0.0) / dk as f64) / (chosen.rss / dof as f64).max(1e-300);
    let improved = (0..n).filter(|&k| cv[k] < cur_cv[k]).count();
    Some(Step {
        effect,
        orders,
        params: chosen.k.saturating_sub(before.k),
        heldout_rms_mm: cv_rms_mm(sum, data.samples.len()),
        ident_rms_mm: (chosen.rss / data.samples.len() as f64).sqrt() * 1e3,
        evidence: StepEvidence {
            delta_bic: bic(chosen.rss, m, chosen.k) - bic(before.rss, m, before.k),
            p_value: f_sf(fstat, dk as f64, dof as f64),
            sign_p_value: sign_test_p(improved, n),
            improved_poses: improved,
            active_poses: n,
            heldout_gain: 1.0 - (sum / cur_sum).sqrt(),
            breadth: breadth(cur_cv, cv),
        },
        alternatives: vec![],
        ambiguous: false,
        rivals: vec![],
        validation_rms_mm: None,
        together_with: None,
        closes: false,
        replaces: None,
        reordered: None,
    })
}

/// A trial model fitted; cross-validated too when its BIC is below `cv_below` (a fit
/// clearly worse than the model kept cannot predict better, and its folds are not paid
/// for).
pub(super) fn fit_then_cv(
    model: Augmented,
    warm: (&[crate::params::ParamSpec], &[f64]),
    base_free: &[(String, bool)],
    data: &Data,
    cv_below: f64,
) -> Option<CandidateFit> {
    let m = 3 * data.samples.len();
    let mut cf = fit(model, warm, base_free, data.samples)?;
    if bic(cf.rss, m, cf.k) < cv_below {
        if let Some((per_pose, resid)) = cross_validate(&cf, base_free, data) {
            cf.cv_pose_sq = Some(per_pose);
            cf.cv_resid = Some(resid);
        }
    }
    Some(cf)
}

/// The trial to adopt: the lowest BIC among those with a BIC below `bic_below` and a lower
/// held-out error than the model kept (`cur_cv`, per pose).
pub(super) fn best_passing(
    fits: &[Option<CandidateFit>],
    m: usize,
    bic_below: f64,
    cur_cv: &[f64],
) -> Option<usize> {
    let cur_sum: f64 = cur_cv.iter().sum();
    fits_below(fits, m, bic_below, &|cv| cv.iter().sum::<f64>() < cur_sum)
        .min_by(|a, b| bic(a.1.rss, m, a.1.k).total_cmp(&bic(b.1.rss, m, b.1.k)))
        .map(|(i, _)| i)
}

/// The trials with a BIC below `bic_below` whose cross-validated squared errors per pose
/// pass `held_out`, with their indices.
pub(super) fn fits_below<'f>(
    fits: &'f [Option<CandidateFit>],
    m: usize,
    bic_below: f64,
    held_out: &'f dyn Fn(&[f64]) -> bool,
) -> impl Iterator<Item = (usize, &'f CandidateFit)> + 'f {
    fits.iter()
        .enumerate()
        .filter_map(|(i, f)| f.as_ref().map(|f| (i, f)))
        .filter(move |(_, f)| {
            bic(f.rss, m, f.k) < bic_below && f.cv_pose_sq.as_deref().is_some_and(held_out)
        })
}

/// Whether a validation campaign lets `fit` replace the model kept: `Some(errors there)`
/// when it is no worse there, `Some(None)` without a validation campaign, `None` when it is
/// worse (or cannot be evaluated there).
pub(super) fn validation_allows(
    opts: &DiagnoseOptions,
    current_validation: &Option<Vec<f64>>,
    fit: Option<&CandidateFit>,
) -> Option<Option<Vec<f64>>> {
    match (&opts.validation, current_validation.as_ref()) {
        (Some(v), Some(now)) => match fit.and_then(|f| validation_errors(f, v)) {
            Some(e) if rms_of(&e) <= rms_of(now) => Some(Some(e)),
            _ => None,
        },
        _ => Some(None),
    }
}

/// The steps of transmission error `tname` after its orders became `orders`: its first step
/// takes them, the steps that only added orders to it are gone with them.
pub(super) fn retake_orders(steps: &mut Vec<Step>, tname: &str, orders: &[u32]) {
    let mut first = true;
    steps.retain_mut(|st| {
        if st.effect != tname {
            return true;
        }
        if first {
            first = false;
            st.params = 2 * orders.len();
            st.orders = Some(orders.to_vec());
            // The orders now kept are no alternative to themselves.
            st.alternatives.retain(|a| a.orders != orders);
            true
        } else {
            false
        }
    });
}

/// A joint's transmission error against that joint's encoder gain error. Over a joint's
/// working range a harmonic of low order is nearly a straight line in q plus an offset,
/// which is what `scale_*` is, so a harmonic can take up a gain error together with the
/// real transmission error of another order: the forward selection, adding what helps most
/// at each step, then keeps `transmission_phi1` of order 2 where the arm has a gain error
/// and a third-order error, and neither the gain error nor order 3 passes on top of it
/// (docs/diagnosis-matrix.md: the largest group of failing pairs). After the selection,
/// each transmission of a joint without a gain error is tried again with the gain error
/// beside it and each single order 1 to 8 (and its own orders without order 1). The best
/// of these (lowest BIC) replaces the transmission error when it passes the forward
/// steps' bar: a BIC lower by more than `bic_threshold` and a lower held-out error (and no
/// worse on a validation campaign); it then appears as one more step
/// ([`adopt_gain_error`]). Otherwise, when one of them predicts the held-out poses as well
/// (within the cross-validation's scatter, [`within_cv_noise`]), the transmission's step
/// is `ambiguous` with the gain error among its rivals. Adopting on any lower BIC was tried
/// on the matrix and added a gain error to about 30 cases that have none.
#[allow(clippy::too_many_arguments)]
pub(super) fn transmission_gain_rivals(
    steps: &mut Vec<Step>,
    current: &mut CandidateFit,
    current_cv_resid: &mut Vec<Vector3<f64>>,
    current_validation: &mut Option<Vec<f64>>,
    applicable: &[Effect],
    declared: &dyn Model,
    base_free: &[(String, bool)],
    data: &Data,
    opts: &DiagnoseOptions,
    runner: &dyn Runner,
) {
    let joints = current.model.joint_names();
    let (trials, trial_orders) = gain_trials(current.model.effects(), applicable);
    let Some(cur_cv) = current.cv_pose_sq.as_ref() else {
        return;
    };
    if trials.is_empty() {
        return;
    }
    let m = 3 * data.samples.len();
    let cur_bic = bic(current.rss, m, current.k);
    let warm_specs = current.model.parameters().to_vec();
    let warm_vals = current.params.values.clone();
    let evaluate = |i: usize| -> Option<CandidateFit> {
        let model = Augmented::new_on(declared, trials[i].1.clone()).ok()?;
        // As in the swap check: a replacement whose fit is clearly worse (BIC 20 above)
        // cannot predict as well.
        fit_then_cv(
            model,
            (&warm_specs, &warm_vals),
            base_free,
            data,
            cur_bic + 20.0,
        )
    };
    let fits = run_fits(runner, trials.len(), &evaluate);
    // Adopted on a BIC lower by more than the forward steps' threshold and a held-out sum
    // of squares lower by `min_relative_gain` (5 %, about 2.5 % in RMS: laxer than a
    // forward step's gain, which is on the RMS), and, with a validation campaign, no worse
    // there. Any lower BIC was tried on the matrix: it added a gain error to 30 cases that
    // have none. Any lower held-out error let `scale_q2` in on the UR10 series A (with the
    // breadth bar at 0, tenth session) at a gain of 0.27 %; with the 5 % the 795 cases of
    // the matrix came out as before in every cell (docs/diagnosis-matrix.md, item 8).
    let cur_sum: f64 = cur_cv.iter().sum();
    // The gain error is one more effect: only within `max_effects` (this runs again after
    // every exchange, exchange.rs).
    let room = current.model.effects().len() < opts.max_effects;
    let adopt = best_passing(&fits, m, cur_bic + opts.bic_threshold, cur_cv).filter(|&i| {
        room && fits[i]
            .as_ref()
            .and_then(|f| f.cv_pose_sq.as_ref())
            .is_some_and(|cv| cv.iter().sum::<f64>() < (1.0 - opts.min_relative_gain) * cur_sum)
    });
    if let Some(i) = adopt {
        if let Some(there) = validation_allows(opts, current_validation, fits[i].as_ref()) {
            let joint = trials[i].0;
            let orders = trial_orders[i].clone();
            let mut chosen = fits.into_iter().nth(i).flatten().expect("adopted fit");
            adopt_gain_error(steps, current, &mut chosen, joint, orders, &joints, data, m);
            if let Some(cv_resid) = chosen.cv_resid.take() {
                *current_cv_resid = cv_resid;
            }
            if let Some(e) = there {
                *current_validation = Some(e);
            }
            *current = chosen;
            return;
        }
    }
    let joints_of: Vec<usize> = trials.iter().map(|(j, _)| *j).collect();
    mark_gain_rivals(
        steps,
        &fits,
        &joints_of,
        cur_cv,
        &joints,
        data.samples.len(),
    );
}

/// A trial model: the joint whose gain error it adds, and its effects.
type Trial = (usize, Vec<Effect>);

/// The trials of [`transmission_gain_rivals`]: for each transmission error kept whose joint
/// may also have a gain error, the kept effects with that gain error added and the
/// transmission's orders replaced by each single order 1..8 (and by its own orders without
/// the first, which the gain error's shape overlaps). With the joint of each and its orders.
pub(super) fn gain_trials(
    effects: &[Effect],
    applicable: &[Effect],
) -> (Vec<Trial>, Vec<Vec<u32>>) {
    let mut trials: Vec<Trial> = Vec::new();
    let mut trial_orders: Vec<Vec<u32>> = Vec::new();
    for e in effects {
        let Effect::Transmission { joint, orders } = e else {
            continue;
        };
        let scale = Effect::Scale { joint: *joint };
        if !applicable.contains(&scale) || effects.contains(&scale) {
            continue;
        }
        let mut order_sets: Vec<Vec<u32>> = (1..=8).map(|h| vec![h]).collect();
        let without_first: Vec<u32> = orders.iter().copied().filter(|h| *h != 1).collect();
        if !without_first.is_empty() && !order_sets.contains(&without_first) {
            order_sets.push(without_first);
        }
        for set in order_sets {
            trial_orders.push(set.clone());
            let cand = Effect::Transmission {
                joint: *joint,
                orders: set,
            };
            let mut t: Vec<Effect> = effects
                .iter()
                .map(|x| if x == e { cand.clone() } else { x.clone() })
                .collect();
            t.push(scale.clone());
            trials.push((*joint, t));
        }
    }
    (trials, trial_orders)
}

/// A gain-error trial not adopted but predicting within the cross-validation's scatter of
/// the model kept: its gain error is a rival beside the transmission step of its joint.
pub(super) fn mark_gain_rivals(
    steps: &mut [Step],
    fits: &[Option<CandidateFit>],
    joint_of: &[usize],
    cur_cv: &[f64],
    joints: &[String],
    n: usize,
) {
    for (i, cf) in fits.iter().enumerate() {
        let Some(cv) = cf
            .as_ref()
            .and_then(|f| f.cv_pose_sq.as_deref())
            .filter(|cv| within_cv_noise(cv, cur_cv))
        else {
            continue;
        };
        let joint = joint_of[i];
        let tname = Effect::Transmission {
            joint,
            orders: vec![],
        }
        .name(joints);
        let sname = Effect::Scale { joint }.name(joints);
        let heldout = cv_rms_mm(cv.iter().sum(), n);
        if let Some(step) = steps.iter_mut().find(|st| st.effect == tname) {
            match step.rivals.iter_mut().find(|r| r.effect == sname) {
                Some(r) => r.heldout_rms_mm = r.heldout_rms_mm.min(heldout),
                None => step.rivals.push(Rival {
                    effect: sname,
                    heldout_rms_mm: heldout,
                    passes: false,
                    alongside: true,
                }),
            }
            step.ambiguous = true;
            sort_rivals(&mut step.rivals);
        }
    }
}

/// The swap check after the forward selection: each effect kept is replaced in turn by each
/// other applicable candidate, with every other effect kept. A replacement that predicts the
/// held-out poses as well (within the cross-validation's scatter) is a rival the forward
/// order could hide: an effect added early may have absorbed a confusable one added by the
/// truth (gravity for an encoder gain error of phi1 when a transmission error of phi4 is
/// there too). Such rivals are reported on the step of the effect they could replace; the
/// model is not changed.
#[allow(clippy::too_many_arguments)]
pub(super) fn swap_rivals(
    steps: &mut [Step],
    current: &CandidateFit,
    applicable: &[Effect],
    declared: &dyn Model,
    base_free: &[(String, bool)],
    data: &Data,
    runner: &dyn Runner,
) {
    let Some(cur_cv) = current.cv_pose_sq.as_ref() else {
        return;
    };
    let effects = current.model.effects().to_vec();
    let joints = current.model.joint_names();
    let m = 3 * data.samples.len();
    let cur_bic = bic(current.rss, m, current.k);
    let names: Vec<String> = effects.iter().map(|e| e.name(&joints)).collect();
    let mut trials: Vec<(usize, String, Vec<Effect>)> = Vec::new();
    for (si, step) in steps.iter().enumerate() {
        let Some(pos) = names.iter().position(|n| *n == step.effect) else {
            continue;
        };
        let mut without = effects.clone();
        without.remove(pos);
        for c in applicable {
            let cname = c.name(&joints);
            if names.contains(&cname) || step.rivals.iter().any(|r| r.effect == cname) {
                continue;
            }
            if let Some(t) = extend(&without, c) {
                if !trials.iter().any(|(s, n, _)| *s == si && *n == cname) {
                    trials.push((si, cname, t));
                }
            }
        }
    }
    let warm_specs = current.model.parameters().to_vec();
    let warm_vals = current.params.values.clone();
    let evaluate = |i: usize| -> Option<CandidateFit> {
        let model = Augmented::new_on(declared, trials[i].2.clone()).ok()?;
        let mut cf = fit(model, (&warm_specs, &warm_vals), base_free, data.samples)?;
        // A replacement whose fit is clearly worse cannot predict as well: skip its
        // cross-validation (BIC 20 above the current model's).
        if bic(cf.rss, m, cf.k) - cur_bic < 20.0 {
            let (per_pose, _) = cross_validate(&cf, base_free, data)?;
            cf.cv_pose_sq = Some(per_pose);
        }
        Some(cf)
    };
    let fits = run_fits(runner, trials.len(), &evaluate);
    for (i, cf) in fits.iter().enumerate() {
        let Some(cv) = cf.as_ref().and_then(|f| f.cv_pose_sq.as_ref()) else {
            continue;
        };
        if within_cv_noise(cv, cur_cv) {
            let (si, name, _) = &trials[i];
            let step = &mut steps[*si];
            step.rivals.push(Rival {
                effect: name.clone(),
                heldout_rms_mm: cv_rms_mm(cv.iter().sum(), data.samples.len()),
                passes: false,
                alongside: false,
            });
            step.ambiguous = true;
        }
    }
    for step in steps.iter_mut() {
        sort_rivals(&mut step.rivals);
    }
}

/// After the last step: candidates that, added to the final model, predict the held-out
/// poses better but within the cross-validation's scatter (so they were not added), and act
/// on a joint an effect already kept moves. Over a joint's range a gain error and the
/// gravity term of the same joint have nearly the same shape: the data cannot tell whether
/// the gain error is there beside gravity, and the kept step says so.
pub(super) fn alongside_rivals(
    steps: &mut [Step],
    fits: &[Option<CandidateFit>],
    trials: &[Vec<Effect>],
    current: &[Effect],
    cur_pose: &[f64],
    joints: &[String],
    n: usize,
) {
    for (j, cf) in fits.iter().enumerate() {
        let Some(cv) = cf.as_ref().and_then(|f| f.cv_pose_sq.as_deref()) else {
            continue;
        };
        let cv_sum: f64 = cv.iter().sum();
        if cv_sum >= cur_pose.iter().sum::<f64>() || !within_cv_noise(cur_pose, cv) {
            continue;
        }
        let name = added_effect_name(current, &trials[j], joints);
        let Some(cand) = trials[j].iter().find(|e| e.name(joints) == name) else {
            continue;
        };
        let moved = cand.joints_moved(joints.len());
        if moved.is_empty() {
            continue;
        }
        name_beside(steps, current, joints, &name, &moved, cv_rms_mm(cv_sum, n));
    }
}

/// The effect kept in `step`.
fn kept_in<'e>(step: &Step, current: &'e [Effect], joints: &[String]) -> Option<&'e Effect> {
    current.iter().find(|e| e.name(joints) == step.effect)
}

/// Whether the effect kept in `step` moves one of the joints `moved`.
fn moves_a_joint_of(step: &Step, current: &[Effect], joints: &[String], moved: &[usize]) -> bool {
    kept_in(step, current, joints).is_some_and(|kept| {
        kept.joints_moved(joints.len())
            .iter()
            .any(|k| moved.contains(k))
    })
}

/// Names `name` (a candidate moving the joints `moved`) as a rival beside the step whose
/// kept effect is closest to it, and calls that step ambiguous. Closest: of the kept
/// effects that move one of those joints, the one that moves the fewest joints (a gain
/// error of phi1 is named beside a transmission error of phi1 rather than beside gravity,
/// which moves phi4 too), the later step on a tie. Once, not under every such step: its
/// held-out error is the final model's with it, which is no step's own. A candidate that
/// a kept effect contains (`joint_gravity` in `joint_gravity_masses`) adds nothing beside
/// it and is not named.
fn name_beside(
    steps: &mut [Step],
    current: &[Effect],
    joints: &[String],
    name: &str,
    moved: &[usize],
    heldout_rms_mm: f64,
) {
    let nj = joints.len();
    let candidate = crate::effects::Effect::from_spec(
        &crate::effects::EffectSpec {
            name: name.to_string(),
            orders: None,
            t0_c: None,
        },
        joints,
    );
    if candidate.is_ok_and(|c| current.iter().any(|e| e.contains(&c))) {
        return;
    }
    let closest = steps
        .iter()
        .enumerate()
        .filter(|(_, s)| s.effect != name && moves_a_joint_of(s, current, joints, moved))
        .filter(|(_, s)| !s.rivals.iter().any(|r| r.effect == name))
        .min_by_key(|(i, s)| {
            let width = kept_in(s, current, joints).map_or(nj, |e| e.joints_moved(nj).len());
            (width, std::cmp::Reverse(*i))
        })
        .map(|(i, _)| i);
    // Already named beside one of them (a rival of that step's own): nothing to add.
    let named = steps.iter().any(|s| {
        s.rivals.iter().any(|r| r.effect == name) && moves_a_joint_of(s, current, joints, moved)
    });
    if let (Some(i), false) = (closest, named) {
        steps[i].rivals.push(Rival {
            effect: name.to_string(),
            heldout_rms_mm,
            passes: false,
            alongside: true,
        });
        steps[i].ambiguous = true;
    }
}

/// When the selection stops because no candidate passes: candidates that passed every test
/// of an earlier step on their own but were not kept, that act on a joint an effect kept
/// moves, and that beside the final model predict the held-out poses no worse than it
/// within the cross-validation's scatter. An effect kept has taken up what they would
/// explain: over phi1's range the gravity term and a gain error of phi1 are nearly the same
/// shape, so a gain error can hide in gravity's parameters whole, and the data cannot say
/// whether it is there. One trial per candidate (its lowest residual, e.g. the best order of
/// a transmission error) is cross-validated through the runner when the BIC screen left it
/// without. Like every rival it changes nothing that is kept.
pub(super) fn taken_up_rivals(
    ctx: &Context,
    sel: &mut Selection,
    fits: &[Option<CandidateFit>],
    trials: &[Vec<Effect>],
    current: &[Effect],
) {
    let n = ctx.identification.len();
    let nj = ctx.joints.len();
    let Some(cur_pose) = sel.current.cv_pose_sq.clone() else {
        return;
    };
    // The best trial of each candidate name that passed before and is not kept.
    let mut best: Vec<(String, usize)> = Vec::new();
    for (j, cf) in fits.iter().enumerate() {
        let Some(cf) = cf else { continue };
        let name = added_effect_name(current, &trials[j], &ctx.joints);
        if !sel.passed.contains(&name) || sel.steps.iter().any(|s| s.effect == name) {
            continue;
        }
        match best.iter_mut().find(|(b, _)| *b == name) {
            Some(b) => {
                if fits[b.1].as_ref().is_some_and(|f| cf.rss < f.rss) {
                    b.1 = j;
                }
            }
            None => best.push((name, j)),
        }
    }
    // Only those beside an effect kept that moves one of their joints.
    let moved_by = |name: &str, j: usize| {
        trials[j]
            .iter()
            .find(|e| e.name(&ctx.joints) == name)
            .map(|e| e.joints_moved(nj))
            .unwrap_or_default()
    };
    best.retain(|(name, j)| {
        let moved = moved_by(name, *j);
        sel.steps
            .iter()
            .any(|s| moves_a_joint_of(s, current, &ctx.joints, &moved))
    });
    if best.is_empty() || ctx.runner.cancelled() {
        return;
    }
    let cv = crate::runner::map(ctx.runner, best.len(), &|i| {
        let cf = fits[best[i].1].as_ref()?;
        match &cf.cv_pose_sq {
            Some(cv) => Some(cv.clone()),
            None => cross_validate(cf, &ctx.base_free, &ctx.data).map(|(per_pose, _)| per_pose),
        }
    });
    for ((name, j), cv) in best.iter().zip(cv) {
        let Some(cv) = cv.flatten() else { continue };
        if !within_cv_noise(&cv, &cur_pose) {
            continue;
        }
        let moved = moved_by(name, *j);
        let heldout = cv_rms_mm(cv.iter().sum(), n);
        name_beside(&mut sel.steps, current, &ctx.joints, name, &moved, heldout);
    }
}

/// A rival that the model kept after all is no longer a rival: a gain error adopted beside
/// a transmission error (`orders.rs`), a later step, or an exchange (`exchange.rs`) put it
/// in the model.
pub(super) fn drop_kept_rivals(steps: &mut [Step], kept: &[String]) {
    for step in steps.iter_mut() {
        step.rivals.retain(|r| !kept.contains(&r.effect));
        if step.rivals.is_empty() {
            step.ambiguous = false;
        }
    }
}

/// The breadth test's share (`StepEvidence::breadth`): the held-out improvement from `cur`
/// to `new` (squared errors per pose) left after dropping the 10 % of poses that gained most.
pub(super) fn breadth(cur: &[f64], new: &[f64]) -> f64 {
    let n = cur.len().min(new.len());
    let mut gains: Vec<f64> = (0..n).map(|k| cur[k] - new[k]).collect();
    gains.sort_by(|a, b| b.total_cmp(a));
    let total: f64 = gains.iter().sum();
    let rest: f64 = gains[(n / 10).max(1).min(n)..].iter().sum();
    if total > 0.0 {
        rest / total
    } else {
        0.0
    }
}

/// RMS position error (mm) of `n` samples whose squared errors (m^2) sum to `sum_sq`.
pub(super) fn cv_rms_mm(sum_sq: f64, n: usize) -> f64 {
    (sum_sq / n.max(1) as f64).sqrt() * 1e3
}

/// Rivals best first (lowest held-out error), as [`Step::rivals`] says.
pub(super) fn sort_rivals(rivals: &mut [Rival]) {
    rivals.sort_by(|a, b| a.heldout_rms_mm.total_cmp(&b.heldout_rms_mm));
}

/// Whether two candidates' cross-validated squared errors per pose are within the scatter of
/// their difference: the paired difference d_k over the n poses, its sum against two
/// standard errors, sqrt(n) s_d (a paired z test at about 95 %, the usual one-standard-error
/// reasoning of cross-validation; Hastie, Tibshirani, Friedman, The Elements of Statistical
/// Learning, 2nd ed., section 7.10).
pub(super) fn within_cv_noise(a: &[f64], best: &[f64]) -> bool {
    let n = a.len().min(best.len());
    if n < 2 {
        return false;
    }
    let d: Vec<f64> = a.iter().zip(best).map(|(x, y)| x - y).collect();
    let sum: f64 = d.iter().sum();
    let mean = sum / n as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    sum <= 2.0 * (n as f64 * var).sqrt()
}
