//! Sequential replacement after the forward selection (A. J. Miller, *Subset Selection in
//! Regression*, 2nd ed., Chapman & Hall 2002, section 3.5; M. A. Efroymson's stepwise
//! regression, 1960, takes out a variable that no longer earns its place beside those added
//! after it).
//!
//! The forward selection adds what helps most at each step, against the model of that
//! step. An effect added early can take up part of one the arm has and stand in for it: in
//! the varied study (docs/diagnosis-matrix.md, fifteenth session) an order-1 transmission
//! error of phi4, which over phi4's range is nearly its gain error, was kept before gravity
//! where the arm has gravity and the gain error; and gravity was kept first where the arm
//! has a transmission error of phi4 and a gain error of phi1, which together do what it did.
//!
//! So once the selection stops, each effect kept is taken out in turn: alone, one harmonic
//! order at a time for a transmission error with several, and replaced by each other
//! candidate. A trial with no more parameters than the model kept replaces it when it fits
//! better by the BIC, by the forward step's `bic_threshold`, and predicts the held-out poses better (and is no
//! worse on a validation campaign), and, when it puts an effect in, beats taking the same
//! effect out alone by that bar too ([`earns_its_place`]): the lowest BIC of those. A trial
//! that only takes out needs a held-out error within the cross-validation's scatter of the
//! model kept, not below it. The forward selection then goes
//! on from the new model. No exchange adds a parameter: an effect that brings more must pass
//! every test of a forward step, which guards against fitting the grid's surface.

use super::*;

/// The BIC an exchange must get below: the drop it must bring is the forward step's, `bic_threshold` (10, "very
/// strong" on the scale of R. E. Kass, A. E. Raftery, "Bayes factors", JASA 90, 1995): an
/// exchange overturns a choice the selection made on that evidence. At 2 (the orders'
/// [`orders::MARGIN`]) gravity was swapped for an order-1 transmission error on the
/// strength of its one parameter fewer (BIC 3.7 to 5.1 lower, held-out error 0.6 to 2.8 %
/// lower) where the world has gravity: the AP of the matrix' ISO gravity +
/// `transmission_phi1` seed 1276 went from 0.0187 to 0.0224 mm (docs/diagnosis-matrix.md,
/// fifteenth session).
fn below(ctx: &Context, cur_bic: f64) -> f64 {
    cur_bic + ctx.opts.bic_threshold
}

/// Rounds of selection and exchange at most. Every exchange lowers the BIC, so the rounds
/// cannot cycle; the bound keeps a pathological campaign's run time in reach.
pub(super) const MAX_ROUNDS: usize = 3;

/// One trial: what it takes out and puts in, and the effects it fits.
struct Trial {
    removed: String,
    orders_removed: Option<Vec<u32>>,
    added: Option<Effect>,
    effects: Vec<Effect>,
}

/// Tries every exchange of the model kept ([module docs](self)); adopts the best one that
/// beats it and returns whether one was adopted.
pub(super) fn exchange(ctx: &Context, applicable: &[Effect], sel: &mut Selection) -> bool {
    let Some(cur_cv) = sel.current.cv_pose_sq.clone() else {
        return false;
    };
    let trials = trials(ctx, applicable, &sel.current);
    if trials.is_empty() {
        return false;
    }
    let m = ctx.m;
    let cur_bic = bic(sel.current.rss, m, sel.current.k);
    let warm_specs = sel.current.model.parameters().to_vec();
    let warm_vals = sel.current.params.values.clone();
    let evaluate = |i: usize| -> Option<CandidateFit> {
        let model = Augmented::new_on(ctx.declared, trials[i].effects.clone()).ok()?;
        fit_then_cv(
            model,
            (&warm_specs, &warm_vals),
            &ctx.base_free,
            &ctx.data,
            below(ctx, cur_bic),
        )
    };
    let fits = run_fits(ctx.runner, trials.len(), &evaluate);
    if ctx.runner.cancelled() {
        return false;
    }
    // The passing trials, lowest BIC first; the first that a validation campaign allows.
    let bar = below(ctx, cur_bic);
    let cur_sum: f64 = cur_cv.iter().sum();
    let bics: Vec<Option<f64>> = fits
        .iter()
        .map(|f| f.as_ref().map(|f| bic(f.rss, m, f.k)))
        .collect();
    let mut passing: Vec<(usize, f64)> = fits
        .iter()
        .enumerate()
        .filter_map(|(i, f)| {
            let f = f.as_ref()?;
            let cv_pose = f.cv_pose_sq.as_ref()?;
            let cv: f64 = cv_pose.iter().sum();
            let b = bics[i]?;
            // Taking out alone, with the BIC's bar met, needs no better held-out error than
            // one within the cross-validation's scatter: fewer parameters that predict as
            // well are the better model.
            let predicts =
                cv < cur_sum || (trials[i].added.is_none() && within_cv_noise(cv_pose, &cur_cv));
            (b < bar && predicts && earns_its_place(ctx, &trials, &bics, i)).then_some((i, b))
        })
        .collect();
    passing.sort_by(|a, b| a.1.total_cmp(&b.1));
    let Some((i, there)) = passing.iter().find_map(|&(i, _)| {
        validation_allows(ctx.opts, &sel.validation, fits[i].as_ref()).map(|t| (i, t))
    }) else {
        return false;
    };
    let Some(mut chosen) = fits.into_iter().nth(i).flatten() else {
        return false;
    };
    let stepped = adopt(ctx, &trials[i], &mut chosen, sel, m);
    if let Some(e) = there {
        if let Some(step) = sel.steps.last_mut().filter(|_| stepped) {
            step.validation_rms_mm = Some(rms_of(&e) * 1e3);
        }
        sel.validation = Some(e);
    }
    true
}

/// Whether trial `i`, when it puts an effect in, beats the trial that only takes the same
/// effect out by the forward step's BIC bar: what it puts in is an addition to the model
/// without the effect taken out, and must earn its place there as in a forward step. Without
/// this, an effect of many parameters that the selection had wrongly kept was swapped for
/// whatever of fewer parameters fitted a hair of noise, its BIC gain being mostly the
/// parameters dropped (an outside check of a serial robot with two order-1 transmission
/// errors: `joint_gravity_masses` replaced by an order-6 transmission error of 2 standard
/// deviations, held out 0.018484 -> 0.018482 mm, where taking it out alone was right).
fn earns_its_place(ctx: &Context, trials: &[Trial], bics: &[Option<f64>], i: usize) -> bool {
    let t = &trials[i];
    if t.added.is_none() {
        return true;
    }
    let removal = trials
        .iter()
        .position(|r| r.removed == t.removed && r.added.is_none() && r.orders_removed.is_none());
    match removal.and_then(|r| bics[r]) {
        Some(without) => bics[i].is_some_and(|b| b < without + ctx.opts.bic_threshold),
        // The model without it could not be fitted: nothing to compare with.
        None => true,
    }
}

/// The exchanges of the model `current`: each effect taken out, each of a multi-order
/// transmission error's orders taken out, and each effect replaced by a candidate not kept,
/// of at most the model's parameter count.
fn trials(ctx: &Context, applicable: &[Effect], current: &CandidateFit) -> Vec<Trial> {
    let effects = current.model.effects().to_vec();
    let joints = &ctx.joints;
    let names: Vec<String> = effects.iter().map(|e| e.name(joints)).collect();
    let size = |t: &[Effect]| {
        Augmented::new_on(ctx.declared, t.to_vec())
            .map(|m| m.parameters().len())
            .unwrap_or(usize::MAX)
    };
    let now = current.model.parameters().len();
    let mut out: Vec<Trial> = Vec::new();
    for (pos, e) in effects.iter().enumerate() {
        let removed = e.name(joints);
        let mut without = effects.clone();
        without.remove(pos);
        if let Effect::Transmission { joint, orders } = e {
            if orders.len() > 1 {
                for h in orders {
                    let mut t = effects.clone();
                    t[pos] = Effect::Transmission {
                        joint: *joint,
                        orders: orders.iter().copied().filter(|o| o != h).collect(),
                    };
                    out.push(Trial {
                        removed: removed.clone(),
                        orders_removed: Some(vec![*h]),
                        added: None,
                        effects: t,
                    });
                }
            }
        }
        for c in applicable {
            // Another order of the same transmission error is `orders.rs`' change.
            if names.contains(&c.name(joints)) {
                continue;
            }
            if let Some(t) = extend(&without, c).filter(|t| size(t) <= now) {
                out.push(Trial {
                    removed: removed.clone(),
                    orders_removed: None,
                    added: Some(c.clone()),
                    effects: t,
                });
            }
        }
        out.push(Trial {
            removed,
            orders_removed: None,
            added: None,
            effects: without,
        });
    }
    out
}

/// The selection after `trial` was adopted: the steps of what it took out go (or a
/// transmission error's first step takes its remaining orders), what it put in is one more
/// step with its evidence against the model before, which `replaces` the effect taken out.
/// Returns whether that step was added.
fn adopt(
    ctx: &Context,
    trial: &Trial,
    chosen: &mut CandidateFit,
    sel: &mut Selection,
    m: usize,
) -> bool {
    let joints = &ctx.joints;
    let n = ctx.identification.len();
    let before_rms = cv_rms_mm(sel.current.cv_pose_sq.iter().flatten().sum(), n);
    let after_rms = cv_rms_mm(chosen.cv_pose_sq.iter().flatten().sum(), n);
    match &trial.orders_removed {
        Some(_) => {
            let kept = chosen
                .model
                .effects()
                .iter()
                .find(|e| e.name(joints) == trial.removed);
            if let Some(Effect::Transmission { orders, .. }) = kept {
                retake_orders(&mut sel.steps, &trial.removed, orders);
            }
        }
        None => {
            sel.steps.retain(|s| s.effect != trial.removed);
            // The other member of a pair step stays: the model without its partner beat
            // the pair, so it is neither kept with it nor as closing the model alone.
            for s in sel.steps.iter_mut() {
                if s.together_with.as_deref() == Some(trial.removed.as_str()) {
                    s.together_with = None;
                    s.closes = false;
                }
            }
        }
    }
    let added = trial.added.as_ref().map(|e| e.name(joints));
    let mut stepped = false;
    if let Some(a) = &trial.added {
        let orders = match a {
            Effect::Transmission { orders, .. } => Some(orders.clone()),
            _ => None,
        };
        let name = a.name(joints);
        let own = new_free_parameters(&sel.current, chosen).len();
        if let Some(mut step) = step_against(&sel.current, chosen, name, orders, &ctx.data, m) {
            // Its own parameters: the model's count may have fallen with the exchange.
            step.params = own;
            step.replaces = Some(trial.removed.clone());
            sel.steps.push(step);
            stepped = true;
        }
    }
    for r in sel.reports.iter_mut() {
        if trial.orders_removed.is_none() && r.effect == trial.removed {
            r.added = false;
        }
        if added.as_deref() == Some(r.effect.as_str()) {
            r.added = true;
        }
    }
    sel.exchanges.push(Exchange {
        removed: trial.removed.clone(),
        orders_removed: trial.orders_removed.clone(),
        added,
        delta_bic: bic(chosen.rss, m, chosen.k) - bic(sel.current.rss, m, sel.current.k),
        heldout_rms_before_mm: before_rms,
        heldout_rms_after_mm: after_rms,
    });
    if let Some(cv_resid) = chosen.cv_resid.take() {
        sel.cv_resid = cv_resid;
    }
    std::mem::swap(&mut sel.current, chosen);
    stepped
}
