//! Fitting a candidate model and cross-validating it by pose (or by setup), the validation
//! campaign's errors, and the BIC the selection compares.

use super::*;

/// Fits the candidates `0..n` of a step through the runner, in candidate order; `None` for a
/// candidate that could not be fitted or was skipped by a cancel.
pub(super) fn run_fits(
    runner: &dyn Runner,
    n: usize,
    f: &(dyn Fn(usize) -> Option<CandidateFit> + Sync),
) -> Vec<Option<CandidateFit>> {
    crate::runner::map(runner, n, f)
        .into_iter()
        .map(Option::flatten)
        .collect()
}

/// A fitted model state.
pub struct CandidateFit {
    pub model: Augmented,
    pub params: ParameterSet,
    /// Number of identified parameters.
    pub k: usize,
    pub rss: f64,
    /// Cross-validated squared error per pose (m^2), when computed.
    pub cv_pose_sq: Option<Vec<f64>>,
    /// Cross-validated residual of each sample (m), computed with `cv_pose_sq`.
    pub cv_resid: Option<Vec<Vector3<f64>>>,
}

pub(super) fn fit_options() -> IdentifyOptions {
    IdentifyOptions {
        multistart: 0,
        uncertainty: false,
        // The selection compares sums of squares through the BIC, m ln(RSS): a relative
        // 1e-10 in RSS moves it by 1e-6 at 10,000 residuals.
        tolerance: 1e-10,
        ..Default::default()
    }
}

/// Fits `model` from start values mapped by name; the free flags of the base parameters
/// come from `base_free`, every effect parameter is free.
pub(super) fn fit(
    model: Augmented,
    warm: (&[crate::params::ParamSpec], &[f64]),
    base_free: &[(String, bool)],
    train: &[Sample],
) -> Option<CandidateFit> {
    let specs = model.parameters().to_vec();
    let mut start = ParameterSet::nominal(&specs);
    start.values = map_by_name(warm.0, warm.1, &specs);
    for (name, free) in base_free {
        let _ = start.set_free(name, *free);
    }
    let id = identify(&model, &start, train, &fit_options()).ok()?;
    let p = id.params.si();
    let rss: f64 = train
        .iter()
        .map(|s| (model.position(&p, &s.obs) - s.measured).norm_squared())
        .sum();
    let k = id.params.free.iter().filter(|f| **f).count();
    Some(CandidateFit {
        model,
        params: id.params,
        k,
        rss,
        cv_pose_sq: None,
        cv_resid: None,
    })
}

/// The free parameters of `after` that `before` does not have, by name: what an effect
/// added or put in (a parallelogram's are geometric names, not prefixed with its own).
pub(super) fn new_free_parameters<'a>(
    before: &CandidateFit,
    after: &'a CandidateFit,
) -> Vec<&'a str> {
    let had: Vec<&str> = before
        .model
        .parameters()
        .iter()
        .map(|p| p.name.as_str())
        .collect();
    after
        .params
        .specs
        .iter()
        .zip(&after.params.free)
        .filter(|(spec, free)| **free && !had.contains(&spec.name.as_str()))
        .map(|(spec, _)| spec.name.as_str())
        .collect()
}

/// Fold of each pose (by pose label), deterministic: poses in order of appearance, dealt
/// round-robin after a seeded shuffle.
pub(super) fn pose_folds(poses: &[String], folds: usize, seed: u64) -> Vec<usize> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut idx: Vec<usize> = (0..poses.len()).collect();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    idx.shuffle(&mut rng);
    let mut fold = vec![0; poses.len()];
    for (k, i) in idx.into_iter().enumerate() {
        fold[i] = k % folds;
    }
    fold
}

pub(super) struct Data<'a> {
    pub(super) samples: &'a [Sample],
    pub(super) poses: Vec<String>,
    /// Pose index of each sample.
    pub(super) pose_of: Vec<usize>,
    pub(super) fold_of_pose: Vec<usize>,
    pub(super) folds: usize,
    /// With folds by setup: the frame parameters of each fold's setup, re-registered on
    /// the held-out rows ([`crate::setups::frames_of`]).
    pub(super) frames: Option<Vec<Vec<String>>>,
}

/// Cross-validated squared error per pose and the held-out residual vectors per sample.
pub(super) fn cross_validate(
    fitted: &CandidateFit,
    base_free: &[(String, bool)],
    data: &Data,
) -> Option<(Vec<f64>, Vec<Vector3<f64>>)> {
    let mut per_pose = vec![0.0; data.poses.len()];
    let mut resid = vec![Vector3::zeros(); data.samples.len()];
    let warm_specs = fitted.model.parameters().to_vec();
    let warm_vals = fitted.params.values.clone();
    for f in 0..data.folds {
        let train: Vec<Sample> = data
            .samples
            .iter()
            .enumerate()
            .filter(|(i, _)| data.fold_of_pose[data.pose_of[*i]] != f)
            .map(|(_, s)| s.clone())
            .collect();
        if train.len() == data.samples.len() {
            continue;
        }
        let model = fitted.model.rebuild(fitted.model.effects().to_vec()).ok()?;
        let cf = fit(model, (&warm_specs, &warm_vals), base_free, &train)?;
        let p = match &data.frames {
            Some(frames) => {
                let heldout: Vec<Sample> = data
                    .samples
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| data.fold_of_pose[data.pose_of[*i]] == f)
                    .map(|(_, s)| s.clone())
                    .collect();
                reregister(&cf, &frames[f], &heldout)?
            }
            None => cf.params.si(),
        };
        for (i, s) in data.samples.iter().enumerate() {
            if data.fold_of_pose[data.pose_of[i]] == f {
                let e = s.measured - cf.model.position(&p, &s.obs);
                per_pose[data.pose_of[i]] += e.norm_squared();
                resid[i] = e;
            }
        }
    }
    Some((per_pose, resid))
}

/// The fitted parameters with only one setup's frame identified anew on that setup's rows
/// (SI values).
pub(super) fn reregister(cf: &CandidateFit, frame: &[String], rows: &[Sample]) -> Option<Vec<f64>> {
    let mut start = cf.params.clone();
    start.free.iter_mut().for_each(|f| *f = false);
    for n in frame {
        start.set_free(n, true).ok()?;
    }
    let id = identify(&cf.model, &start, rows, &fit_options()).ok()?;
    Some(id.params.si())
}

/// Errors (m) on the validation campaign of a fitted model, each setup's base frame
/// re-registered on its own rows first when `v.rebase`.
pub(super) fn validation_errors(cf: &CandidateFit, v: &Validation) -> Option<Vec<f64>> {
    let frame = crate::setups::base_frame_parameters(&cf.model).ok()?;
    let mut out = Vec::new();
    for rows in &v.setups {
        let p = if v.rebase {
            reregister(cf, &frame, rows)?
        } else {
            cf.params.si()
        };
        out.extend(
            rows.iter()
                .map(|s| (cf.model.position(&p, &s.obs) - s.measured).norm()),
        );
    }
    Some(out)
}

pub(super) fn rms_of(e: &[f64]) -> f64 {
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}

pub(super) fn bic(rss: f64, m: usize, k: usize) -> f64 {
    let m = m as f64;
    m * (rss / m).max(1e-300).ln() + k as f64 * m.ln()
}

pub(super) fn block(
    model: &dyn Model,
    p: &[f64],
    ident: &[Sample],
    heldout: &[Vector3<f64>],
    reference: &[Sample],
) -> DiagnoseBlock {
    DiagnoseBlock {
        identification: crate::accuracy::error_stats(model, p, ident),
        heldout: ErrorStats::from_errors_mm(
            &heldout.iter().map(|e| e.norm() * 1e3).collect::<Vec<_>>(),
        ),
        reference: reference_accuracy(model, p, reference),
    }
}
