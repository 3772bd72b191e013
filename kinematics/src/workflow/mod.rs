//! The end-to-end workflows behind the CLI commands and the server's jobs, so both give the
//! same result for the same request. Each workflow has one serde request type, with its
//! defaults and checks, and one function that returns the full report or a
//! [`WorkflowError`]; the CLI maps its flags onto the request, a job stores the request as its
//! parameters.
//!
//! - [`request`]: the error type, the shared model choice (model or robot description,
//!   effects, level, free/fixed parameters) and the JSON field readers.
//! - [`identify`] with [`IdentifyRequest`]: level 2 or 3 identification (thesis 4.4-4.5).
//! - [`diagnose`] with [`DiagnoseRequest`]: the loop that adds missing effects
//!   ([`crate::diagnose`]).
//! - [`evaluate`] with [`EvaluateRequest`] (module `evaluate`): a saved calibration on
//!   another campaign, optionally with the base frame re-registered.
//! - [`observability_report`] with [`ObservabilityRequest`] (module `observability`):
//!   thesis 4.6.
//!
//! Time is measured through a `now_ms` function the caller passes (there is no clock on
//! wasm32): milliseconds from any fixed origin.

mod evaluate;
mod observability;
pub mod request;

use serde::{Deserialize, Serialize};

use evaluate::copy_with_setup_frames;
pub use evaluate::{
    base_frame_parameters, calibrated_model, check_setup_poses, evaluate, evaluate_campaign,
    evaluate_campaign_rebased, with_setup_frames, EvaluateRequest,
};
pub use observability::{
    observability_report, ObservabilityReport, ObservabilityRequest, PoseSetReport,
};
pub use request::{plain_serde, Request, WorkflowError};

use crate::campaign::Campaign;
use crate::dataset::{arm_data, ArmData};
use crate::diagnose::{DiagnoseOptions, DiagnoseReport};
use crate::identify::{identify_with_replicates, IdentifyOptions, Residual};
use crate::mdh::RobotDescription;
use crate::model::Model;
use crate::params::ParameterSet;
use crate::report::{identify_report, IdentifyReport};
use crate::runner::Runner;
use request::ModelChoice;

/// `paracal identify` and the `identify` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdentifyRequest {
    /// Arm label; may be left out when the campaign has one arm.
    #[serde(deserialize_with = "request::label")]
    pub arm: Option<String>,
    /// A built-in model: serial, hybrid (the default), ur5, ur10, wam.
    pub model: Option<String>,
    /// A serial robot of one's own (what `--model-file` holds); replaces `model`.
    pub robot: Option<RobotDescription>,
    /// Parameters kept at nominal, as `"dl1,dxaxis"` or a list.
    #[serde(deserialize_with = "request::names")]
    pub fix: Vec<String>,
    /// Parameters identified that are fixed by default.
    #[serde(deserialize_with = "request::names")]
    pub free: Vec<String>,
    /// Effects added up front, in the CLI's syntax: `["backlash_phi4",
    /// "transmission_phi4:3+5"]`.
    #[serde(deserialize_with = "request::names")]
    pub effects: Vec<String>,
    /// 2 (kinematic parameters) or 3 (the gravity sag added, eq. 4.51).
    pub level: u8,
    /// l2 (eq. 4.49) or linf (eq. 4.50).
    #[serde(deserialize_with = "request::residual")]
    pub residual: Residual,
    /// Seed of the multi-start used when the first fit is poor.
    pub seed: u64,
    /// Encoder noise (deg, standard deviation) for the parameters' uncertainty: one value
    /// for every joint or one per joint, 0 for exact readings; otherwise the model's.
    #[serde(deserialize_with = "request::optional_numbers")]
    pub encoder_noise_deg: Option<Vec<f64>>,
}

impl Default for IdentifyRequest {
    fn default() -> Self {
        IdentifyRequest {
            arm: None,
            model: None,
            robot: None,
            fix: vec![],
            free: vec![],
            effects: vec![],
            level: 2,
            residual: Residual::L2,
            seed: 1,
            encoder_noise_deg: None,
        }
    }
}

impl Request for IdentifyRequest {
    const FIELDS: &'static [&'static str] = &[
        "arm",
        "model",
        "robot",
        "fix",
        "free",
        "effects",
        "level",
        "residual",
        "seed",
        "encoder_noise_deg",
    ];
}

impl IdentifyRequest {
    pub fn model_choice(&self) -> ModelChoice<'_> {
        ModelChoice {
            model: self.model.as_deref(),
            robot: self.robot.as_ref(),
            fix: &self.fix,
            free: &self.free,
            effects: &self.effects,
            level: self.level,
        }
    }

    /// Checks the request against its model, before any data is read.
    pub fn check(&self) -> Result<request::BuiltModel, WorkflowError> {
        let built = self.model_choice().build()?;
        if let Some(g) = &self.encoder_noise_deg {
            encoder_noise_per_joint(g, built.model.as_ref())?;
        }
        Ok(built)
    }
}

/// Identifies one arm of a campaign ([`IdentifyRequest`]); `elapsed_ms` is the time of the
/// identification itself (solver and statistics), not of reading the campaign.
pub fn identify(
    req: &IdentifyRequest,
    campaign: &Campaign,
    now_ms: &dyn Fn() -> f64,
) -> Result<IdentifyReport, WorkflowError> {
    let built = req.check()?;
    let encoder_noise_rad = match &req.encoder_noise_deg {
        Some(g) => Some(
            encoder_noise_per_joint(g, built.model.as_ref())?
                .iter()
                .map(|d| d.to_radians())
                .collect(),
        ),
        None => None,
    };
    let opts = IdentifyOptions {
        residual: req.residual,
        seed: req.seed,
        encoder_noise_rad,
        ..Default::default()
    };
    let data = arm_data(campaign, req.arm.as_deref(), built.model.as_ref())
        .map_err(WorkflowError::Campaign)?;
    let (model, start) = with_setup_frames(built.model, &built.start, &data.setups)?;
    let t0 = now_ms();
    let mut report = identify_data(model.as_ref(), &start, &data, &opts)?;
    report.elapsed_ms = now_ms() - t0;
    report.level = req.level;
    report.effects = built.effects;
    report
        .warnings
        .extend(orientation_unused(campaign, &data.arm));
    let joints = model.joint_names();
    report.warnings.extend(column_notes(
        &report.effects,
        &joints,
        &data,
        "the campaign",
    ));
    report
        .warnings
        .extend(negative_compliances(&report.parameters));
    Ok(report)
}

/// Compliances identified below zero by more than two standard deviations. A joint does not
/// give way against its load, so such a value says the torque's shape is wrong: gravity in
/// another direction than the model's (the robot file's `gravity`), or the payload's centre
/// of mass elsewhere (`payload_com_mm`). Only the effects whose parameters are compliances
/// proper (the serial `joint_gravity`'s and `joint_payload`'s, the PARAGRIP `payload`'s).
pub(crate) fn negative_compliances(parameters: &[crate::report::ParameterReport]) -> Vec<String> {
    // What to check depends on whose torque it is: the payload's centre of mass only for
    // the payload's compliances, the robot file only for a serial robot.
    const ADVICE: [(&str, &str); 3] = [
        (
            "joint_payload.c_",
            "check the direction of gravity (the robot file's gravity) and where the \
             payload's centre of mass is (payload_com_mm)",
        ),
        (
            "joint_gravity.c_",
            "check the direction of gravity (the robot file's gravity); with it right, the \
             effect takes up an error of the same shape that is not a compliance",
        ),
        (
            "payload.c_",
            "check that payload_kg is the mass held at the end-effector, in kg",
        ),
    ];
    parameters
        .iter()
        .filter(|p| p.free)
        .filter_map(|p| {
            let (_, check) = ADVICE
                .iter()
                .find(|(prefix, _)| p.name.starts_with(prefix))?;
            let std = p.std?;
            (p.value + 2.0 * std < 0.0).then(|| {
                format!(
                    "{} = {:.4} deg/kN m (std {:.4}) is a negative compliance: the torque's \
                     shape does not fit; {check}",
                    p.name, p.value, std
                )
            })
        })
        .collect()
}

/// For each effect in `effects` whose column some of `data`'s rows lack: that there the
/// model makes no correction for it (no payload, no time, the reference temperature, no
/// backlash). `what` names the campaign in the sentence.
pub(crate) fn column_notes(
    effects: &[crate::effects::EffectSpec],
    joints: &[String],
    data: &ArmData,
    what: &str,
) -> Vec<String> {
    let mut notes = Vec::new();
    for spec in effects {
        let Ok(effect) = crate::effects::Effect::from_spec(spec, joints) else {
            continue;
        };
        let missing = effect
            .missing_column(joints, &data.identification)
            .or_else(|| effect.missing_column(joints, &data.reference));
        if let Some(column) = missing {
            notes.push(format!(
                "effect {}: {what} gives no {column}; there it makes no correction for it",
                spec.name
            ));
        }
    }
    notes
}

/// Identifies one arm of a campaign with a model already built; the report's `level` is 2
/// and `elapsed_ms` 0 ([`identify`] fills both).
pub fn identify_campaign(
    model: &dyn Model,
    start: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
    opts: &IdentifyOptions,
) -> Result<IdentifyReport, WorkflowError> {
    let data = arm_data(campaign, arm, model).map_err(WorkflowError::Campaign)?;
    if let Some((model, start)) = copy_with_setup_frames(model, start, &data.setups)? {
        return identify_data(model.as_ref(), &start, &data, opts);
    }
    identify_data(model, start, &data, opts)
}

/// Identifies the samples of one arm, every setup's frame included in `model`.
fn identify_data(
    model: &dyn Model,
    start: &ParameterSet,
    data: &ArmData,
    opts: &IdentifyOptions,
) -> Result<IdentifyReport, WorkflowError> {
    if data.identification.is_empty() {
        return Err(WorkflowError::Campaign(format!(
            "arm {}: no rows with role 'identification' to identify from",
            data.arm
        )));
    }
    check_setup_poses(&data.identification, &data.setups)?;
    let replicates: Vec<_> = data
        .identification
        .iter()
        .chain(&data.reference)
        .cloned()
        .collect();
    let id = identify_with_replicates(model, start, &data.identification, &replicates, opts)
        .map_err(|e| WorkflowError::Failed(e.to_string()))?;
    Ok(identify_report(
        model,
        2,
        opts.residual,
        &data.arm,
        start,
        &id,
        &data.identification,
        &data.reference,
        0.0,
    ))
}

/// `paracal diagnose` and the `diagnose` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiagnoseRequest {
    /// Arm label; may be left out when the campaign has one arm.
    #[serde(deserialize_with = "request::label")]
    pub arm: Option<String>,
    /// A built-in model: serial, hybrid (the default), ur5, ur10, wam.
    pub model: Option<String>,
    /// A serial robot of one's own (what `--model-file` holds); replaces `model`.
    pub robot: Option<RobotDescription>,
    #[serde(deserialize_with = "request::names")]
    pub fix: Vec<String>,
    #[serde(deserialize_with = "request::names")]
    pub free: Vec<String>,
    /// Candidate effects to try (`transmission_phi1` covers all orders); none: the whole
    /// library.
    #[serde(deserialize_with = "request::optional_names")]
    pub only: Option<Vec<String>>,
    /// CMM noise per axis (mm) when known; otherwise estimated from the campaign.
    pub cmm_noise_mm: Option<f64>,
    /// Encoder noise (deg, standard deviation): one value for every joint or one per
    /// joint, 0 for exact readings; otherwise the model's, scaled when the repeated cycles
    /// refute it.
    #[serde(deserialize_with = "request::optional_numbers")]
    pub encoder_noise_deg: Option<Vec<f64>>,
    /// Cross-validation folds (by pose), 2 to 20.
    pub folds: usize,
    /// Most effects to add.
    pub max_effects: usize,
    /// Seed of the fold assignment.
    pub seed: u64,
    /// The validation campaign was measured in the instrument setups of the campaign
    /// diagnosed (another region of the workspace, another day): its errors are taken with
    /// the base frames fitted here, none re-registered. Needs a validation campaign.
    pub validate_same_setup: bool,
}

impl Default for DiagnoseRequest {
    fn default() -> Self {
        let o = DiagnoseOptions::default();
        DiagnoseRequest {
            arm: None,
            model: None,
            robot: None,
            fix: vec![],
            free: vec![],
            only: None,
            cmm_noise_mm: None,
            encoder_noise_deg: None,
            folds: o.folds,
            max_effects: o.max_effects,
            seed: o.seed,
            validate_same_setup: false,
        }
    }
}

impl Request for DiagnoseRequest {
    const FIELDS: &'static [&'static str] = &[
        "arm",
        "model",
        "robot",
        "fix",
        "free",
        "only",
        "cmm_noise_mm",
        "encoder_noise_deg",
        "folds",
        "max_effects",
        "seed",
        "validate_same_setup",
    ];
}

/// The encoder noise of a request, one value per joint of `model`: `given` holds one value
/// for every joint or one per joint, each a standard deviation in degrees from 0 (exact
/// readings) to 1.
pub fn encoder_noise_per_joint(
    given: &[f64],
    model: &dyn Model,
) -> Result<Vec<f64>, WorkflowError> {
    let joints = model.joint_names();
    if let Some((i, v)) = given
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && (0.0..=1.0).contains(*v)))
    {
        return Err(WorkflowError::field(
            "encoder_noise_deg",
            format!(
                "value {} ({v}) is not a standard deviation from 0 to 1 deg",
                i + 1
            ),
        ));
    }
    match given.len() {
        1 => Ok(vec![given[0]; joints.len()]),
        n if n == joints.len() => Ok(given.to_vec()),
        n => Err(WorkflowError::field(
            "encoder_noise_deg",
            format!(
                "{n} values; give one for every joint or one per joint ({})",
                joints.join(", ")
            ),
        )),
    }
}

impl DiagnoseRequest {
    pub fn model_choice(&self) -> ModelChoice<'_> {
        ModelChoice {
            model: self.model.as_deref(),
            robot: self.robot.as_ref(),
            fix: &self.fix,
            free: &self.free,
            effects: &[],
            level: 2,
        }
    }

    /// Checks the request against its model, before any data is read; gives the model and
    /// the diagnosis options.
    pub fn check(&self) -> Result<(request::BuiltModel, DiagnoseOptions), WorkflowError> {
        if let Some(n) = self.cmm_noise_mm {
            if !(n.is_finite() && n > 0.0) {
                return Err(WorkflowError::field("cmm_noise_mm", "a positive number"));
            }
        }
        if !(2..=20).contains(&self.folds) {
            return Err(WorkflowError::field("folds", "between 2 and 20"));
        }
        if self.max_effects == 0 {
            return Err(WorkflowError::field("max_effects", "at least 1"));
        }
        let built = self.model_choice().build()?;
        let encoder_noise_deg = self
            .encoder_noise_deg
            .as_deref()
            .map(|g| encoder_noise_per_joint(g, built.model.as_ref()))
            .transpose()?;
        if let Some(only) = &self.only {
            if only.is_empty() {
                return Err(WorkflowError::field(
                    "only",
                    "an empty list; leave it out to try the whole library",
                ));
            }
            // A misspelt name would leave its effect out and the report would say that
            // nothing explains the residual.
            let joints = built.model.joint_names();
            let base = built.model.name();
            let library = crate::effects::library(built.model.as_ref());
            let mut known: Vec<String> = Vec::new();
            for e in library.iter().filter(|e| e.fits_model(base).is_ok()) {
                let name = e.name(&joints);
                if !known.contains(&name) {
                    known.push(name);
                }
            }
            if let Some(bad) = only.iter().find(|n| !known.contains(n)) {
                let why = match (
                    bad.split_once(':'),
                    library.iter().find(|e| e.name(&joints) == *bad),
                ) {
                    (Some((name, _)), _) => format!(
                        "'{bad}': give effect names without orders ('{name}' tries every \
                         order)"
                    ),
                    (None, Some(e)) => format!(
                        "'{bad}' is not for the {base} model: {}",
                        e.fits_model(base).err().unwrap_or_default()
                    ),
                    (None, None) => format!("unknown effect '{bad}'"),
                };
                return Err(WorkflowError::field(
                    "only",
                    format!("{why}; the library of this model has {}", known.join(", ")),
                ));
            }
        }
        let opts = DiagnoseOptions {
            folds: self.folds,
            max_effects: self.max_effects,
            cmm_noise_mm: self.cmm_noise_mm,
            only: self.only.clone(),
            encoder_noise_deg,
            seed: self.seed,
            ..Default::default()
        };
        Ok((built, opts))
    }

    /// Whether the request's validation options fit the validation campaign given or not:
    /// `validate_same_setup` needs one.
    pub fn check_validation(&self, has_validation: bool) -> Result<(), WorkflowError> {
        if self.validate_same_setup && !has_validation {
            return Err(WorkflowError::field(
                "validate_same_setup",
                "needs a validation campaign (validate)",
            ));
        }
        Ok(())
    }
}

/// Another campaign an effect must also improve (`diagnose --validate`): its name in the
/// report and its measurements (measured in the same setups or elsewhere: the request's
/// `validate_same_setup`).
pub struct ValidationCampaign<'a> {
    pub name: &'a str,
    pub campaign: &'a Campaign,
}

/// The validation samples of the arm diagnosed (the same label, else the campaign's only
/// arm), one group per setup. Measured elsewhere, each group's setup index is reset to the
/// base frame's, which is re-registered on it; measured in the setups diagnosed
/// (`same_setup`), each row keeps the index of its setup among `setups`, the labels of the
/// campaign diagnosed.
fn validation_set(
    v: &ValidationCampaign,
    arm: &str,
    model: &dyn Model,
    setups: &[String],
    same_setup: bool,
) -> Result<crate::diagnose::Validation, WorkflowError> {
    let arms = v.campaign.arms();
    let label = arms.iter().any(|a| a == arm).then_some(arm);
    let data = arm_data(v.campaign, label, model)
        .map_err(|m| WorkflowError::field("validate", format!("{}: {m}", v.name)))?;
    let named = |s: &str| {
        if s.is_empty() {
            "(none)".to_string()
        } else {
            format!("'{s}'")
        }
    };
    let mut groups = Vec::new();
    for (k, label) in data.setups.iter().enumerate() {
        let target = match (same_setup, setups.iter().position(|s| s == label)) {
            (false, _) => 0,
            (true, Some(t)) => t,
            (true, None) => {
                let known: Vec<String> = setups.iter().map(|s| named(s)).collect();
                return Err(WorkflowError::field(
                    "validate_same_setup",
                    format!(
                        "{}: setup {} is not a setup of the campaign diagnosed ({}); a campaign \
                         measured elsewhere is validated with its base frame re-registered, \
                         without validate_same_setup",
                        v.name,
                        named(label),
                        known.join(", ")
                    ),
                ));
            }
        };
        let rows: Vec<crate::accuracy::Sample> = data
            .identification
            .iter()
            .filter(|s| s.obs.setup == k)
            .cloned()
            .map(|mut s| {
                s.obs.setup = target;
                s
            })
            .collect();
        let poses = crate::accuracy::group_by_pose(&rows).len();
        if !same_setup && poses < 6 {
            return Err(WorkflowError::field(
                "validate",
                format!(
                    "{}: setup {}: {poses} identification poses; re-registering its base frame \
                     (6 parameters) needs at least 6",
                    v.name,
                    named(label)
                ),
            ));
        }
        if poses > 0 {
            groups.push(rows);
        }
    }
    if groups.is_empty() {
        return Err(WorkflowError::field(
            "validate",
            format!("{}: no identification poses to validate on", v.name),
        ));
    }
    Ok(crate::diagnose::Validation {
        name: v.name.to_string(),
        setups: groups,
        rebase: !same_setup,
    })
}

/// Diagnoses one arm of a campaign ([`crate::diagnose`]); `runner` evaluates the candidate
/// effects of a step (the server and the CLI pass their threads). With a validation
/// campaign, an effect is kept only when it also improves that campaign.
pub fn diagnose(
    req: &DiagnoseRequest,
    campaign: &Campaign,
    validation: Option<ValidationCampaign>,
    runner: &dyn Runner,
    now_ms: &dyn Fn() -> f64,
) -> Result<DiagnoseReport, WorkflowError> {
    let (built, mut opts) = req.check()?;
    let data = arm_data(campaign, req.arm.as_deref(), built.model.as_ref())
        .map_err(WorkflowError::Campaign)?;
    match &validation {
        Some(v) => {
            opts.validation = Some(validation_set(
                v,
                &data.arm,
                built.model.as_ref(),
                &data.setups,
                req.validate_same_setup,
            )?)
        }
        None => req.check_validation(false)?,
    }
    let (model, start) = with_setup_frames(built.model, &built.start, &data.setups)?;
    let t0 = now_ms();
    let mut report = diagnose_data(model.as_ref(), &start, &data, &opts, runner)?;
    report.elapsed_ms = now_ms() - t0;
    report
        .warnings
        .extend(orientation_unused(campaign, &data.arm));
    if let (Some(v), Some(set)) = (&validation, &opts.validation) {
        report
            .warnings
            .extend(validation_lacks(v.name, set, model.as_ref(), &data));
    }
    Ok(report)
}

/// The columns the validation campaign lacks that an effect applicable here reads: an
/// effect cannot lower the error there where it makes no correction, so the validation
/// refuses it for want of a column, which the report must say.
fn validation_lacks(
    name: &str,
    set: &crate::diagnose::Validation,
    model: &dyn Model,
    data: &ArmData,
) -> Vec<String> {
    let joints = model.joint_names();
    let samples: Vec<crate::accuracy::Sample> = set.setups.iter().flatten().cloned().collect();
    let mut by_column: Vec<(String, Vec<String>)> = Vec::new();
    for e in crate::effects::library(model) {
        if e.applicable(model.name(), &data.identification).is_err() {
            continue;
        }
        if let Some(column) = e.missing_column(&joints, &samples) {
            let effect = e.name(&joints);
            // One sentence for all the approach directions: a file without `dir_*` columns
            // lacks them for every joint, and a warning per joint said the same thing six
            // times.
            let dir = column.starts_with("dir_");
            match by_column
                .iter_mut()
                .find(|(c, _)| *c == column || (dir && c.starts_with("dir_")))
            {
                Some((c, names)) => {
                    if *c != column {
                        c.push_str(", ");
                        c.push_str(&column);
                    }
                    names.push(effect)
                }
                None => by_column.push((column, vec![effect])),
            }
        }
    }
    by_column
        .into_iter()
        .map(|(column, effects)| {
            let (verb, them) = if effects.len() == 1 {
                ("makes", "it")
            } else {
                ("make", "them")
            };
            format!(
                "the validation campaign {name} gives no {column}: {} {verb} no correction \
                 there, so it cannot confirm {them}",
                effects.join(", ")
            )
        })
        .collect()
}

/// The note that the arm's measured orientations (`rx_deg`..`rz_deg`, DATA.md) were read and
/// kept but not used: every model here is fitted to positions. Said rather than left for the
/// user to assume that a 6D campaign was calibrated in 6D.
pub(crate) fn orientation_unused(campaign: &Campaign, arm: &str) -> Option<String> {
    let rows = campaign
        .rows
        .iter()
        .filter(|r| r.arm == arm && r.orientation_deg.is_some())
        .count();
    (rows > 0).then(|| {
        format!(
            "the orientation measured in {rows} row(s) (rx_deg, ry_deg, rz_deg) is not used: \
             the parameters are identified from the positions alone"
        )
    })
}

/// Diagnoses one arm with a model already built; `elapsed_ms` is 0 ([`diagnose`] fills it).
pub fn diagnose_campaign(
    model: &dyn Model,
    start: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
    opts: &DiagnoseOptions,
    runner: &dyn Runner,
) -> Result<DiagnoseReport, WorkflowError> {
    let data = arm_data(campaign, arm, model).map_err(WorkflowError::Campaign)?;
    if let Some((model, start)) = copy_with_setup_frames(model, start, &data.setups)? {
        return diagnose_data(model.as_ref(), &start, &data, opts, runner);
    }
    diagnose_data(model, start, &data, opts, runner)
}

/// Diagnoses the samples of one arm; with several setups the cross-validation holds out
/// whole setups ([`crate::diagnose`]).
fn diagnose_data(
    model: &dyn Model,
    start: &ParameterSet,
    data: &ArmData,
    opts: &DiagnoseOptions,
    runner: &dyn Runner,
) -> Result<DiagnoseReport, WorkflowError> {
    check_setup_poses(&data.identification, &data.setups)?;
    let mut opts = opts.clone();
    if data.setups.len() > 1 {
        opts.setups = Some(data.setups.clone());
    }
    let mut report = crate::diagnose::diagnose(
        model,
        start,
        &data.arm,
        &data.identification,
        &data.reference,
        &opts,
        runner,
    )
    .map_err(WorkflowError::Failed)?;
    report
        .warnings
        .extend(negative_compliances(&report.parameters));
    Ok(report)
}

/// The model of a calibration level: level 2 is the kinematic model itself; level 3 (thesis
/// section 4.5, eq. 4.51) adds to each pose the gravity sag of the stiffness model, which
/// exists for the PARAGRIP arm's models (serial, hybrid) only.
pub fn model_at_level(model: Box<dyn Model>, level: u8) -> Result<Box<dyn Model>, String> {
    match level {
        2 => Ok(model),
        3 => {
            let arm_model = matches!(model.name(), "serial" | "hybrid")
                && model.joint_names() == crate::paragrip::JOINTS;
            if !arm_model {
                return Err(format!(
                    "3: the stiffness model exists for the PARAGRIP arm only, not for {}",
                    model.name()
                ));
            }
            Ok(Box::new(crate::stiffness::level3::WithGravity::new(
                model,
                crate::stiffness::arm::ArmStiffness::default(),
            )))
        }
        other => Err(format!(
            "{other}: 2 (kinematic parameters) or 3 (with the gravity sag)"
        )),
    }
}

/// The model a calibration file describes: its base model (built in, or the robot it
/// carries), the effects it lists, at its level.
pub fn model_from_calibration(
    file: &crate::report::CalibrationFile,
) -> Result<Box<dyn Model>, String> {
    let list = file.effect_list();
    // A robot read from a file travels with its calibration.
    let base: Box<dyn Model> = match &file.robot {
        Some(desc) => {
            if desc.name != file.model {
                return Err(format!(
                    "the calibration is of model '{}' but carries the robot '{}'",
                    file.model, desc.name
                ));
            }
            Box::new(crate::mdh::MdhModel::new(desc.clone()).map_err(|e| format!("robot: {e}"))?)
        }
        None => crate::model_by_name(&file.model).ok_or_else(|| {
            format!(
                "unknown model '{}' (a robot of your own needs its description in the file's \"robot\" field, as `identify --model-file` writes it)",
                file.model
            )
        })?,
    };
    let model: Box<dyn Model> = if list.is_empty() {
        base
    } else {
        let joints = base.joint_names();
        let effects = list
            .iter()
            .map(|e| crate::effects::Effect::from_spec(e, &joints))
            .collect::<Result<Vec<_>, _>>()?;
        Box::new(crate::effects::Augmented::new_on(base.as_ref(), effects)?)
    };
    // A level-3 calibration's parameters hold with the gravity sag added (eq. 4.51).
    model_at_level(model, file.level.unwrap_or(2)).map_err(|e| format!("level: {e}"))
}
