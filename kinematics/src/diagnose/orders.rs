//! The harmonic orders of each transmission error kept, chosen again once the selection is
//! done (issue 15). A transmission error's orders are chosen when it is added, against the
//! model of that step; an effect added later can take up part of what decided them. In the
//! matrix, a second-order error of phi0 beside a third-order error of phi1 was kept as order
//! 3 of both: fitted with the true order 2 the reference AP halved (0.024 -> 0.012 mm,
//! docs/diagnosis-matrix.md, fifth session). So each transmission kept is fitted again
//! with each single order 1 to 8 in place of its own, every other effect as kept; the best
//! (lowest BIC, the parameter count being the same for single orders) replaces it when its
//! BIC is lower by more than [`MARGIN`], its held-out error is lower, and it is no worse on
//! a validation campaign. Where the BIC cannot tell them apart (within the margin either
//! way), a validation campaign decides ([`validation_tie`]).

use super::*;

/// BIC drop a change of orders must bring: with the same number of parameters the BIC
/// difference is `m ln(RSS'/RSS)`, and 2 is "positive evidence" on the scale of R. E. Kass,
/// A. E. Raftery, "Bayes factors", JASA 90, 1995 (their scale of evidence). It was 10 ("very strong"):
/// in the matrix a third-order error of phi1 lost to the fourth order that the forward
/// step had kept, with a lower BIC (by 2.9) and a lower held-out error; 2 turned that case
/// right and no right case wrong (docs/diagnosis-matrix.md, seventh session).
pub(super) const MARGIN: f64 = 2.0;

/// The checks of the model kept once the forward selection is done: the orders of each
/// transmission error again ([`refine_orders`]), then a gain error beside each
/// ([`transmission_gain_rivals`]).
#[allow(clippy::too_many_arguments)]
pub(super) fn after_selection(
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
    refine_orders(
        steps,
        current,
        current_cv_resid,
        current_validation,
        declared,
        base_free,
        data,
        opts,
        runner,
    );
    transmission_gain_rivals(
        steps,
        current,
        current_cv_resid,
        current_validation,
        applicable,
        declared,
        base_free,
        data,
        opts,
        runner,
    );
}

/// Refits each transmission error kept with each single order ([module docs](self)); the
/// steps take the new orders. Returns the number of transmission errors whose orders changed.
#[allow(clippy::too_many_arguments)]
pub(super) fn refine_orders(
    steps: &mut Vec<Step>,
    current: &mut CandidateFit,
    current_cv_resid: &mut Vec<Vector3<f64>>,
    current_validation: &mut Option<Vec<f64>>,
    declared: &dyn Model,
    base_free: &[(String, bool)],
    data: &Data,
    opts: &DiagnoseOptions,
    runner: &dyn Runner,
) -> usize {
    let joints = current.model.joint_names();
    let m = 3 * data.samples.len();
    let mut changed = 0;
    let transmissions: Vec<Effect> = current
        .model
        .effects()
        .iter()
        .filter(|e| matches!(e, Effect::Transmission { .. }))
        .cloned()
        .collect();
    for old in transmissions {
        let Effect::Transmission { joint, orders } = &old else {
            continue;
        };
        let Some(cur_cv) = current.cv_pose_sq.clone() else {
            break;
        };
        let effects = current.model.effects().to_vec();
        let trials: Vec<Vec<u32>> = (1..=8u32)
            .map(|h| vec![h])
            .filter(|set| set != orders)
            .collect();
        let cur_bic = bic(current.rss, m, current.k);
        // With a validation campaign, orders within the margin are cross-validated too: the
        // other campaign may tell them apart ([`validation_tie`]).
        let tie = if opts.validation.is_some() {
            MARGIN
        } else {
            -MARGIN
        };
        let warm_specs = current.model.parameters().to_vec();
        let warm_vals = current.params.values.clone();
        let evaluate = |i: usize| -> Option<CandidateFit> {
            let cand = Effect::Transmission {
                joint: *joint,
                orders: trials[i].clone(),
            };
            let t: Vec<Effect> = effects
                .iter()
                .map(|x| if *x == old { cand.clone() } else { x.clone() })
                .collect();
            let model = Augmented::new_on(declared, t).ok()?;
            fit_then_cv(
                model,
                (&warm_specs, &warm_vals),
                base_free,
                data,
                cur_bic + tie,
            )
        };
        let fits = run_fits(runner, trials.len(), &evaluate);
        let by_bic = best_passing(&fits, m, cur_bic - MARGIN, &cur_cv)
            .and_then(|i| {
                validation_allows(opts, current_validation, fits[i].as_ref()).map(|t| (i, t))
            })
            .map(|(i, t)| (i, t, ReorderBy::Bic));
        let Some((i, there, decided_by)) = by_bic.or_else(|| {
            validation_tie(opts, current_validation, &fits, m, cur_bic + tie, &cur_cv)
                .map(|(i, t)| (i, t, ReorderBy::Validation))
        }) else {
            continue;
        };
        let mut chosen = fits.into_iter().nth(i).flatten().expect("the best fit");
        let tname = Effect::Transmission {
            joint: *joint,
            orders: vec![],
        }
        .name(&joints);
        retake_orders(steps, &tname, &trials[i]);
        // Say it on the step: the orders the selection kept, and what changed them (a
        // step changed by the validation campaign rests on other data than its evidence).
        if let Some(st) = steps.iter_mut().find(|s| s.effect == tname) {
            let from = st
                .reordered
                .as_ref()
                .map_or_else(|| orders.clone(), |r| r.from.clone());
            st.reordered = Some(Reorder {
                from,
                decided_by,
                delta_bic: bic(chosen.rss, m, chosen.k) - cur_bic,
                validation_rms_mm: current_validation
                    .as_ref()
                    .zip(there.as_ref())
                    .map(|(a, b)| [rms_of(a) * 1e3, rms_of(b) * 1e3]),
            });
        }
        // The last step's errors are the final model's, so with the new orders (its BIC
        // drop stays the one it was kept by, against the model before it); an earlier
        // step's are of a model that no longer exists and stay as measured.
        if let Some(st) = steps.last_mut().filter(|s| s.effect == tname) {
            if let Some(cv) = &chosen.cv_pose_sq {
                st.heldout_rms_mm = cv_rms_mm(cv.iter().sum(), data.samples.len());
            }
            if let Some(e) = &there {
                st.validation_rms_mm = Some(rms_of(e) * 1e3);
            }
        }
        if let Some(resid) = chosen.cv_resid.take() {
            *current_cv_resid = resid;
        }
        if let Some(e) = there {
            *current_validation = Some(e);
        }
        *current = chosen;
        changed += 1;
    }
    changed
}

/// When the BIC cannot tell the orders apart (within [`MARGIN`] of the model kept) and a
/// validation campaign is given: the trial that predicts it best, if better than the model
/// kept, and no worse on the held-out poses (within the cross-validation's scatter). The
/// other campaign is data the choice has not seen, so where this campaign's poses cannot
/// tell order 1 from order 2 (1 BIC unit apart in an outside check of a serial robot), it
/// decides; where they can, the BIC rule above stands.
fn validation_tie(
    opts: &DiagnoseOptions,
    current_validation: &Option<Vec<f64>>,
    fits: &[Option<CandidateFit>],
    m: usize,
    bic_below: f64,
    cur_cv: &[f64],
) -> Option<(usize, Option<Vec<f64>>)> {
    let (Some(v), Some(now)) = (&opts.validation, current_validation.as_ref()) else {
        return None;
    };
    let cur_sum: f64 = cur_cv.iter().sum();
    let no_worse = |cv: &[f64]| cv.iter().sum::<f64>() <= cur_sum || within_cv_noise(cv, cur_cv);
    fits_below(fits, m, bic_below, &no_worse)
        .filter_map(|(i, f)| validation_errors(f, v).map(|e| (i, e)))
        .filter(|(_, e)| rms_of(e) < rms_of(now))
        .min_by(|a, b| rms_of(&a.1).total_cmp(&rms_of(&b.1)))
        .map(|(i, e)| (i, Some(e)))
}
