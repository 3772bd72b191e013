//! Diagnosis: find what the model lacks, add it, and report the error before and after.
//!
//! 1. The noise floor comes from the data: the scatter of repeated cycles of a pose measured
//!    in one condition (pure error: same approach directions and payload,
//!    [`crate::identify::replicate_groups`]), estimated by maximum likelihood with the
//!    encoder noise carried through the joint Jacobian known ([`noise`]); once effects are
//!    added it is estimated again from the residuals of the model with them, with the cycles
//!    of other conditions pooled when the model explains what changes between them
//!    (`noise_floor_source`: `cycles`, `residual`, `option`, `file std`, `neighbours`).
//!    When step 3 leaves nothing unexplained, the lack of fit of the model kept is pooled
//!    with it for the floor reported (Draper and Smith 2.1).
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
//!    When no candidate passes and the tests of step 3 (against the noise floor the
//!    selection started from) still find structure, a candidate that fails only the breadth
//!    or sign test is kept when the model with it leaves nothing unexplained
//!    (`select::closing_singles`); else the best few that lower the BIC and pass the F test
//!    are tried two at a time under every test, and a pair is kept only when it leaves
//!    nothing unexplained (`select::pair_step`, `together_with` on its two steps). Such
//!    steps have `closes: true`.
//!
//!    When the selection stops, each effect kept is taken out or replaced in turn by a
//!    candidate of no more parameters; a model that fits better by the step's BIC bar and
//!    predicts the held-out poses better takes its place, and the selection goes on
//!    ([`exchange`], the report's `exchanges`).
//!
//!    Candidates within the cross-validation's scatter of the one kept are its `rivals`
//!    (the step is `ambiguous`); a swap check after the selection adds what could replace an
//!    effect kept.
//! 3. What remains is compared with the noise floor, overall and per pose (Bonferroni, each
//!    pose by its deletion statistic, [`deletion`]): the lack-of-fit F test against the pure
//!    error, or the chi-square for a stated noise; without either, the nearest-neighbour
//!    test of [`crate::neighbours`]. Structure no candidate explains is reported as
//!    `unexplained`. The encoder noise those tests assume is first tested on the cycles of
//!    the model kept, and scaled down when they refute it ([`encoder`]). The report's
//!    `evidence` series show each candidate's trend before and after ([`evidence`]).
//! 4. The reference poses, which chose nothing, judge the model kept ([`reference`]): their
//!    deviations (the AP's vectors) against what its parameters' uncertainty and the noise
//!    allow, a chi-square; the report gives the p value and the AP a right model gives
//!    (`expected_ap_mm`), and below [`reference::REFERENCE_P`] the structure is
//!    `unexplained`.
//! 5. When something is left unexplained on a serial robot whose file gives no `gravity`,
//!    `joint_gravity` (with `joint_payload` where the payload varies) is fitted with gravity
//!    along x, y and z of the measurement frame; x or y fitting clearly better than z is
//!    named in a warning ([`mount`]).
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
mod encoder;
mod evidence;
mod exchange;
mod fit;
mod mount;
mod noise;
mod orders;
mod reference;
mod report;
mod rivals;
mod select;
use evidence::evidence_series;
use fit::*;
use noise::NoiseFloor;
use orders::after_selection;
pub use report::*;
use rivals::*;
use select::extend;

/// The error of a diagnosis whose runner was cancelled.
pub const CANCELLED: &str = "the diagnosis was cancelled";

/// What every phase of the diagnosis shares: its inputs and the folds.
struct Context<'a> {
    declared: &'a dyn Model,
    identification: &'a [Sample],
    reference: &'a [Sample],
    opts: &'a DiagnoseOptions,
    runner: &'a dyn Runner,
    /// Free flags of the declared model's parameters, by name.
    base_free: Vec<(String, bool)>,
    joints: Vec<String>,
    data: Data<'a>,
    /// Scalar residuals, three per sample (the BIC's m).
    m: usize,
    /// The encoder noise per joint (rad) that every noise test carries through the joint
    /// Jacobian: stated, the model's, or the model's scaled to what the cycles support
    /// ([`encoder::settle`]).
    enc: Vec<f64>,
    /// Where `enc` comes from.
    enc_source: EncoderNoiseSource,
}

impl<'a> Context<'a> {
    /// The poses, their folds (by setup when there are several, else seeded by pose) and
    /// the free flags; an error when there are too few poses to cross-validate.
    fn new(
        declared: &'a dyn Model,
        start: &ParameterSet,
        identification: &'a [Sample],
        reference: &'a [Sample],
        opts: &'a DiagnoseOptions,
        runner: &'a dyn Runner,
    ) -> Result<Self, String> {
        if identification.is_empty() {
            return Err("no identification poses".into());
        }
        let base_model = Augmented::new_on(declared, vec![])?;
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
            Some(labels) if labels.len() > 1 => {
                Some(crate::setups::frames_of(&base_model, labels)?)
            }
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
        let fold_of_pose = match &setup_frames {
            Some(_) => groups.iter().map(|(_, g)| g[0].obs.setup).collect(),
            None => pose_folds(&poses, folds, opts.seed),
        };
        Ok(Context {
            declared,
            identification,
            reference,
            opts,
            runner,
            base_free,
            joints: base_model.joint_names(),
            data: Data {
                samples: identification,
                poses,
                pose_of,
                fold_of_pose,
                folds,
                frames: setup_frames,
            },
            m: 3 * identification.len(),
            enc: match &opts.encoder_noise_deg {
                Some(deg) => deg.iter().map(|d| d.to_radians()).collect(),
                None => base_model.encoder_noise(),
            },
            enc_source: match opts.encoder_noise_deg {
                Some(_) => EncoderNoiseSource::Option,
                None => EncoderNoiseSource::Model,
            },
        })
    }

    /// The identification samples followed by the reference samples.
    fn every_sample(&self) -> Vec<Sample> {
        let mut all = self.identification.to_vec();
        all.extend_from_slice(self.reference);
        all
    }

    /// The noise floor (mm): the RMS of the CMM noise `sc` per axis and the encoders' share
    /// carried to the TCP, over the identification poses.
    fn floor_mm(&self, sc: f64, model: &dyn Model, p: &[f64]) -> f64 {
        let mean_tr: f64 = self
            .identification
            .iter()
            .map(|s| 3.0 * sc * sc + noise::encoder_covariance(model, p, &s.obs, &self.enc).trace())
            .sum::<f64>()
            / self.identification.len() as f64;
        mean_tr.sqrt() * 1e3
    }

    /// The library's effects with the reference temperature set from the campaign, those
    /// that apply (and were asked for), and a report line for each.
    fn candidates(&self, base: &dyn Model) -> (Vec<CandidateReport>, Vec<Effect>) {
        let lib: Vec<Effect> = library(base)
            .into_iter()
            .map(|e| match e {
                Effect::Thermal { .. } => {
                    let temps: Vec<f64> = self
                        .identification
                        .iter()
                        .filter_map(|s| s.obs.temp_c)
                        .collect();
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
            let name = e.name(&self.joints);
            let restricted = self
                .opts
                .only
                .as_ref()
                .is_some_and(|only| !only.contains(&name));
            let verdict = if restricted {
                Err("not requested".to_string())
            } else {
                e.applicable(self.declared.name(), self.identification)
            };
            if !reports.iter().any(|r| r.effect == name) {
                reports.push(CandidateReport {
                    effect: name.clone(),
                    applicable: verdict.is_ok(),
                    reason: verdict.clone().err(),
                    best_delta_bic: None,
                    evidence: None,
                    added: false,
                    refused_by_validation: false,
                });
            }
            if verdict.is_ok() {
                applicable.push(e.clone());
            }
        }
        (reports, applicable)
    }
}

/// The model as the selection stands.
struct Selection {
    current: CandidateFit,
    /// Held-out residual of each identification sample under `current`.
    cv_resid: Vec<Vector3<f64>>,
    /// Errors on the validation campaign under `current` (m), with `--validate`.
    validation: Option<Vec<f64>>,
    steps: Vec<Step>,
    /// Effects taken out after the forward selection (exchange.rs).
    exchanges: Vec<Exchange>,
    reports: Vec<CandidateReport>,
    /// Candidates that passed every test of some step, kept or not
    /// ([`rivals::taken_up_rivals`]).
    passed: Vec<String>,
}

/// The geometric model alone, as fitted before any effect: the report's `before`.
struct Before {
    model: Augmented,
    params: Vec<f64>,
    cv_resid: Vec<Vector3<f64>>,
    validation: Option<Vec<f64>>,
}

/// What the tests of the remaining structure decided.
struct Verdict {
    unexplained: bool,
    poses: Vec<PoseResidual>,
    residual_p_value: Option<f64>,
    cycle_trend: Option<noise::CycleTrend>,
    reference: Option<reference::ReferenceTest>,
    neighbour: Option<NeighbourTest>,
    warnings: Vec<String>,
}

/// How many times the noise floor a same-setup validation campaign's error must exceed
/// before the report asks whether its frame is really this campaign's. On an outside
/// simulator's campaign with a transmission error of phi1 (sixteenth session) the geometric
/// model fitted there left its same-setup validation campaign at 2.3 times the floor, and
/// the same validation campaign moved by 2 mm at 126 times: 10 times is a frame, not a
/// model.
const VALIDATION_FRAME_RATIO: f64 = 10.0;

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
    let mut ctx = Context::new(declared, start, identification, reference, opts, runner)?;
    let (current, before) = fit_geometry(&ctx, start)?;

    // Noise floor (noise.rs). The selection judges with the encoder noise assumed; the
    // cycles test it once the model is chosen (below).
    let enc = ctx.enc.clone();
    let mut noise = NoiseFloor::initial(
        &current.model,
        &before.params,
        identification,
        reference,
        &enc,
        opts.cmm_noise_mm,
    );
    let noise_floor_mm = noise
        .sigma_m
        .map(|sc| ctx.floor_mm(sc, &current.model, &before.params));

    // Forward selection (select.rs), then the orders and gain errors again (orders.rs)
    // and the swap check of the rivals (rivals.rs).
    let (reports, applicable) = ctx.candidates(current.model.base());
    let mut sel = Selection {
        current,
        cv_resid: before.cv_resid.clone(),
        validation: before.validation.clone(),
        steps: Vec::new(),
        exchanges: Vec::new(),
        passed: Vec::new(),
        reports,
    };
    // Each step adds one effect, a pair step two. After the selection and the checks of
    // the orders and gain errors, an effect that a model without it (or with another in its
    // place) beats is taken out, and the selection goes on (exchange.rs); every exchange
    // lowers the BIC, so the rounds end, and `exchange::MAX_ROUNDS` bounds them.
    for round in 0.. {
        while sel.steps.len() < opts.max_effects {
            let budget = opts.max_effects - sel.steps.len();
            if !select::forward_step(&ctx, &applicable, &noise, noise_floor_mm, budget, &mut sel)? {
                break;
            }
        }
        after_selection(
            &mut sel.steps,
            &mut sel.current,
            &mut sel.cv_resid,
            &mut sel.validation,
            &applicable,
            declared,
            &ctx.base_free,
            &ctx.data,
            opts,
            runner,
        );
        if round >= exchange::MAX_ROUNDS || !exchange::exchange(&ctx, &applicable, &mut sel) {
            break;
        }
    }
    // A gain error adopted there is an effect added.
    let kept: Vec<String> = sel
        .current
        .model
        .effects()
        .iter()
        .map(|e| e.name(&ctx.joints))
        .collect();
    for r in sel.reports.iter_mut() {
        r.added = kept.contains(&r.effect);
    }
    drop_kept_rivals(&mut sel.steps, &kept);
    swap_rivals(
        &mut sel.steps,
        &sel.current,
        &applicable,
        declared,
        &ctx.base_free,
        &ctx.data,
        runner,
    );
    // The refits after the selection skip their candidates once cancelled: their verdicts
    // would be those of missing fits.
    if runner.cancelled() {
        return Err(CANCELLED.into());
    }

    let p_final = sel.current.params.si();
    // The encoder noise assumed, tested on the cycles of the model chosen (encoder.rs).
    let encoder_warning = encoder::settle(&mut ctx, &sel.current.model, &p_final, &mut noise);
    let enc = ctx.enc.clone();
    let mut over_all = None;
    if !sel.steps.is_empty() && noise.source == NoiseFloorSource::Cycles {
        over_all = re_estimate_noise(&ctx, &sel.current, &mut noise, &enc)?;
    }
    // The cycles' creep is judged with the effects' parameters fitted to every sample, as
    // the noise was (`re_estimate_noise`): a drift rate from the identification poses
    // alone, extrapolated over the hours of the reference cycles, would creep itself.
    let timed = match &over_all {
        Some(f) => (&f.model, f.params.si()),
        None => (&sel.current.model, p_final.clone()),
    };
    let mut verdict = remaining_structure(&ctx, &sel, &p_final, (timed.0, &timed.1), &mut noise);
    verdict.warnings.extend(encoder_warning);
    // With nothing left unexplained, the model's lack of fit is noise too (noise.rs).
    if let (false, Some(p_lof)) = (verdict.unexplained, verdict.residual_p_value) {
        if let Some(lof) = noise::lack_of_fit(
            &sel.current.model,
            &p_final,
            identification,
            &ctx.data.pose_of,
            ctx.data.poses.len(),
            sel.current.k,
            &enc,
        ) {
            noise.pool_lack_of_fit(&lof, p_lof);
        }
    }
    judge_by_reference(&ctx, &sel.current, noise.sigma_m, &enc, &mut verdict);
    let noise_floor_mm = noise
        .sigma_m
        .map(|sc| ctx.floor_mm(sc, &sel.current.model, &p_final));
    let evidence = evidence_series(
        &applicable,
        &ctx.joints,
        &before.model,
        &before.params,
        &sel.current.model,
        &p_final,
        identification,
    );
    report(
        &ctx,
        start,
        arm,
        sel,
        before,
        noise,
        noise_floor_mm,
        verdict,
        evidence,
    )
}

/// The reference poses against what the model kept allows there (reference.rs), with the
/// noise as finally estimated (`sigma_m`). They did not choose the model; they judge it.
/// Then, with anything unexplained, the check of gravity's direction ([`mount`]).
fn judge_by_reference(
    ctx: &Context,
    current: &CandidateFit,
    sigma_m: Option<f64>,
    enc: &[f64],
    verdict: &mut Verdict,
) {
    verdict.reference = sigma_m.and_then(|sc| {
        reference::reference_test(
            &current.model,
            &current.params,
            ctx.identification,
            ctx.reference,
            sc,
            enc,
        )
    });
    if let Some(t) = verdict
        .reference
        .filter(|t| t.p_value < reference::REFERENCE_P)
    {
        verdict.unexplained = true;
        verdict.warnings.push(format!(
            "the {} reference poses deviate from the model kept more than its parameters' \
             uncertainty and the noise allow (AP {:.4} mm where a right model gives about \
             {:.4} mm, p = {:.1e}): something acts there that the identification poses could \
             not show; measure poses near the reference poses, or validate on another \
             campaign (--validate)",
            t.poses, t.ap_mm, t.expected_ap_mm, t.p_value
        ));
    }
    // What is unexplained may be gravity along another axis than the robot file's (mount.rs).
    if verdict.unexplained {
        verdict
            .warnings
            .extend(mount::gravity_elsewhere(ctx, current));
    }
}

/// The geometric model alone, fitted and cross-validated (and its error on the validation
/// campaign): where the selection starts, and the report's `before`.
fn fit_geometry(ctx: &Context, start: &ParameterSet) -> Result<(CandidateFit, Before), String> {
    let mut current = fit(
        Augmented::new_on(ctx.declared, vec![])?,
        (&start.specs, &start.values),
        &ctx.base_free,
        ctx.identification,
    )
    .ok_or("the geometric model could not be fitted to the identification poses")?;
    let (cv0, cv_resid) = cross_validate(&current, &ctx.base_free, &ctx.data)
        .ok_or("cross-validation of the geometric model failed")?;
    current.cv_pose_sq = Some(cv0);
    let validation = match &ctx.opts.validation {
        Some(v) => Some(
            validation_errors(&current, v)
                .ok_or_else(|| format!("{}: the base frame could not be re-registered", v.name))?,
        ),
        None => None,
    };
    let before = Before {
        model: Augmented::new_on(ctx.declared, vec![])?,
        params: current.params.si(),
        cv_resid,
        validation,
    };
    Ok((current, before))
}

/// Pure error again, from the residuals of the model with the effects added: what drift or
/// heat moved between the cycles of a group is no longer counted as noise. The model's
/// parameters for this are fitted to every sample, the reference cycles included: effect
/// parameters fitted on the identification poses alone leave an error that grows over the
/// later reference cycles (a drift rate extrapolated over hours), and that error is not
/// noise either. This fit serves the noise estimate only.
fn re_estimate_noise(
    ctx: &Context,
    current: &CandidateFit,
    noise: &mut NoiseFloor,
    enc: &[f64],
) -> Result<Option<CandidateFit>, String> {
    let all = ctx.every_sample();
    let refit = fit(
        current.model.rebuild(current.model.effects().to_vec())?,
        (current.model.parameters(), &current.params.values),
        &ctx.base_free,
        &all,
    );
    match &refit {
        Some(f) => noise.re_estimate(&f.model, &f.params.si(), &all, enc),
        None => noise.re_estimate(&current.model, &current.params.si(), &all, enc),
    }
    Ok(refit)
}

/// The standard deviations of the model kept's parameters (thesis eq. 4.47-4.48), for the
/// report and the calibration file it writes (`export table` prints them): the model
/// identified once more from its own values, with the uncertainty and the encoder noise the
/// tests used. None when that fails.
fn parameter_std(ctx: &Context, current: &CandidateFit) -> Option<Vec<Option<f64>>> {
    let opts = IdentifyOptions {
        uncertainty: true,
        encoder_noise_rad: Some(ctx.enc.clone()),
        ..fit_options()
    };
    identify(&current.model, &current.params, ctx.identification, &opts)
        .ok()
        .map(|id| id.std)
}

/// Replicate-free evidence: do neighbouring poses' held-out residuals agree?
fn neighbour_evidence(ctx: &Context, cv_resid: &[Vector3<f64>]) -> Option<NeighbourTest> {
    let poses = ctx.data.poses.len();
    let mut joints_of_pose: Vec<Vec<f64>> = vec![Vec::new(); poses];
    let mut mean_resid = vec![Vector3::zeros(); poses];
    let mut count = vec![0usize; poses];
    for (i, s) in ctx.identification.iter().enumerate() {
        let k = ctx.data.pose_of[i];
        if joints_of_pose[k].is_empty() {
            joints_of_pose[k] = s.obs.joints.clone();
        }
        mean_resid[k] += cv_resid[i];
        count[k] += 1;
    }
    for (r, c) in mean_resid.iter_mut().zip(&count) {
        *r /= (*c).max(1) as f64;
    }
    neighbour_test(&joints_of_pose, &mean_resid, ctx.opts.seed)
}

/// What a fit leaves against a noise floor of `sigma_m` per axis (with `dof` when it was
/// estimated): the overall and per-pose tests of [`deletion`], with each sample's CMM noise
/// plus its encoder noise carried through the joint Jacobian.
fn left_against_noise(
    ctx: &Context,
    fitted: &CandidateFit,
    p: &[f64],
    cv_resid: &[Vector3<f64>],
    sigma_m: f64,
    dof: Option<usize>,
) -> deletion::StructureLeft {
    let model = &fitted.model;
    let enc = &ctx.enc;
    deletion::structure_left(
        fitted,
        p,
        ctx.identification,
        &ctx.data,
        cv_resid,
        &|s: &Sample| {
            Matrix3::identity() * (sigma_m * sigma_m)
                + noise::encoder_covariance(model, p, &s.obs, enc)
        },
        dof,
        ctx.opts.unexplained_p,
    )
}

/// Whether a fit leaves structure the noise does not explain, by the test the final verdict
/// uses (the residual against the noise floor, overall and per pose; with no floor, the
/// neighbours'). `None` when neither can judge. The closing rules of the selection
/// (select.rs) ask it of the model before them and of each candidate or pair, with the
/// noise floor the selection started from; the final verdict adds the creep test and the
/// noise estimated again.
fn structure_remains(
    ctx: &Context,
    fitted: &CandidateFit,
    cv_resid: &[Vector3<f64>],
    noise: &NoiseFloor,
) -> Option<bool> {
    match noise.sigma_m {
        Some(sc) => {
            let left =
                left_against_noise(ctx, fitted, &fitted.params.si(), cv_resid, sc, noise.dof);
            Some(left.p_value < ctx.opts.unexplained_p || !left.poses.is_empty())
        }
        None => neighbour_evidence(ctx, cv_resid).map(|t| t.p_value < ctx.opts.unexplained_p),
    }
}

/// Unexplained structure: the final residual against the noise floor (deletion.rs) and the
/// repeated cycles' creep in time under `timed` (the model kept, fitted to every sample
/// when effects were added), or, with no noise floor, the neighbours' test (which then also
/// bounds the noise).
fn remaining_structure(
    ctx: &Context,
    sel: &Selection,
    p_final: &[f64],
    timed: (&Augmented, &[f64]),
    noise: &mut NoiseFloor,
) -> Verdict {
    let opts = ctx.opts;
    let neighbour = neighbour_evidence(ctx, &sel.cv_resid);
    let mut v = Verdict {
        unexplained: false,
        poses: Vec::new(),
        residual_p_value: None,
        cycle_trend: None,
        reference: None,
        neighbour: None,
        warnings: Vec::new(),
    };
    if let Some(sc) = noise.sigma_m {
        let left = left_against_noise(ctx, &sel.current, p_final, &sel.cv_resid, sc, noise.dof);
        v.residual_p_value = Some(left.p_value);
        v.unexplained = left.p_value < opts.unexplained_p || !left.poses.is_empty();
        v.poses = left.poses;
        if v.unexplained {
            v.warnings.push(format!(
                "the residual stays above the noise floor (p = {:.1e}) and no candidate \
                 effect explains it; look at the listed poses",
                left.p_value
            ));
        }
        // With a floor from the cycles: then the model with effects was refitted to every
        // sample for the noise, and that fit is the one the creep is judged with.
        if matches!(
            noise.source,
            NoiseFloorSource::Cycles | NoiseFloorSource::Residual
        ) {
            v.cycle_trend = noise::cycle_trend(timed.0, timed.1, &ctx.every_sample());
            if let Some(t) = v.cycle_trend.filter(|t| t.p_value < noise::CREEP_P) {
                v.unexplained = true;
                let d = t.pooled_mm_per_h;
                v.warnings.push(format!(
                    "the repeated cycles of {} poses creep with time ({:.3} mm/h RMS, p = \
                     {:.1e}) and the model does not explain it: something changes between \
                     the cycles (the instrument's drift, the arm warming up); the slopes \
                     pooled are ({:.3}, {:.3}, {:.3}) mm/h, what a drift of the instrument \
                     alone would show at every pose",
                    t.groups, t.rate_mm_per_h, t.p_value, d.x, d.y, d.z
                ));
            }
        }
    } else if let Some(t) = &neighbour {
        // No noise floor: the neighbours decide, and the nugget bounds the noise.
        noise.source = NoiseFloorSource::Neighbours;
        noise.text = format!(
            "{} and no stated noise: nearest neighbours in joint space ({} poses, {:.1} \
             deg apart on average) decide on structure; the noise per axis is at most \
             {:.4} mm",
            noise::no_cycles(&ctx.every_sample()),
            t.poses,
            t.mean_distance_deg,
            t.noise_bound_mm
        );
        v.unexplained = t.p_value < opts.unexplained_p;
        if v.unexplained {
            v.warnings.push(format!(
                "neighbouring poses err alike (residual correlation {:.2}, p = {:.1e}): \
                 structure remains that no candidate effect explains",
                t.correlation, t.p_value
            ));
        }
    } else {
        v.warnings.push(format!(
            "{}: the noise floor is unknown, so unexplained structure cannot be judged; \
             measure some poses several times in one condition or give the CMM noise",
            noise::no_cycles(&ctx.every_sample())
        ));
    }
    v.neighbour = neighbour;
    v
}

/// The report: the nominal model, the geometry before and the model after, side by side.
#[allow(clippy::too_many_arguments)]
fn report(
    ctx: &Context,
    start: &ParameterSet,
    arm: &str,
    sel: Selection,
    before: Before,
    noise: NoiseFloor,
    noise_floor_mm: Option<f64>,
    verdict: Verdict,
    evidence: Vec<EvidenceSeries>,
) -> Result<DiagnoseReport, String> {
    let (identification, reference) = (ctx.identification, ctx.reference);
    let nominal_model = Augmented::new_on(ctx.declared, vec![])?;
    let nominal_p = start.si();
    let nominal_resid: Vec<Vector3<f64>> = identification
        .iter()
        .map(|s| s.measured - nominal_model.position(&nominal_p, &s.obs))
        .collect();
    let current = &sel.current;
    let p_final = current.params.si();
    let effects: Vec<String> = current
        .model
        .effects()
        .iter()
        .map(|e| e.name(&ctx.joints))
        .collect();
    let validation = match (&ctx.opts.validation, before.validation) {
        (Some(v), Some(errors_before)) => {
            let after = sel
                .validation
                .clone()
                .unwrap_or_else(|| errors_before.clone());
            let mm = |e: &[f64]| e.iter().map(|x| x * 1e3).collect::<Vec<f64>>();
            Some(ValidationReport {
                file: v.name.clone(),
                poses: v.setups.iter().map(|g| group_by_pose(g).len()).sum(),
                rebased: v.rebase,
                before: ErrorStats::from_errors_mm(&mm(&errors_before)),
                after: ErrorStats::from_errors_mm(&mm(&after)),
            })
        }
        _ => None,
    };
    let mut warnings = verdict.warnings;
    if let (Some(v), Some(floor)) = (&validation, noise_floor_mm) {
        // Far above the noise with the model kept, the validation campaign's error is its
        // frame's, not the robot's: every effect is then judged by what it does to a
        // misregistered frame. (The geometric model's error there is no sign of it: an
        // outside check's backlash and gain errors left it at 11 times the floor, and the
        // model kept at the floor.)
        if !v.rebased && v.after.rms_mm > VALIDATION_FRAME_RATIO * floor {
            warnings.push(format!(
                "the validation campaign's error with the model kept ({:.4} mm rms) is {:.0} \
                 times the noise floor, with its base frame taken as this campaign's \
                 (--validate-same-setup): if it was measured in another instrument setup, \
                 leave that option out so that its frame is re-registered",
                v.after.rms_mm,
                v.after.rms_mm / floor
            ));
        }
    }
    Ok(DiagnoseReport {
        model: ctx.declared.name().to_string(),
        arm: arm.to_string(),
        noise_floor_mm,
        cmm_noise_mm: noise.sigma_m.map(|s| s * 1e3),
        noise_source: noise.text,
        noise_floor_source: noise.source,
        encoder_noise_deg: ctx.enc.iter().map(|e| e.to_degrees()).collect(),
        encoder_noise_source: ctx.enc_source,
        neighbour_test: verdict.neighbour,
        folds_by: if ctx.data.frames.is_some() {
            "setup"
        } else {
            "pose"
        }
        .into(),
        folds: ctx.data.folds,
        effect_specs: current.model.effect_specs(),
        effects,
        steps: sel.steps,
        exchanges: sel.exchanges,
        candidates: sel.reports,
        unexplained: verdict.unexplained,
        unexplained_poses: verdict.poses,
        residual_p_value: verdict.residual_p_value,
        cycle_trend_p_value: verdict.cycle_trend.map(|t| t.p_value),
        reference_p_value: verdict.reference.map(|t| t.p_value),
        expected_ap_mm: verdict.reference.map(|t| t.expected_ap_mm),
        nominal: block(
            &nominal_model,
            &nominal_p,
            identification,
            &nominal_resid,
            reference,
        ),
        before: block(
            &before.model,
            &before.params,
            identification,
            &before.cv_resid,
            reference,
        ),
        after: block(
            &current.model,
            &p_final,
            identification,
            &sel.cv_resid,
            reference,
        ),
        parameters: parameter_reports(&current.params, parameter_std(ctx, current).as_deref()),
        evidence,
        validation,
        warnings,
        elapsed_ms: 0.0,
    })
}

fn added_effect_name(current: &[Effect], trial: &[Effect], joints: &[String]) -> String {
    added_effect_names(current, trial, joints)
        .into_iter()
        .next()
        .unwrap_or_else(|| "none".into())
}

/// Every effect `trial` adds to `current` or changes in it (two for a pair step).
fn added_effect_names(current: &[Effect], trial: &[Effect], joints: &[String]) -> Vec<String> {
    trial
        .iter()
        .filter(|e| {
            let name = e.name(joints);
            current
                .iter()
                .find(|c| c.name(joints) == name)
                .is_none_or(|c| c != *e)
        })
        .map(|e| e.name(joints))
        .collect()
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
    let added = added_effect_names(current, trial, &joints);
    let cur_model_names: Vec<String> = cf
        .model
        .rebuild(current.to_vec())
        .map(|m| m.parameters().iter().map(|s| s.name.clone()).collect())
        .unwrap_or_default();
    for (i, s) in specs.iter().enumerate() {
        let new = !cur_model_names.contains(&s.name);
        let of_added = added
            .iter()
            .any(|a| a == "parallelogram" || s.name.starts_with(&format!("{a}.")));
        if new && of_added {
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
