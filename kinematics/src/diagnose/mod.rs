//! Diagnosis: find what the model lacks, add it, and report the error before and after.
//!
//! 1. The noise floor comes from the data: the scatter of repeated cycles of a pose measured
//!    in one condition (pure error: same approach directions and payload,
//!    [`crate::identify::replicate_groups`]), estimated by maximum likelihood with the
//!    encoder noise carried through the joint Jacobian known ([`noise`]); once effects are
//!    added it is estimated again from the residuals of the model with them, with the cycles
//!    of other conditions pooled when the model explains what changes between them
//!    (`noise_floor_source`: `cycles`, `residual`, `option`, `neighbours`).
//! 2. Forward selection over the effect library ([`crate::effects::library`]), one effect at a
//!    time, refitting geometry and effects together after each addition. A candidate is
//!    added only when all of these hold:
//!    - the Bayesian information criterion drops by more than `bic_threshold` (G. Schwarz,
//!      "Estimating the dimension of a model", Annals of Statistics 6, 1978),
//!    - the nested-model F test rejects "no effect" at `p_threshold` (Draper and Smith,
//!      Applied Regression Analysis, 3rd ed., section 6.1, the extra sum of squares),
//!    - the cross-validated error (folds by pose: the cycles of a pose stay together) drops
//!      by more than `min_relative_gain`,
//!    - the improvement is broad: after dropping the tenth of the poses that gained most, at
//!      least `min_breadth` of the held-out gain remains, and among the poses where the effect
//!      changes the prediction (its displacement less what the model's parameters take up)
//!      by more than the noise, more improve than not (one-sided sign test at
//!      `sign_threshold`; W. J. Dixon, A. M. Mood, "The statistical sign test", JASA 41,
//!      1946). A local distortion that some regressor happens to fit at a few poses fails
//!      this.
//!
//!    Candidates within the cross-validation's scatter of the one kept are its `rivals`
//!    (the step is `ambiguous`); a swap check after the selection adds what could replace an
//!    effect kept.
//! 3. What remains is compared with the noise floor, overall and per pose (Bonferroni, each
//!    pose by its deletion statistic, [`deletion`]): the lack-of-fit F test against the pure
//!    error, or the chi-square for a stated noise; without either, the nearest-neighbour
//!    test of [`crate::neighbours`]. Structure no candidate explains is reported as
//!    `unexplained`.
//!
//! Selection runs sequentially here (the crate has no threads); the candidates of a step are
//! independent, so a caller may evaluate them in parallel through a [`Runner`], which also
//! cancels between any two candidate fits.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::accuracy::{group_by_pose, reference_accuracy, ErrorStats, ReferenceAccuracy, Sample};
use crate::effects::{library, map_by_name, Augmented, Effect, EffectSpec};
use crate::identify::{identify, IdentifyOptions};
use crate::model::Model;
use crate::neighbours::{neighbour_test, NeighbourTest};
use crate::params::ParameterSet;
use crate::report::{parameter_reports, ParameterReport};
use crate::runner::Runner;
use crate::stats::{f_sf, sign_test_p};

mod deletion;
mod noise;
use noise::NoiseFloor;
mod orders;
mod rivals;
use orders::after_selection;
use rivals::*;

#[derive(Debug, Clone, PartialEq)]
pub struct DiagnoseOptions {
    /// Cross-validation folds (by pose).
    pub folds: usize,
    pub max_effects: usize,
    pub bic_threshold: f64,
    pub p_threshold: f64,
    pub sign_threshold: f64,
    pub min_relative_gain: f64,
    /// Minimum [`StepEvidence::breadth`].
    pub min_breadth: f64,
    /// Significance of the unexplained-structure tests.
    pub unexplained_p: f64,
    /// CMM noise (mm per axis) when known; otherwise estimated from repeated cycles.
    pub cmm_noise_mm: Option<f64>,
    /// Restrict the candidates to these effect names (`transmission_phi1` covers all orders).
    pub only: Option<Vec<String>>,
    pub seed: u64,
    /// The instrument setups of the samples (`obs.setup` indexes them), when there are two
    /// or more: the cross-validation then holds out whole setups, and each held-out setup's
    /// base frame is re-registered on its own rows before its error counts, so an effect is
    /// kept only when it predicts a setup it was not fitted on.
    pub setups: Option<Vec<String>>,
    /// Another campaign an effect must also improve (`diagnose --validate`).
    pub validation: Option<Validation>,
}

/// Another campaign of the same robot, measured elsewhere: an effect is kept only when the
/// model with it, fitted here, also lowers the error there with only the base frame
/// re-registered (one frame per setup of that campaign).
#[derive(Debug, Clone, PartialEq)]
pub struct Validation {
    /// What the report calls it (a file name, a campaign).
    pub name: String,
    /// Its identification samples, one group per setup, each with `obs.setup` 0 so that
    /// its frame is the model's base frame, re-registered on that group alone.
    pub setups: Vec<Vec<Sample>>,
}

/// The validation campaign's errors before and after the effects (`validation` in JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationReport {
    pub file: String,
    pub poses: usize,
    /// The geometric model fitted here, base frame re-registered there.
    pub before: ErrorStats,
    /// The same with the effects kept.
    pub after: ErrorStats,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        DiagnoseOptions {
            folds: 5,
            max_effects: 6,
            bic_threshold: -10.0,
            p_threshold: 1e-4,
            sign_threshold: 0.2,
            min_relative_gain: 0.05,
            min_breadth: 0.15,
            unexplained_p: 1e-3,
            cmm_noise_mm: None,
            only: None,
            seed: 1,
            setups: None,
            validation: None,
        }
    }
}

/// Where a diagnosis' noise floor comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum NoiseFloorSource {
    /// Pure error of cycles of a pose that agree in every discrete covariate, residuals of
    /// the geometric model (no effect was added).
    #[serde(rename = "cycles")]
    Cycles,
    /// The same cycles, residuals of the model with the effects added.
    #[serde(rename = "residual")]
    Residual,
    /// `--cmm-noise-mm` (`cmm_noise_mm` of the job).
    #[serde(rename = "option")]
    Option,
    /// The rows' own uncertainties (`sx_mm`..`sz_mm`, e.g. a laser tracker's per-point
    /// std), when every identification row has them and no pose repeats.
    #[serde(rename = "file std")]
    FileStd,
    /// No repeated cycles and no stated noise: the nearest-neighbour test decides on
    /// structure ([`crate::neighbours`]).
    #[serde(rename = "neighbours")]
    Neighbours,
    /// No repeated cycles and no stated noise: the noise floor is unknown.
    #[default]
    #[serde(rename = "unknown")]
    Unknown,
}

/// Error blocks of one model state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct DiagnoseBlock {
    pub identification: ErrorStats,
    /// Cross-validated errors on the identification poses (each predicted by a fit without
    /// its fold).
    pub heldout: ErrorStats,
    pub reference: ReferenceAccuracy,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepEvidence {
    pub delta_bic: f64,
    pub p_value: f64,
    /// Sign test: poses (where the effect acts) that predict better held out.
    pub sign_p_value: f64,
    pub improved_poses: usize,
    pub active_poses: usize,
    pub heldout_gain: f64,
    /// Share of the held-out improvement left after dropping the 10 % of poses that gained
    /// most: near 1 for an effect that acts broadly, near 0 (or below) for one that fits a
    /// few poses.
    pub breadth: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    pub effect: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub orders: Option<Vec<u32>>,
    /// Parameters the step added.
    pub params: usize,
    pub heldout_rms_mm: f64,
    pub ident_rms_mm: f64,
    pub evidence: StepEvidence,
    /// Other configurations of the same effect (harmonic orders) that passed every test
    /// with at least 90 % of the chosen one's held-out gain: over a limited joint range
    /// neighbouring harmonics are nearly interchangeable, and this says so.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternatives: Vec<Alternative>,
    /// Another effect predicted the held-out poses as well, within the cross-validation's
    /// scatter: the data cannot tell the two apart here.
    #[serde(default)]
    pub ambiguous: bool,
    /// Those other effects, lowest held-out error first.
    #[serde(default)]
    pub rivals: Vec<Rival>,
    /// RMS error on the validation campaign with this step's effects, base frame
    /// re-registered, mm (`--validate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_rms_mm: Option<f64>,
}

/// An effect the step could not tell from the one it kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rival {
    pub effect: String,
    /// Its cross-validated RMS error, mm.
    pub heldout_rms_mm: f64,
    /// Whether it passed every acceptance test of the step itself; false also for a rival
    /// found by the swap check after the selection, which compares held-out errors only.
    pub passes: bool,
    /// A rival beside the effect kept rather than instead of it: added to the final model it
    /// predicts the held-out poses better, by less than the cross-validation's scatter, and
    /// it acts on a joint the kept effect moves, so the data cannot say whether it is there.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub alongside: bool,
}

impl Rival {
    /// How the text report, the CLI and the run report name it: `scale_phi1, beside it
    /// (0.0139 mm)`.
    pub fn label(&self) -> String {
        format!(
            "{}{} ({:.4} mm)",
            self.effect,
            if self.alongside { ", beside it" } else { "" },
            self.heldout_rms_mm
        )
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alternative {
    pub orders: Vec<u32>,
    pub heldout_gain: f64,
    pub delta_bic: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateReport {
    pub effect: String,
    pub applicable: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Best evidence seen for this candidate over the steps (lowest delta BIC).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best_delta_bic: Option<f64>,
    /// The full evidence of its best cross-validated trial, when it got that far.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub evidence: Option<StepEvidence>,
    pub added: bool,
}

/// A pose whose residual the noise does not explain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseResidual {
    pub pose: String,
    /// Its held-out (cross-validated) error, RMS over its cycles, mm.
    pub residual_mm: f64,
    /// Of the deletion statistic: its residual against its own covariance after the fit
    /// (`deletion.rs`), Bonferroni-corrected against `unexplained_p`.
    pub p_value: f64,
}

/// Residuals against a candidate's regressor, for the dashboard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvidencePoint {
    pub pose: String,
    pub x: f64,
    /// Residual (measured - model) of the model before / after the diagnosis, projected on
    /// the direction in which the effect moves the TCP at this pose, mm.
    pub before_mm: f64,
    pub after_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvidenceSeries {
    pub effect: String,
    pub regressor: String,
    pub points: Vec<EvidencePoint>,
}

/// Result of `paracal diagnose --json` (and of the server's `diagnose` job).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseReport {
    pub model: String,
    pub arm: String,
    /// Expected RMS position error of a perfect model, mm (null when no cycles repeat).
    pub noise_floor_mm: Option<f64>,
    /// CMM noise per axis used, mm, and where it came from.
    pub cmm_noise_mm: Option<f64>,
    pub noise_source: String,
    /// Where the noise floor comes from, as a key (`noise_source` says it in words).
    #[serde(default)]
    pub noise_floor_source: NoiseFloorSource,
    /// Whether neighbouring poses' held-out residuals agree ([`crate::neighbours`]); it
    /// decides `unexplained` when there is no noise floor.
    #[serde(default)]
    pub neighbour_test: Option<NeighbourTest>,
    /// How the held-out errors were made: `"pose"` folds, or `"setup"` (each setup held out
    /// in turn, its base frame re-registered on its own rows).
    #[serde(default)]
    pub folds_by: String,
    /// Number of folds.
    #[serde(default)]
    pub folds: usize,
    pub effects: Vec<String>,
    /// The effects with their configuration (harmonic orders, reference temperature).
    pub effect_specs: Vec<EffectSpec>,
    pub steps: Vec<Step>,
    pub candidates: Vec<CandidateReport>,
    pub unexplained: bool,
    pub unexplained_poses: Vec<PoseResidual>,
    /// p value of the overall chi-square test of the final residual against the noise floor.
    pub residual_p_value: Option<f64>,
    pub nominal: DiagnoseBlock,
    pub before: DiagnoseBlock,
    pub after: DiagnoseBlock,
    pub parameters: Vec<ParameterReport>,
    pub evidence: Vec<EvidenceSeries>,
    /// The validation campaign's errors (`--validate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<ValidationReport>,
    pub warnings: Vec<String>,
    pub elapsed_ms: f64,
}

impl DiagnoseReport {
    /// The calibration file of the diagnosed model (`paracal diagnose --out`): the effects
    /// added, with their configuration, and every parameter; `base` is the model the diagnosis
    /// ran on, so that a custom robot travels with the file.
    pub fn calibration_file(&self, base: &dyn Model) -> crate::report::CalibrationFile {
        crate::report::CalibrationFile {
            model: self.model.clone(),
            level: Some(2),
            effects: self
                .effect_specs
                .iter()
                .cloned()
                .map(crate::report::EffectEntry::Spec)
                .collect(),
            effect_specs: vec![],
            parameters: self.parameters.clone(),
            robot: crate::report::custom_robot(base),
        }
    }
}

/// The error of a diagnosis whose runner was cancelled.
pub const CANCELLED: &str = "the diagnosis was cancelled";

/// Fits the candidates `0..n` of a step through the runner, in candidate order; `None` for a
/// candidate that could not be fitted or was skipped by a cancel.
fn run_fits(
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

fn fit_options() -> IdentifyOptions {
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
fn fit(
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

/// Fold of each pose (by pose label), deterministic: poses in order of appearance, dealt
/// round-robin after a seeded shuffle.
fn pose_folds(poses: &[String], folds: usize, seed: u64) -> Vec<usize> {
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

struct Data<'a> {
    samples: &'a [Sample],
    poses: Vec<String>,
    /// Pose index of each sample.
    pose_of: Vec<usize>,
    fold_of_pose: Vec<usize>,
    folds: usize,
    /// With folds by setup: the frame parameters of each fold's setup, re-registered on
    /// the held-out rows ([`crate::setups::frames_of`]).
    frames: Option<Vec<Vec<String>>>,
}

/// Cross-validated squared error per pose and the held-out residual vectors per sample.
fn cross_validate(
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
fn reregister(cf: &CandidateFit, frame: &[String], rows: &[Sample]) -> Option<Vec<f64>> {
    let mut start = cf.params.clone();
    start.free.iter_mut().for_each(|f| *f = false);
    for n in frame {
        start.set_free(n, true).ok()?;
    }
    let id = identify(&cf.model, &start, rows, &fit_options()).ok()?;
    Some(id.params.si())
}

/// Errors (m) on the validation campaign of a fitted model, each setup's base frame
/// re-registered on its own rows first.
fn validation_errors(cf: &CandidateFit, v: &Validation) -> Option<Vec<f64>> {
    let frame = crate::setups::base_frame_parameters(&cf.model).ok()?;
    let mut out = Vec::new();
    for rows in &v.setups {
        let p = reregister(cf, &frame, rows)?;
        out.extend(
            rows.iter()
                .map(|s| (cf.model.position(&p, &s.obs) - s.measured).norm()),
        );
    }
    Some(out)
}

fn rms_of(e: &[f64]) -> f64 {
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}

fn bic(rss: f64, m: usize, k: usize) -> f64 {
    let m = m as f64;
    m * (rss / m).max(1e-300).ln() + k as f64 * m.ln()
}

fn block(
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

/// Runs the diagnosis on the identification samples (reference samples only for the ISO
/// report; replicates for the noise floor).
#[allow(clippy::too_many_arguments)]
pub fn diagnose(
    declared: &dyn Model,
    start: &ParameterSet,
    arm: &str,
    identification: &[Sample],
    reference: &[Sample],
    opts: &DiagnoseOptions,
    runner: &dyn Runner,
) -> Result<DiagnoseReport, String> {
    if identification.is_empty() {
        return Err("no identification poses".into());
    }
    let base_model = Augmented::new_on(declared, vec![])?;
    let joints = base_model.joint_names();
    let base_free: Vec<(String, bool)> = start
        .specs
        .iter()
        .zip(&start.free)
        .map(|(s, f)| (s.name.clone(), *f))
        .collect();
    let groups = group_by_pose(identification);
    let poses: Vec<String> = groups.iter().map(|(p, _)| p.clone()).collect();
    let pose_index: std::collections::HashMap<&str, usize> = poses
        .iter()
        .enumerate()
        .map(|(k, p)| (p.as_str(), k))
        .collect();
    let pose_of: Vec<usize> = identification
        .iter()
        .map(|s| pose_index.get(s.pose.as_str()).copied().unwrap_or(0))
        .collect();
    // Folds by setup when there are several: each pose's setup is its fold.
    let setup_frames = match &opts.setups {
        Some(labels) if labels.len() > 1 => Some(crate::setups::frames_of(&base_model, labels)?),
        _ => None,
    };
    let folds = match &setup_frames {
        Some(f) => f.len(),
        None => opts.folds.clamp(2, poses.len().max(2)),
    };
    if poses.len() < 2 * folds || poses.len() < 6 {
        return Err(format!(
            "{} identification poses: the diagnosis needs at least {} (cross-validation by pose)",
            poses.len(),
            (2 * folds).max(6)
        ));
    }
    let data = Data {
        samples: identification,
        poses: poses.clone(),
        pose_of,
        fold_of_pose: match &setup_frames {
            Some(_) => groups.iter().map(|(_, g)| g[0].obs.setup).collect(),
            None => pose_folds(&poses, folds, opts.seed),
        },
        folds,
        frames: setup_frames,
    };
    let m = 3 * identification.len();
    let mut warnings = Vec::new();

    // The geometric model alone.
    let mut current = fit(
        base_model,
        (&start.specs, &start.values),
        &base_free,
        identification,
    )
    .ok_or("the geometric model could not be fitted to the identification poses")?;
    let (cv0, cv_resid0) = cross_validate(&current, &base_free, &data)
        .ok_or("cross-validation of the geometric model failed")?;
    current.cv_pose_sq = Some(cv0);
    let before_params = current.params.si();
    let validation_before = match &opts.validation {
        Some(v) => Some(
            validation_errors(&current, v)
                .ok_or_else(|| format!("{}: the base frame could not be re-registered", v.name))?,
        ),
        None => None,
    };
    // The validation errors of the model as it stands, replaced by a step's when it is kept.
    let mut current_validation = validation_before.clone();
    let before_model = Augmented::new_on(declared, vec![])?;
    let before_cv_resid = cv_resid0.clone();
    let mut current_cv_resid = cv_resid0;

    // Noise floor (noise.rs).
    let enc = current.model.encoder_noise();
    let mut noise = NoiseFloor::initial(
        &current.model,
        &before_params,
        identification,
        reference,
        &enc,
        opts.cmm_noise_mm,
    );
    let floor_of = |sc: f64, model: &dyn Model, p: &[f64]| -> f64 {
        let mean_tr: f64 = identification
            .iter()
            .map(|s| 3.0 * sc * sc + noise::encoder_covariance(model, p, &s.obs, &enc).trace())
            .sum::<f64>()
            / identification.len() as f64;
        mean_tr.sqrt() * 1e3
    };
    let noise_floor_mm = noise
        .sigma_m
        .map(|sc| floor_of(sc, &current.model, &before_params));
    // Candidates.
    let lib: Vec<Effect> = library(current.model.base())
        .into_iter()
        .map(|e| match e {
            Effect::Thermal { .. } => {
                let temps: Vec<f64> = identification.iter().filter_map(|s| s.obs.temp_c).collect();
                let t0 = if temps.is_empty() {
                    20.0
                } else {
                    temps.iter().sum::<f64>() / temps.len() as f64
                };
                Effect::Thermal { t0_c: t0 }
            }
            other => other,
        })
        .collect();
    let mut reports: Vec<CandidateReport> = Vec::new();
    let mut applicable: Vec<Effect> = Vec::new();
    for e in &lib {
        let name = e.name(&joints);
        let restricted = opts.only.as_ref().is_some_and(|only| !only.contains(&name));
        let verdict = if restricted {
            Err("not requested".to_string())
        } else {
            e.applicable(declared.name(), identification)
        };
        if !reports.iter().any(|r| r.effect == name) {
            reports.push(CandidateReport {
                effect: name.clone(),
                applicable: verdict.is_ok(),
                reason: verdict.clone().err(),
                best_delta_bic: None,
                evidence: None,
                added: false,
            });
        }
        if verdict.is_ok() {
            applicable.push(e.clone());
        }
    }

    let mut steps = Vec::new();
    for _ in 0..opts.max_effects {
        let cur_effects = current.model.effects().to_vec();
        // Candidate model states for this step.
        let trials: Vec<Vec<Effect>> = applicable
            .iter()
            .filter_map(|cand| extend(&cur_effects, cand))
            .collect();
        if trials.is_empty() {
            break;
        }
        let cur_rss = current.rss;
        let cur_k = current.k;
        let cur_bic = bic(cur_rss, m, cur_k);
        let cur_cv: f64 = current
            .cv_pose_sq
            .as_ref()
            .map(|v| v.iter().sum())
            .unwrap_or(f64::INFINITY);
        let warm_specs = current.model.parameters().to_vec();
        let warm_vals = current.params.values.clone();
        let evaluate = |i: usize| -> Option<CandidateFit> {
            let model = Augmented::new_on(declared, trials[i].clone()).ok()?;
            let mut cf = fit(model, (&warm_specs, &warm_vals), &base_free, identification)?;
            // Screen by BIC before paying for the cross-validation.
            if bic(cf.rss, m, cf.k) - cur_bic < opts.bic_threshold {
                if let Some((per_pose, resid)) = cross_validate(&cf, &base_free, &data) {
                    cf.cv_pose_sq = Some(per_pose);
                    cf.cv_resid = Some(resid);
                }
            }
            Some(cf)
        };
        let fits = run_fits(runner, trials.len(), &evaluate);
        if runner.cancelled() {
            return Err(CANCELLED.into());
        }
        let mut best: Option<(usize, f64, StepEvidence)> = None;
        let mut passing: Vec<(usize, f64, f64)> = Vec::new();
        let mut passing_evidence: Vec<(usize, StepEvidence)> = Vec::new();
        let mut validation_of: Vec<(usize, Vec<f64>)> = Vec::new();
        for (i, cf) in fits.iter().enumerate() {
            let Some(cf) = cf else { continue };
            let added = added_effect_name(&cur_effects, &trials[i], &joints);
            let dbic = bic(cf.rss, m, cf.k) - cur_bic;
            if let Some(r) = reports.iter_mut().find(|r| r.effect == added) {
                r.best_delta_bic = Some(r.best_delta_bic.map_or(dbic, |b: f64| b.min(dbic)));
            }
            let Some(cv) = &cf.cv_pose_sq else { continue };
            let dk = cf.k.saturating_sub(cur_k).max(1);
            let dof = m.saturating_sub(cf.k).max(1);
            let fstat = ((cur_rss - cf.rss) / dk as f64) / (cf.rss / dof as f64).max(1e-300);
            let p_value = f_sf(fstat, dk as f64, dof as f64);
            let cv_sum: f64 = cv.iter().sum();
            let gain = 1.0 - (cv_sum / cur_cv).sqrt();
            // Poses where the effect acts: its displacement above 10 % of its largest.
            let act = effect_activity(cf, &trials[i], &cur_effects, identification, &data);
            let max_act = act.iter().cloned().fold(0.0, f64::max);
            let cur_pose = current.cv_pose_sq.as_ref().expect("current has cv");
            // A pose where the effect moves the TCP by less than the noise cannot be
            // expected to improve; the breadth test counts the others.
            let floor = noise_floor_mm.map(|n| n * 1e-3).unwrap_or(0.0);
            let threshold = (0.1 * max_act).max(floor.min(0.5 * max_act));
            let active: Vec<usize> = (0..poses.len()).filter(|&k| act[k] > threshold).collect();
            let improved = active.iter().filter(|&&k| cv[k] < cur_pose[k]).count();
            let sign_p = sign_test_p(improved, active.len());
            let breadth = breadth(cur_pose, cv);
            let ev = StepEvidence {
                delta_bic: dbic,
                p_value,
                sign_p_value: sign_p,
                improved_poses: improved,
                active_poses: active.len(),
                heldout_gain: gain,
                breadth,
            };
            if let Some(r) = reports.iter_mut().find(|r| r.effect == added) {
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
                && breadth > opts.min_breadth
                && sign_p < opts.sign_threshold;
            // With a validation campaign the effect must also lower the error there.
            if let (true, Some(v), Some(now)) = (passes, &opts.validation, &current_validation) {
                passes = match validation_errors(cf, v) {
                    Some(there) => {
                        let better = rms_of(&there) < rms_of(now);
                        validation_of.push((i, there));
                        better
                    }
                    None => false,
                };
            }
            if passes {
                passing.push((i, gain, dbic));
                passing_evidence.push((i, ev.clone()));
            }
            if passes && best.as_ref().is_none_or(|(_, g, _)| gain > *g) {
                best = Some((i, gain, ev));
            }
        }
        let Some((i, _, ev)) = best else {
            if let Some(cur_pose) = current.cv_pose_sq.as_deref() {
                alongside_rivals(
                    &mut steps,
                    &fits,
                    &trials,
                    &cur_effects,
                    cur_pose,
                    &joints,
                    identification.len(),
                );
            }
            break;
        };
        let best_index = i;
        // Rivals: other effects whose held-out error the best one does not beat by more than
        // the cross-validation's own scatter. Over a joint's range `scale_phi1`, `gravity` and
        // a low harmonic of phi1 can have nearly the same shape; the report says so.
        let chosen_name = added_effect_name(&cur_effects, &trials[i], &joints);
        let best_cv = fits[i]
            .as_ref()
            .and_then(|f| f.cv_pose_sq.as_deref())
            .ok_or("cross-validation failed")?;
        let mut rivals: Vec<Rival> = Vec::new();
        for (j, cf) in fits.iter().enumerate() {
            let Some(cv) = cf.as_ref().and_then(|f| f.cv_pose_sq.as_ref()) else {
                continue;
            };
            let name = added_effect_name(&cur_effects, &trials[j], &joints);
            if j == i || name == chosen_name || rivals.iter().any(|r| r.effect == name) {
                continue;
            }
            if within_cv_noise(cv, best_cv) {
                rivals.push(Rival {
                    effect: name,
                    heldout_rms_mm: cv_rms_mm(cv.iter().sum(), identification.len()),
                    passes: passing.iter().any(|(k, _, _)| *k == j),
                    alongside: false,
                });
            }
        }
        sort_rivals(&mut rivals);
        // Which rival to keep is the data's choice. The cross-validation cannot tell them
        // apart, so the fit to all the data decides: among the best and the rivals that pass
        // every test, the lowest BIC. Preferring the physically richer effect instead
        // (gravity over an encoder gain error of phi1) was tried on the matrix of
        // docs/diagnosis-matrix.md (795 cases) and measured worse: 31 failing cases turned
        // right without it, 14 right ones wrong. The rivals are reported either way.
        let i = passing
            .iter()
            .filter(|(j, _, _)| {
                *j == i
                    || fits[*j]
                        .as_ref()
                        .and_then(|f| f.cv_pose_sq.as_ref())
                        .is_some_and(|cv| within_cv_noise(cv, best_cv))
            })
            .min_by(|a, b| a.2.total_cmp(&b.2))
            .map_or(i, |(j, _, _)| *j);
        let ev = match passing_evidence.iter().find(|(j, _)| *j == i) {
            Some((_, e)) => e.clone(),
            None => ev,
        };
        if i != best_index {
            // The effect kept is no longer a rival; the one with the best held-out error is.
            let kept = added_effect_name(&cur_effects, &trials[i], &joints);
            rivals.retain(|r| r.effect != kept);
            if let Some(cv) = fits[best_index]
                .as_ref()
                .and_then(|f| f.cv_pose_sq.as_ref())
            {
                rivals.push(Rival {
                    effect: chosen_name.clone(),
                    heldout_rms_mm: cv_rms_mm(cv.iter().sum(), identification.len()),
                    passes: true,
                    alongside: false,
                });
            }
            sort_rivals(&mut rivals);
        }
        let mut chosen = fits.into_iter().nth(i).flatten().expect("best exists");
        // The candidate passed, so its cross-validation was done during the evaluation.
        let cv_resid = chosen.cv_resid.take().ok_or("cross-validation failed")?;
        let added = added_effect_name(&cur_effects, &trials[i], &joints);
        let orders_of = |t: &[Effect]| match t.iter().find(|e| e.name(&joints) == added) {
            Some(Effect::Transmission { orders, .. }) => Some(orders.clone()),
            _ => None,
        };
        let orders = orders_of(&trials[i]);
        let best_gain = ev.heldout_gain;
        let alternatives: Vec<Alternative> = passing
            .iter()
            .filter(|(j, g, _)| {
                *j != i
                    && *g >= 0.9 * best_gain
                    && added_effect_name(&cur_effects, &trials[*j], &joints) == added
            })
            .filter_map(|(j, g, d)| {
                orders_of(&trials[*j]).map(|o| Alternative {
                    orders: o,
                    heldout_gain: *g,
                    delta_bic: *d,
                })
            })
            .collect();
        if let Some(r) = reports.iter_mut().find(|r| r.effect == added) {
            r.added = true;
        }
        let heldout_rms_mm = cv_rms_mm(
            cv_resid.iter().map(|e| e.norm_squared()).sum(),
            cv_resid.len(),
        );
        steps.push(Step {
            effect: added,
            orders,
            params: chosen.k.saturating_sub(current.k),
            heldout_rms_mm,
            ident_rms_mm: (chosen.rss / identification.len() as f64).sqrt() * 1e3,
            evidence: ev,
            alternatives,
            ambiguous: !rivals.is_empty(),
            rivals,
            validation_rms_mm: validation_of
                .iter()
                .find(|(j, _)| *j == i)
                .map(|(_, e)| rms_of(e) * 1e3),
        });
        if let Some(pos) = validation_of.iter().position(|(j, _)| *j == i) {
            current_validation = Some(validation_of.swap_remove(pos).1);
        }
        current = chosen;
        current_cv_resid = cv_resid;
    }
    after_selection(
        &mut steps,
        &mut current,
        &mut current_cv_resid,
        &mut current_validation,
        &applicable,
        declared,
        &base_free,
        &data,
        opts,
        runner,
    );
    // A gain error adopted there is an effect added.
    let kept: Vec<String> = current
        .model
        .effects()
        .iter()
        .map(|e| e.name(&joints))
        .collect();
    for r in reports.iter_mut() {
        r.added = kept.contains(&r.effect);
    }
    swap_rivals(
        &mut steps,
        &current,
        &applicable,
        declared,
        &base_free,
        &data,
        runner,
    );
    // The refits after the selection skip their candidates once cancelled: their verdicts
    // would be those of missing fits.
    if runner.cancelled() {
        return Err(CANCELLED.into());
    }

    let p_final = current.params.si();
    // Pure error again, from the residuals of the model with the effects added: what drift
    // or heat moved between the cycles of a group is no longer counted as noise. The
    // model's parameters for this are fitted to every sample, the reference cycles included:
    // effect parameters fitted on the identification poses alone leave an error that grows
    // over the later reference cycles (a drift rate extrapolated over hours), and that error
    // is not noise either. This fit serves the noise estimate only.
    if !steps.is_empty() && noise.source == NoiseFloorSource::Cycles {
        let mut all: Vec<Sample> = identification.to_vec();
        all.extend_from_slice(reference);
        let refit = fit(
            current.model.rebuild(current.model.effects().to_vec())?,
            (current.model.parameters(), &current.params.values),
            &base_free,
            &all,
        );
        match &refit {
            Some(f) => noise.re_estimate(&f.model, &f.params.si(), &all, &enc),
            None => noise.re_estimate(&current.model, &p_final, &all, &enc),
        }
    }
    let noise_floor_mm = noise
        .sigma_m
        .map(|sc| floor_of(sc, &current.model, &p_final));

    // Replicate-free evidence: do neighbouring poses' held-out residuals agree?
    let neighbour = {
        let mut joints_of_pose: Vec<Vec<f64>> = vec![Vec::new(); poses.len()];
        let mut mean_resid = vec![Vector3::zeros(); poses.len()];
        let mut count = vec![0usize; poses.len()];
        for (i, s) in identification.iter().enumerate() {
            let k = data.pose_of[i];
            if joints_of_pose[k].is_empty() {
                joints_of_pose[k] = s.obs.joints.clone();
            }
            mean_resid[k] += current_cv_resid[i];
            count[k] += 1;
        }
        for (r, c) in mean_resid.iter_mut().zip(&count) {
            *r /= (*c).max(1) as f64;
        }
        neighbour_test(&joints_of_pose, &mean_resid, opts.seed)
    };

    // Unexplained structure: the final residual against the noise floor (deletion.rs).
    let mut unexplained = false;
    let mut unexplained_poses = Vec::new();
    let mut residual_p_value = None;
    if let Some(sc) = noise.sigma_m {
        let left = deletion::structure_left(
            &current,
            &p_final,
            identification,
            &data,
            &current_cv_resid,
            &|s: &Sample| {
                Matrix3::identity() * (sc * sc)
                    + noise::encoder_covariance(&current.model, &p_final, &s.obs, &enc)
            },
            noise.dof,
            opts.unexplained_p,
        );
        residual_p_value = Some(left.p_value);
        unexplained = left.p_value < opts.unexplained_p || !left.poses.is_empty();
        unexplained_poses = left.poses;
        if unexplained {
            warnings.push(format!(
                "the residual stays above the noise floor (p = {:.1e}) and no candidate \
                 effect explains it; look at the listed poses",
                left.p_value
            ));
        }
    }
    if noise.sigma_m.is_none() {
        if let Some(t) = &neighbour {
            // No noise floor: the neighbours decide, and the nugget bounds the noise.
            noise.source = NoiseFloorSource::Neighbours;
            noise.text = format!(
                "no repeated cycles and no stated noise: nearest neighbours in joint space \
                 ({} poses, {:.1} deg apart on average) decide on structure; the noise per \
                 axis is at most {:.4} mm",
                t.poses, t.mean_distance_deg, t.noise_bound_mm
            );
            unexplained = t.p_value < opts.unexplained_p;
            if unexplained {
                warnings.push(format!(
                    "neighbouring poses err alike (residual correlation {:.2}, p = {:.1e}): \
                     structure remains that no candidate effect explains",
                    t.correlation, t.p_value
                ));
            }
        } else {
            warnings.push(
                "no repeated cycles: the noise floor is unknown, so unexplained structure \
                 cannot be judged; measure some poses several times or give the CMM noise"
                    .into(),
            );
        }
    }

    // Evidence series: residual against each applicable candidate's regressor.
    let evidence = evidence_series(
        &applicable,
        &joints,
        &before_model,
        &before_params,
        &current.model,
        &p_final,
        identification,
    );

    let nominal_model = Augmented::new_on(declared, vec![])?;
    let nominal_p = start.si();
    let nominal_resid: Vec<Vector3<f64>> = identification
        .iter()
        .map(|s| s.measured - nominal_model.position(&nominal_p, &s.obs))
        .collect();
    let effects: Vec<String> = current
        .model
        .effects()
        .iter()
        .map(|e| e.name(&joints))
        .collect();
    Ok(DiagnoseReport {
        model: declared.name().to_string(),
        arm: arm.to_string(),
        noise_floor_mm,
        cmm_noise_mm: noise.sigma_m.map(|s| s * 1e3),
        noise_source: noise.text,
        noise_floor_source: noise.source,
        neighbour_test: neighbour,
        folds_by: if data.frames.is_some() {
            "setup"
        } else {
            "pose"
        }
        .into(),
        folds: data.folds,
        effect_specs: current.model.effect_specs(),
        effects,
        steps,
        candidates: reports,
        unexplained,
        unexplained_poses,
        residual_p_value,
        nominal: block(
            &nominal_model,
            &nominal_p,
            identification,
            &nominal_resid,
            reference,
        ),
        before: block(
            &before_model,
            &before_params,
            identification,
            &before_cv_resid,
            reference,
        ),
        after: block(
            &current.model,
            &p_final,
            identification,
            &current_cv_resid,
            reference,
        ),
        parameters: parameter_reports(&current.params, None),
        evidence,
        validation: match (&opts.validation, validation_before) {
            (Some(v), Some(before)) => {
                let after = current_validation.unwrap_or_else(|| before.clone());
                let mm = |e: &[f64]| e.iter().map(|x| x * 1e3).collect::<Vec<f64>>();
                Some(ValidationReport {
                    file: v.name.clone(),
                    poses: v.setups.iter().map(|g| group_by_pose(g).len()).sum(),
                    before: ErrorStats::from_errors_mm(&mm(&before)),
                    after: ErrorStats::from_errors_mm(&mm(&after)),
                })
            }
            _ => None,
        },
        warnings,
        elapsed_ms: 0.0,
    })
}

/// The effect list with `cand` added, or `None` when it is already there. A transmission
/// order on a joint that already has a transmission effect joins that effect.
fn extend(current: &[Effect], cand: &Effect) -> Option<Vec<Effect>> {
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

fn added_effect_name(current: &[Effect], trial: &[Effect], joints: &[String]) -> String {
    for e in trial {
        let name = e.name(joints);
        match current.iter().find(|c| c.name(joints) == name) {
            None => return name,
            Some(c) if c != e => return name,
            _ => {}
        }
    }
    "none".into()
}

/// How much the added effect moves the TCP at each pose (mean over its samples, m): the
/// fitted model against the same model with the added effect's new parameters at zero.
fn effect_activity(
    cf: &CandidateFit,
    trial: &[Effect],
    current: &[Effect],
    samples: &[Sample],
    data: &Data,
) -> Vec<f64> {
    let p = cf.params.si();
    let mut p0 = p.clone();
    let specs = cf.model.parameters();
    let joints = cf.model.joint_names();
    let added = added_effect_name(current, trial, &joints);
    let cur_model_names: Vec<String> = cf
        .model
        .rebuild(current.to_vec())
        .map(|m| m.parameters().iter().map(|s| s.name.clone()).collect())
        .unwrap_or_default();
    let parallelogram = added == "parallelogram";
    for (i, s) in specs.iter().enumerate() {
        let new = !cur_model_names.contains(&s.name);
        if new && (parallelogram || s.name.starts_with(&format!("{added}."))) {
            p0[i] = 0.0;
        }
    }
    // The part of the displacement the parameters already in the model cannot take up:
    // a drift's mean offset is the base frame's, an encoder gain's mean is a joint offset.
    // Counting that part as activity would send the sign test to the poses where the effect
    // is largest in absolute terms (the last ones of a drift) instead of where it changes
    // the prediction.
    let cols: Vec<usize> = specs
        .iter()
        .enumerate()
        .filter(|(i, sp)| cf.params.free[*i] && cur_model_names.contains(&sp.name))
        .map(|(i, _)| i)
        .collect();
    let n = samples.len();
    let mut disp = nalgebra::DVector::<f64>::zeros(3 * n);
    let mut x = nalgebra::DMatrix::<f64>::zeros(3 * n, cols.len());
    for (i, s) in samples.iter().enumerate() {
        let d = cf.model.position(&p, &s.obs) - cf.model.position(&p0, &s.obs);
        disp.fixed_rows_mut::<3>(3 * i).copy_from(&d);
        if !cols.is_empty() {
            let (_, j) = cf.model.position_jacobian(&p0, &s.obs, &cols);
            x.view_mut((3 * i, 0), (3, cols.len())).copy_from(&j);
        }
    }
    if !cols.is_empty() {
        // Columns scaled to unit norm so the SVD's tolerance is relative.
        let norms: Vec<f64> = (0..cols.len())
            .map(|c| x.column(c).norm().max(1e-300))
            .collect();
        for (c, nrm) in norms.iter().enumerate() {
            x.column_mut(c).scale_mut(1.0 / nrm);
        }
        if let Ok(coef) = x.clone().svd(true, true).solve(&disp, 1e-10) {
            disp -= &x * coef;
        }
    }
    let mut act = vec![0.0; data.poses.len()];
    let mut cnt = vec![0usize; data.poses.len()];
    for i in 0..n {
        act[data.pose_of[i]] += disp.fixed_rows::<3>(3 * i).norm();
        cnt[data.pose_of[i]] += 1;
    }
    act.iter()
        .zip(cnt)
        .map(|(a, c)| a / c.max(1) as f64)
        .collect()
}

fn regressor(e: &Effect, joints: &[String], s: &Sample) -> (String, f64) {
    let q = &s.obs.joints;
    match e {
        Effect::Gravity => (
            "cos(phi1) (gravity torque shape)".into(),
            q.get(1).map(|x| x.cos()).unwrap_or(0.0),
        ),
        Effect::Payload => ("payload_kg".into(), s.obs.payload_kg.unwrap_or(0.0)),
        Effect::Parallelogram => ("phi1 - phi4 (deg)".into(), (q[1] - q[2]).to_degrees()),
        Effect::Transmission { joint, .. } | Effect::Scale { joint } => {
            (format!("{}_deg", joints[*joint]), q[*joint].to_degrees())
        }
        Effect::Backlash { joint } => (
            format!("dir_{}", joints[*joint]),
            s.obs.dir.get(*joint).cloned().flatten().unwrap_or(0) as f64,
        ),
        Effect::Drift => ("t_s".into(), s.obs.t_s.unwrap_or(0.0)),
        Effect::Thermal { .. } => ("temp_c".into(), s.obs.temp_c.unwrap_or(0.0)),
        // The shoulder's share of the gravity torque, the largest for an upright arm.
        Effect::JointGravity | Effect::JointGravityMasses => (
            format!(
                "cos({}) (shoulder gravity torque shape)",
                joints.get(1).map(String::as_str).unwrap_or("q2")
            ),
            q.get(1).map(|x| x.cos()).unwrap_or(0.0),
        ),
    }
}

#[allow(clippy::too_many_arguments)]
fn evidence_series(
    candidates: &[Effect],
    joints: &[String],
    before: &Augmented,
    pb: &[f64],
    after: &dyn Model,
    pa: &[f64],
    samples: &[Sample],
) -> Vec<EvidenceSeries> {
    let mut out: Vec<EvidenceSeries> = Vec::new();
    for e in candidates {
        let name = e.name(joints);
        if out.iter().any(|s| s.effect == name) {
            continue;
        }
        // Direction in which the effect moves the TCP: its Jacobian column(s) on a unit
        // parameter, from a model that has just this effect.
        let Ok(probe) = before.rebuild(vec![e.clone()]) else {
            continue;
        };
        let nb = probe.base_parameter_count();
        let pp: Vec<f64> = {
            let mut v = map_by_name(before.parameters(), pb, probe.parameters());
            v.truncate(probe.parameters().len());
            v
        };
        let cols: Vec<usize> = (nb..probe.parameters().len()).collect();
        let mut points = Vec::new();
        for s in samples {
            let (_, j) = probe.position_jacobian(&pp, &s.obs, &cols);
            let dir = if j.ncols() > 0 {
                let c = j.column(0).into_owned();
                let n = c.norm();
                if n > 0.0 {
                    c / n
                } else {
                    Vector3::z()
                }
            } else {
                Vector3::z()
            };
            let rb = s.measured - before.position(pb, &s.obs);
            let ra = s.measured - after.position(pa, &s.obs);
            let (_, x) = regressor(e, joints, s);
            points.push(EvidencePoint {
                pose: s.pose.clone(),
                x,
                before_mm: rb.dot(&dir) * 1e3,
                after_mm: ra.dot(&dir) * 1e3,
            });
        }
        let label = samples
            .first()
            .map(|s| regressor(e, joints, s).0)
            .unwrap_or_default();
        out.push(EvidenceSeries {
            effect: name,
            regressor: label,
            points,
        });
    }
    out
}
