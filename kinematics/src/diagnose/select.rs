//! One step of the forward selection: every applicable candidate added to the model as it
//! stands, fitted and cross-validated, tested (BIC, F test against the residual, held-out
//! gain, breadth, sign test, and the validation campaign when there is one), and the best
//! that passes kept, with the rivals the cross-validation cannot tell from it.

use super::*;

/// The tests of one candidate that was cross-validated.
#[derive(Clone)]
struct Scored {
    /// Index of the candidate in the step's trials.
    index: usize,
    evidence: StepEvidence,
    passes: bool,
    /// Its errors on the validation campaign (m), when it was tried there.
    validation: Option<Vec<f64>>,
}

/// Adds the best passing candidate to `sel` as a new step; `false` when none passes (or
/// none is left to try). When none passes while structure is left, an effect or a pair that
/// leaves none is kept instead ([`closing_singles`], [`pair_step`]); `budget` is how many
/// effects the selection may still add (a pair takes two).
pub(super) fn forward_step(
    ctx: &Context,
    applicable: &[Effect],
    noise: &NoiseFloor,
    noise_floor_mm: Option<f64>,
    budget: usize,
    sel: &mut Selection,
) -> Result<bool, String> {
    let cur_effects = sel.current.model.effects().to_vec();
    // Candidate model states for this step.
    let trials: Vec<Vec<Effect>> = applicable
        .iter()
        .filter_map(|cand| extend(&cur_effects, cand))
        .collect();
    if trials.is_empty() {
        return Ok(false);
    }
    let fits = fit_candidates(ctx, &trials, &sel.current);
    if ctx.runner.cancelled() {
        return Err(CANCELLED.into());
    }
    let scored = score(ctx, &fits, &trials, &cur_effects, noise_floor_mm, sel);
    // The passing candidate with the largest held-out gain (the first of equals).
    let mut best: Option<&Scored> = None;
    for s in scored.iter().filter(|s| s.passes) {
        if best.is_none_or(|b| s.evidence.heldout_gain > b.evidence.heldout_gain) {
            best = Some(s);
        }
    }
    let Some(best) = best else {
        // The closing rules judge what is left once, against the selection's noise floor.
        if structure_remains(ctx, &sel.current, &sel.cv_resid, noise) == Some(true) {
            if let Some(closing) = closing_singles(ctx, noise, sel, &fits, &scored) {
                keep_closing(ctx, fits, &trials, &cur_effects, &closing, sel)?;
                return Ok(true);
            }
            if budget >= 2
                && pair_step(
                    ctx,
                    noise,
                    noise_floor_mm,
                    sel,
                    &trials,
                    &scored,
                    &cur_effects,
                )?
            {
                return Ok(true);
            }
        }
        if let Some(cur_pose) = sel.current.cv_pose_sq.as_deref() {
            alongside_rivals(
                &mut sel.steps,
                &fits,
                &trials,
                &cur_effects,
                cur_pose,
                &ctx.joints,
                ctx.identification.len(),
            );
        }
        taken_up_rivals(ctx, sel, &fits, &trials, &cur_effects);
        return Ok(false);
    };
    let (kept, rivals) = choose(ctx, &fits, &trials, &cur_effects, &scored, best.index)?;
    keep(ctx, fits, &trials, &cur_effects, &scored, kept, rivals, sel)?;
    Ok(true)
}

/// The closing candidate with the largest held-out gain, or among those that close within
/// the cross-validation's scatter of it the lowest BIC (as [`choose`] does for a step),
/// kept as a step that `closes`.
fn keep_closing(
    ctx: &Context,
    fits: Vec<Option<CandidateFit>>,
    trials: &[Vec<Effect>],
    cur_effects: &[Effect],
    closing: &[Scored],
    sel: &mut Selection,
) -> Result<(), String> {
    let best = closing
        .iter()
        .filter(|s| s.passes)
        .max_by(|a, b| a.evidence.heldout_gain.total_cmp(&b.evidence.heldout_gain))
        .map(|s| s.index)
        .ok_or("no closing candidate")?;
    let (kept, rivals) = choose(ctx, &fits, trials, cur_effects, closing, best)?;
    keep(ctx, fits, trials, cur_effects, closing, kept, rivals, sel)?;
    if let Some(step) = sel.steps.last_mut() {
        step.closes = true;
        // No candidate of this step passed every test, so neither did a rival or another
        // order of the same effect; those listed are the ones that close the model too.
        for r in step.rivals.iter_mut() {
            r.passes = false;
        }
    }
    Ok(())
}

/// When no candidate passes and structure is left, a candidate that lowers the BIC by the
/// step's bar, passes the F test and lowers the held-out error by `min_relative_gain` (and
/// the validation campaign's error, when there is one), but fails the breadth or the sign
/// test, is kept when it leaves nothing unexplained (`structure_remains`). Those two tests
/// guard against an effect fitting a local distortion of the grid; an effect that takes the
/// residual down to the noise has no distortion left to fit. In the effect matrix the sign
/// test, with 7 poses where a gain error of phi1 acts beside a drift, refused it at 4 of 7
/// improved (ISO seed 2279, BIC 70 lower). Called only while structure is left. Returns the
/// scores with `passes` set for the candidates that close the model, or `None` when none
/// does.
fn closing_singles(
    ctx: &Context,
    noise: &NoiseFloor,
    sel: &Selection,
    fits: &[Option<CandidateFit>],
    scored: &[Scored],
) -> Option<Vec<Scored>> {
    let opts = ctx.opts;
    let mut out = scored.to_vec();
    let mut any = false;
    for s in out.iter_mut() {
        let ev = &s.evidence;
        s.passes = false;
        if !(ev.delta_bic < opts.bic_threshold
            && ev.p_value < opts.p_threshold
            && ev.heldout_gain > opts.min_relative_gain)
        {
            continue;
        }
        let Some(f) = fits[s.index].as_ref() else {
            continue;
        };
        let Some(cv) = f.cv_resid.as_deref() else {
            continue;
        };
        if let (Some(v), Some(now)) = (&opts.validation, &sel.validation) {
            match validation_errors(f, v) {
                Some(there) if rms_of(&there) < rms_of(now) => s.validation = Some(there),
                _ => continue,
            }
        }
        if structure_remains(ctx, f, cv, noise) == Some(false) {
            s.passes = true;
            any = true;
        }
    }
    any.then_some(out)
}

/// How many of a step's candidates, best BIC first, are tried in pairs.
const PAIR_CANDIDATES: usize = 4;

/// When no candidate passes alone and the model still leaves structure the noise does not
/// explain, pairs of the best few candidates that each lower the BIC and pass the F test are
/// tried together, under every test of a single step: two effects that each explain part of
/// what remains can each fail the held-out, breadth or sign test alone (the other's part
/// left in the residual is noise to it) and pass together. In the effect matrix
/// (docs/diagnosis-matrix.md, twelfth session) a third-order transmission error of phi1 with
/// a gain error of phi4 was left with nothing found, `unexplained: true` and the truth's BIC
/// 116 below the geometry's.
///
/// A pair is a search over many more models than a step, so it must do more than a step: it
/// must leave nothing unexplained (`structure_remains`, the final verdict's test against the
/// noise floor the selection started from). Called only while structure is left. Without
/// that, on the UR10 series A (no repeated cycles, 0.4 mm of structure left), a pair of a
/// transmission error and joint compliance took the series' own held-out poses from 0.399
/// to 0.363 mm and the series measured elsewhere from 0.444 to 0.814 mm (B) and 0.519 to
/// 1.359 mm (C): it fitted the grid's surface. Each member must also earn its place: the
/// pair's BIC is below the better member's alone by the step's bar. The pair kept is written
/// as two steps, each naming the other in `together_with`, with the pair's evidence.
/// Returns whether a pair was kept.
#[allow(clippy::too_many_arguments)]
fn pair_step(
    ctx: &Context,
    noise: &NoiseFloor,
    noise_floor_mm: Option<f64>,
    sel: &mut Selection,
    trials: &[Vec<Effect>],
    scored: &[Scored],
    cur_effects: &[Effect],
) -> Result<bool, String> {
    let opts = ctx.opts;
    let mut single: Vec<&Scored> = scored
        .iter()
        .filter(|s| {
            s.evidence.delta_bic < opts.bic_threshold && s.evidence.p_value < opts.p_threshold
        })
        .collect();
    single.sort_by(|a, b| a.evidence.delta_bic.total_cmp(&b.evidence.delta_bic));
    // (name, effect, its BIC change alone)
    let mut chosen: Vec<(String, &Effect, f64)> = Vec::new();
    for s in single {
        let name = added_effect_name(cur_effects, &trials[s.index], &ctx.joints);
        // Only effects new to the model: a pair does not change one already kept (other
        // orders of a transmission error are the orders' refit's business).
        if chosen.iter().any(|(n, _, _)| *n == name)
            || cur_effects.iter().any(|c| c.name(&ctx.joints) == name)
        {
            continue;
        }
        let Some(e) = trials[s.index].iter().find(|e| e.name(&ctx.joints) == name) else {
            continue;
        };
        chosen.push((name, e, s.evidence.delta_bic));
        if chosen.len() == PAIR_CANDIDATES {
            break;
        }
    }
    // Each pair with the better (more negative) of its members' BIC changes alone: the pair
    // must lower the BIC below that by the step's bar too, so that each member earns its
    // place beside the other (a weak effect does not ride in on a strong one).
    let mut pairs: Vec<Vec<Effect>> = Vec::new();
    let mut alone: Vec<f64> = Vec::new();
    for a in 0..chosen.len() {
        for b in a + 1..chosen.len() {
            let first = extend(cur_effects, chosen[a].1);
            if let Some(t) = first.and_then(|f| extend(&f, chosen[b].1)) {
                pairs.push(t);
                alone.push(chosen[a].2.min(chosen[b].2));
            }
        }
    }
    if pairs.is_empty() {
        return Ok(false);
    }
    // The test of what is left is asked of each pair's own fit first, and only a pair that
    // leaves nothing there is cross-validated (with a noise floor that is the test itself,
    // which judges the fit's own residual; the neighbours' test is asked again of the
    // held-out residuals below). On the UR10 series A, cross-validating pairs that leave
    // structure was most of the step's time.
    let closes_in_sample = |f: &CandidateFit| {
        let p = f.params.si();
        let resid: Vec<Vector3<f64>> = ctx
            .identification
            .iter()
            .map(|s| s.measured - f.model.position(&p, &s.obs))
            .collect();
        structure_remains(ctx, f, &resid, noise) == Some(false)
    };
    let fits = fit_screened(ctx, &pairs, &sel.current, &closes_in_sample);
    if ctx.runner.cancelled() {
        return Err(CANCELLED.into());
    }
    // The candidates' own report lines keep their single evidence: a pair is not theirs.
    let reports = std::mem::take(&mut sel.reports);
    let passed = sel.passed.clone();
    let pair_scored = score(ctx, &fits, &pairs, cur_effects, noise_floor_mm, sel);
    sel.reports = reports;
    sel.passed = passed;
    let Some(best) = pair_scored
        .iter()
        .filter(|s| s.passes && s.evidence.delta_bic - alone[s.index] < opts.bic_threshold)
        .filter(|s| {
            noise.sigma_m.is_some()
                || fits[s.index].as_ref().is_some_and(|f| {
                    f.cv_resid
                        .as_deref()
                        .is_some_and(|cv| structure_remains(ctx, f, cv, noise) == Some(false))
                })
        })
        .max_by(|a, b| a.evidence.heldout_gain.total_cmp(&b.evidence.heldout_gain))
    else {
        return Ok(false);
    };
    let fit = fits
        .into_iter()
        .nth(best.index)
        .flatten()
        .ok_or("the pair was not fitted")?;
    keep_pair(ctx, sel, fit, &pairs[best.index], cur_effects, best)?;
    Ok(true)
}

/// The pair kept, written as two steps, each naming the other in `together_with`, with the
/// pair's evidence and errors.
fn keep_pair(
    ctx: &Context,
    sel: &mut Selection,
    mut fit: CandidateFit,
    pair: &[Effect],
    cur_effects: &[Effect],
    best: &Scored,
) -> Result<(), String> {
    // Both members are new to the model (`pair_step` takes no effect already kept).
    let names = added_effect_names(cur_effects, pair, &ctx.joints);
    let [first, second] = names.as_slice() else {
        return Err("a pair adds two effects".into());
    };
    let ev = best.evidence.clone();
    let validation = best.validation.clone();
    let cv_resid = fit.cv_resid.take().ok_or("cross-validation failed")?;
    let n = ctx.identification.len();
    let heldout_rms_mm = cv_rms_mm(cv_resid.iter().map(|e| e.norm_squared()).sum(), n);
    let ident_rms_mm = (fit.rss / n as f64).sqrt() * 1e3;
    // The free parameters each member added (a parallelogram's are its base model's, not
    // named after it: the new ones that are not the other member's).
    let new_free = new_free_parameters(&sel.current, &fit);
    let params_of = |name: &str, other: &str| {
        let of = |n: &str, e: &str| n.starts_with(&format!("{e}."));
        new_free
            .iter()
            .filter(|n| match name {
                "parallelogram" => !of(n, other),
                _ => of(n, name),
            })
            .count()
    };
    for (name, other) in [(first, second), (second, first)] {
        let orders = match pair.iter().find(|e| e.name(&ctx.joints) == *name) {
            Some(Effect::Transmission { orders, .. }) => Some(orders.clone()),
            _ => None,
        };
        if let Some(r) = sel.reports.iter_mut().find(|r| r.effect == *name) {
            r.added = true;
        }
        sel.steps.push(Step {
            effect: name.clone(),
            orders,
            params: params_of(name, other),
            heldout_rms_mm,
            ident_rms_mm,
            evidence: ev.clone(),
            alternatives: vec![],
            ambiguous: false,
            rivals: vec![],
            validation_rms_mm: validation.as_deref().map(|e| rms_of(e) * 1e3),
            together_with: Some(other.clone()),
            closes: true,
            replaces: None,
            reordered: None,
        });
    }
    if let Some(v) = validation {
        sel.validation = Some(v);
    }
    sel.current = fit;
    sel.cv_resid = cv_resid;
    Ok(())
}

/// Each trial fitted from the current parameters, and cross-validated when its BIC passes
/// the screen (the cross-validation is the expensive part).
fn fit_candidates(
    ctx: &Context,
    trials: &[Vec<Effect>],
    current: &CandidateFit,
) -> Vec<Option<CandidateFit>> {
    fit_screened(ctx, trials, current, &|_: &CandidateFit| true)
}

/// [`fit_candidates`] with one more screen before the cross-validation: `worth` of the fit.
fn fit_screened(
    ctx: &Context,
    trials: &[Vec<Effect>],
    current: &CandidateFit,
    worth: &(dyn Fn(&CandidateFit) -> bool + Sync),
) -> Vec<Option<CandidateFit>> {
    let cur_bic = bic(current.rss, ctx.m, current.k);
    let warm_specs = current.model.parameters().to_vec();
    let warm_vals = current.params.values.clone();
    let evaluate = |i: usize| -> Option<CandidateFit> {
        let model = Augmented::new_on(ctx.declared, trials[i].clone()).ok()?;
        let mut cf = fit(
            model,
            (&warm_specs, &warm_vals),
            &ctx.base_free,
            ctx.identification,
        )?;
        // Screen by BIC before paying for the cross-validation.
        if bic(cf.rss, ctx.m, cf.k) - cur_bic < ctx.opts.bic_threshold && worth(&cf) {
            if let Some((per_pose, resid)) = cross_validate(&cf, &ctx.base_free, &ctx.data) {
                cf.cv_pose_sq = Some(per_pose);
                cf.cv_resid = Some(resid);
            }
        }
        Some(cf)
    };
    run_fits(ctx.runner, trials.len(), &evaluate)
}

/// The tests of every cross-validated candidate, in trial order; each candidate's report
/// line keeps its best BIC and its evidence.
fn score(
    ctx: &Context,
    fits: &[Option<CandidateFit>],
    trials: &[Vec<Effect>],
    cur_effects: &[Effect],
    noise_floor_mm: Option<f64>,
    sel: &mut Selection,
) -> Vec<Scored> {
    let (opts, m) = (ctx.opts, ctx.m);
    let current = &sel.current;
    let cur_bic = bic(current.rss, m, current.k);
    let cur_cv: f64 = current
        .cv_pose_sq
        .as_ref()
        .map(|v| v.iter().sum())
        .unwrap_or(f64::INFINITY);
    let mut out = Vec::new();
    for (i, cf) in fits.iter().enumerate() {
        let Some(cf) = cf else { continue };
        let added = added_effect_name(cur_effects, &trials[i], &ctx.joints);
        let dbic = bic(cf.rss, m, cf.k) - cur_bic;
        let report = sel.reports.iter_mut().find(|r| r.effect == added);
        let Some(cv) = &cf.cv_pose_sq else {
            if let Some(r) = report {
                r.best_delta_bic = Some(r.best_delta_bic.map_or(dbic, |b: f64| b.min(dbic)));
            }
            continue;
        };
        let dk = cf.k.saturating_sub(current.k).max(1);
        let dof = m.saturating_sub(cf.k).max(1);
        let fstat = ((current.rss - cf.rss) / dk as f64) / (cf.rss / dof as f64).max(1e-300);
        let p_value = f_sf(fstat, dk as f64, dof as f64);
        let cv_sum: f64 = cv.iter().sum();
        let gain = 1.0 - (cv_sum / cur_cv).sqrt();
        // Poses where the effect acts: its displacement above 10 % of its largest.
        let act = effect_activity(cf, &trials[i], cur_effects, ctx.identification, &ctx.data);
        let max_act = act.iter().cloned().fold(0.0, f64::max);
        let cur_pose = current.cv_pose_sq.as_ref().expect("current has cv");
        // A pose where the effect moves the TCP by less than the noise cannot be expected
        // to improve; the breadth test counts the others.
        let floor = noise_floor_mm.map(|n| n * 1e-3).unwrap_or(0.0);
        let threshold = (0.1 * max_act).max(floor.min(0.5 * max_act));
        let active: Vec<usize> = (0..ctx.data.poses.len())
            .filter(|&k| act[k] > threshold)
            .collect();
        let improved = active.iter().filter(|&&k| cv[k] < cur_pose[k]).count();
        let sign_p = sign_test_p(improved, active.len());
        let ev = StepEvidence {
            delta_bic: dbic,
            p_value,
            sign_p_value: sign_p,
            improved_poses: improved,
            active_poses: active.len(),
            heldout_gain: gain,
            breadth: breadth(cur_pose, cv),
        };
        if let Some(r) = report {
            r.best_delta_bic = Some(r.best_delta_bic.map_or(dbic, |b: f64| b.min(dbic)));
            if r.evidence
                .as_ref()
                .is_none_or(|e| ev.delta_bic < e.delta_bic)
            {
                r.evidence = Some(ev.clone());
            }
        }
        let mut passes = dbic < opts.bic_threshold
            && p_value < opts.p_threshold
            && gain > opts.min_relative_gain
            && ev.breadth > opts.min_breadth
            && sign_p < opts.sign_threshold;
        // With a validation campaign the effect must also lower the error there.
        let mut validation = None;
        if let (true, Some(v), Some(now)) = (passes, &opts.validation, &sel.validation) {
            passes = match validation_errors(cf, v) {
                Some(there) => {
                    let better = rms_of(&there) < rms_of(now);
                    validation = Some(there);
                    better
                }
                None => false,
            };
        }
        if validation.is_some() && !passes {
            if let Some(r) = sel.reports.iter_mut().find(|r| r.effect == added) {
                r.refused_by_validation = true;
            }
        }
        if passes && !sel.passed.contains(&added) {
            sel.passed.push(added.clone());
        }
        out.push(Scored {
            index: i,
            evidence: ev,
            passes,
            validation,
        });
    }
    out
}

/// The candidate kept and its rivals. Rivals are the other effects whose held-out error
/// the best one does not beat by more than the cross-validation's own scatter: over a
/// joint's range `scale_phi1`, `gravity` and a low harmonic of phi1 can have nearly the
/// same shape, and the report says so.
fn choose(
    ctx: &Context,
    fits: &[Option<CandidateFit>],
    trials: &[Vec<Effect>],
    cur_effects: &[Effect],
    scored: &[Scored],
    best: usize,
) -> Result<(usize, Vec<Rival>), String> {
    let n = ctx.identification.len();
    let name = |j: usize| added_effect_name(cur_effects, &trials[j], &ctx.joints);
    let cv_of = |j: usize| fits[j].as_ref().and_then(|f| f.cv_pose_sq.as_deref());
    let passes = |j: usize| scored.iter().any(|s| s.index == j && s.passes);
    let best_name = name(best);
    let best_cv = cv_of(best).ok_or("cross-validation failed")?;
    let mut rivals: Vec<Rival> = Vec::new();
    for j in 0..fits.len() {
        let Some(cv) = cv_of(j) else { continue };
        let rival = name(j);
        if j == best || rival == best_name || rivals.iter().any(|r| r.effect == rival) {
            continue;
        }
        if within_cv_noise(cv, best_cv) {
            rivals.push(Rival {
                effect: rival,
                heldout_rms_mm: cv_rms_mm(cv.iter().sum(), n),
                passes: passes(j),
                alongside: false,
            });
        }
    }
    sort_rivals(&mut rivals);
    // Which rival to keep is the data's choice. The cross-validation cannot tell them
    // apart, so the fit to all the data decides: among the best and the rivals that pass
    // every test, the lowest BIC. Preferring the physically richer effect instead (gravity
    // over an encoder gain error of phi1) was tried on the matrix of docs/diagnosis-matrix.md
    // (795 cases) and measured worse: 31 failing cases turned right without it, 14 right
    // ones wrong. The rivals are reported either way.
    let kept = scored
        .iter()
        .filter(|s| s.passes)
        .filter(|s| {
            s.index == best || cv_of(s.index).is_some_and(|cv| within_cv_noise(cv, best_cv))
        })
        .min_by(|a, b| a.evidence.delta_bic.total_cmp(&b.evidence.delta_bic))
        .map_or(best, |s| s.index);
    if kept != best {
        // The effect kept is no longer a rival; the one with the best held-out error is.
        let kept_name = name(kept);
        rivals.retain(|r| r.effect != kept_name);
        rivals.push(Rival {
            effect: best_name,
            heldout_rms_mm: cv_rms_mm(best_cv.iter().sum(), n),
            passes: true,
            alongside: false,
        });
        sort_rivals(&mut rivals);
    }
    Ok((kept, rivals))
}

/// The kept candidate becomes the current model, and its step is written: the orders of a
/// transmission error and those that fit nearly as well, the evidence, the rivals.
#[allow(clippy::too_many_arguments)]
fn keep(
    ctx: &Context,
    fits: Vec<Option<CandidateFit>>,
    trials: &[Vec<Effect>],
    cur_effects: &[Effect],
    scored: &[Scored],
    kept: usize,
    rivals: Vec<Rival>,
    sel: &mut Selection,
) -> Result<(), String> {
    let n = ctx.identification.len();
    let kept_scored = scored
        .iter()
        .find(|s| s.index == kept)
        .ok_or("the kept candidate was not scored")?;
    let ev = kept_scored.evidence.clone();
    let mut chosen = fits.into_iter().nth(kept).flatten().expect("best exists");
    // The candidate passed, so its cross-validation was done during the evaluation.
    let cv_resid = chosen.cv_resid.take().ok_or("cross-validation failed")?;
    let added = added_effect_name(cur_effects, &trials[kept], &ctx.joints);
    let orders_of = |t: &[Effect]| match t.iter().find(|e| e.name(&ctx.joints) == added) {
        Some(Effect::Transmission { orders, .. }) => Some(orders.clone()),
        _ => None,
    };
    let best_gain = ev.heldout_gain;
    let alternatives: Vec<Alternative> = scored
        .iter()
        .filter(|s| {
            s.passes
                && s.index != kept
                && s.evidence.heldout_gain >= 0.9 * best_gain
                && added_effect_name(cur_effects, &trials[s.index], &ctx.joints) == added
        })
        .filter_map(|s| {
            orders_of(&trials[s.index]).map(|o| Alternative {
                orders: o,
                heldout_gain: s.evidence.heldout_gain,
                delta_bic: s.evidence.delta_bic,
            })
        })
        .collect();
    if let Some(r) = sel.reports.iter_mut().find(|r| r.effect == added) {
        r.added = true;
    }
    let heldout_rms_mm = cv_rms_mm(
        cv_resid.iter().map(|e| e.norm_squared()).sum(),
        cv_resid.len(),
    );
    let orders = orders_of(&trials[kept]);
    // An effect the kept one contains is taken out (`extend`): its step goes.
    let replaced = cur_effects
        .iter()
        .map(|e| e.name(&ctx.joints))
        .find(|name| !trials[kept].iter().any(|e| e.name(&ctx.joints) == *name));
    if let Some(gone) = &replaced {
        sel.steps.retain(|s| s.effect != *gone);
        if let Some(r) = sel.reports.iter_mut().find(|r| r.effect == *gone) {
            r.added = false;
        }
    }
    sel.steps.push(Step {
        effect: added,
        orders,
        params: chosen.k.saturating_sub(sel.current.k),
        heldout_rms_mm,
        ident_rms_mm: (chosen.rss / n as f64).sqrt() * 1e3,
        evidence: ev,
        alternatives,
        ambiguous: !rivals.is_empty(),
        rivals,
        validation_rms_mm: kept_scored.validation.as_deref().map(|e| rms_of(e) * 1e3),
        together_with: None,
        closes: false,
        replaces: replaced,
        reordered: None,
    });
    if let Some(v) = &kept_scored.validation {
        sel.validation = Some(v.clone());
    }
    sel.current = chosen;
    sel.cv_resid = cv_resid;
    Ok(())
}

/// The effect list with `cand` added, or `None` when it is already there. A transmission
/// order on a joint that already has a transmission effect joins that effect; an effect
/// that contains one already there takes its place (`joint_gravity_masses` the lumped
/// `joint_gravity`), since beside it that one would add nothing.
pub(super) fn extend(current: &[Effect], cand: &Effect) -> Option<Vec<Effect>> {
    let mut out = current.to_vec();
    match cand {
        Effect::Transmission { joint, orders } => {
            if let Some(Effect::Transmission { orders: have, .. }) = out
                .iter_mut()
                .find(|e| matches!(e, Effect::Transmission { joint: j, .. } if j == joint))
            {
                if orders.iter().all(|h| have.contains(h)) {
                    return None;
                }
                let new: Vec<u32> = orders
                    .iter()
                    .filter(|h| !have.contains(h))
                    .cloned()
                    .collect();
                have.extend(new);
                have.sort();
                return Some(out);
            }
            out.push(cand.clone());
            Some(out)
        }
        _ => {
            if out.iter().any(|e| {
                std::mem::discriminant(e) == std::mem::discriminant(cand) && same_target(e, cand)
            }) {
                return None;
            }
            out.retain(|e| !cand.contains(e));
            out.push(cand.clone());
            Some(out)
        }
    }
}

fn same_target(a: &Effect, b: &Effect) -> bool {
    match (a, b) {
        (Effect::Scale { joint: x }, Effect::Scale { joint: y })
        | (Effect::Backlash { joint: x }, Effect::Backlash { joint: y }) => x == y,
        _ => true,
    }
}
