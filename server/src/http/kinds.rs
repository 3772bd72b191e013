//! The job kinds. Each kind checks its parameters when the job is submitted (so a bad request
//! is a 422 at once, not a failed job later), stores them with the defaults filled in (the
//! history then shows the settings that gave the result), and runs on a blocking thread with
//! the campaign's measurements. Adding a kind is one [`JobKind`] impl and one entry in
//! `registry::KINDS`. This module holds the trait, the helpers of every kind and the
//! workflow kinds (identify, diagnose, evaluate, observability, select_poses); the others
//! are in `kinds_measure`, `kinds_selfcal` and `kinds_stiffness`.
//!
//! Results are exactly the JSON that the command line's `--json` prints for the same input,
//! built by the same `kinematics::workflow` functions.

use std::time::Instant;

use kinematics::campaign::{Campaign, JointLayout};
use kinematics::report::CalibrationFile;
use kinematics::workflow::{
    self, observability_report, DiagnoseRequest, EvaluateRequest, IdentifyRequest,
    ObservabilityRequest, Request, WorkflowError,
};
use kinematics::Model;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::value::RawValue;
use serde_json::{Map, Value};

use super::job_context::{JobContext, JobError};

/// What a kind needs to know of the campaign to check a job's parameters.
#[derive(Debug, Clone)]
pub struct CampaignInfo {
    pub id: i64,
    pub name: String,
    pub arms: Vec<ArmSummary>,
    /// Ids of the measurement sets the job will read.
    pub sets: Vec<i64>,
    /// (id, kind) of the campaign's raw files (`raw_files.rs`).
    pub raw_files: Vec<(i64, String)>,
}

#[derive(Debug, Clone)]
pub struct ArmSummary {
    pub label: String,
    pub layout: String,
    pub model: Option<String>,
    pub identification_rows: i64,
}

pub trait JobKind: Sync {
    fn name(&self) -> &'static str;
    /// One line for `/api/job_kinds`.
    fn description(&self) -> &'static str;
    /// The parameters a client may send, for `/api/job_kinds`.
    fn parameters(&self) -> &'static [(&'static str, &'static str)];
    /// Checks the parameters against the campaign; returns them with the defaults filled in.
    fn prepare(&self, params: Map<String, Value>, campaign: &CampaignInfo)
        -> Result<Value, String>;
    /// Runs the job; the result is the command line's `--json` output for the same input.
    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError>;
    /// Whether the job reads the campaign's measurement sets (recorded as its inputs).
    fn reads_measurements(&self) -> bool {
        true
    }
    /// The raw files (`raw_files.rs`) the prepared parameters name, given to `run` in
    /// [`JobContext::raw_files`] and recorded as the job's inputs.
    fn raw_inputs(&self, _params: &Value) -> Vec<i64> {
        Vec::new()
    }
    /// The job whose calibration the prepared parameters name (any campaign's), checked at
    /// submission (it exists, is done, is of a [`CALIBRATION_KINDS`] kind) and given to
    /// `run` in [`JobContext::calibration`].
    fn calibration_job(&self, _params: &Value) -> Option<i64> {
        None
    }
    /// Another campaign the prepared parameters name (`diagnose`'s `validate`), checked at
    /// submission and given to `run` in [`JobContext::validation`].
    fn validation_campaign(&self, _params: &Value) -> Option<i64> {
        None
    }
}

/// The model of that name, or a message listing the known ones.
pub fn model(name: &str) -> Result<Box<dyn Model>, String> {
    kinematics::model_by_name(name).ok_or_else(|| {
        format!(
            "model: unknown model '{name}'; known models: {}",
            kinematics::MODEL_NAMES.join(", ")
        )
    })
}

/// Why a model cannot read files of that joint layout, if it cannot.
pub fn layout_mismatch(layout: &str, model: &dyn Model) -> Option<String> {
    let paragrip = kinematics::paragrip::is_paragrip(model);
    let fits = match super::store::parse_layout(layout) {
        Some(JointLayout::Paragrip) => paragrip,
        Some(JointLayout::Serial { joints }) => !paragrip && joints == model.joint_names().len(),
        None => false,
    };
    (!fits).then(|| {
        format!(
            "model: the {} model (joints {}) does not fit files with the {layout} joint columns",
            model.name(),
            model.joint_names().join(", ")
        )
    })
}

// ---------------------------------------------------------------------------------------
// Shared parameters
// ---------------------------------------------------------------------------------------

/// Picks the arm (the only one when none is named), then the model name (the one named,
/// else the arm's, else the PARAGRIP default `hybrid`).
fn resolve_arm(
    arm: Option<&str>,
    model: Option<&str>,
    campaign: &CampaignInfo,
    needs_data: bool,
) -> Result<(Option<String>, String), String> {
    let arm = pick_arm(arm, campaign, needs_data)?;
    let arm_info = arm
        .as_ref()
        .and_then(|a| campaign.arms.iter().find(|x| &x.label == a));
    let model_name = match (model, arm_info) {
        (Some(m), _) => m.to_string(),
        (None, Some(ArmSummary { model: Some(m), .. })) => m.clone(),
        (None, Some(ArmSummary { layout, .. })) if layout != "paragrip" => {
            return Err(format!(
                "model: arm {} has {layout} joint columns; name its model",
                arm.as_deref().unwrap_or("?")
            ))
        }
        (None, _) => "hybrid".to_string(),
    };
    Ok((arm, model_name))
}

/// The arm named, or the campaign's only one; with `needs_data`, a campaign without
/// measurements is refused.
fn pick_arm(
    arm: Option<&str>,
    campaign: &CampaignInfo,
    needs_data: bool,
) -> Result<Option<String>, String> {
    let arm = match arm {
        Some(a) => {
            let a = a.to_string();
            if !campaign.arms.iter().any(|x| x.label == a) {
                let have: Vec<&str> = campaign.arms.iter().map(|x| x.label.as_str()).collect();
                return Err(if have.is_empty() {
                    format!("arm: the campaign has no measurements yet, so no arm '{a}'")
                } else {
                    format!(
                        "arm: no arm '{a}' in the campaign; it has {}",
                        have.join(", ")
                    )
                });
            }
            Some(a)
        }
        None => match campaign.arms.as_slice() {
            [one] => Some(one.label.clone()),
            [] => None,
            many => {
                let have: Vec<&str> = many.iter().map(|x| x.label.as_str()).collect();
                return Err(format!(
                    "arm: the campaign has several arms ({}); choose one with \"arm\"",
                    have.join(", ")
                ));
            }
        },
    };
    if needs_data && arm.is_none() {
        return Err(format!(
            "campaign {} has no measurements yet: upload a file first",
            campaign.id
        ));
    }
    Ok(arm)
}

// Helpers shared by every kind module (`kinds_*.rs`).

/// The value of `key` in a client's parameters (absent or null: None); an error names the
/// field in a client's words (`level: invalid type: string "two", expected a whole number
/// from 0 to 255`).
pub(super) fn param<T: DeserializeOwned>(
    params: &Map<String, Value>,
    key: &str,
) -> Result<Option<T>, String> {
    match params.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => serde_json::from_value(v.clone())
            .map(Some)
            .map_err(|e| format!("{key}: {}", super::error::plain_serde(&e.to_string()))),
    }
}

/// Unknown keys are refused, so a typo (`"modle"`) is not silently ignored.
pub(super) fn only_keys(params: &Map<String, Value>, known: &[&str]) -> Result<(), String> {
    let unknown: Vec<&str> = params
        .keys()
        .map(String::as_str)
        .filter(|k| !known.contains(k))
        .collect();
    if unknown.is_empty() {
        Ok(())
    } else if known.is_empty() {
        Err(format!(
            "unknown parameter(s) {}; this kind takes none",
            unknown.join(", ")
        ))
    } else {
        Err(format!(
            "unknown parameter(s) {}; this kind takes {}",
            unknown.join(", "),
            known.join(", ")
        ))
    }
}

/// A job's result as stored JSON.
pub(super) fn to_raw<T: Serialize>(v: &T) -> Result<Box<RawValue>, JobError> {
    serde_json::value::to_raw_value(v).map_err(|e| JobError::Failed(format!("result: {e}")))
}

/// The parameters `prepare` stored, read back by `run`.
pub(super) fn stored<T: DeserializeOwned>(params: &Value) -> Result<T, JobError> {
    serde_json::from_value(params.clone())
        .map_err(|e| JobError::Failed(format!("stored parameters: {e}")))
}

// ---------------------------------------------------------------------------------------
// identify, diagnose, evaluate: the requests of `kinematics::workflow`
// ---------------------------------------------------------------------------------------

/// Milliseconds since the call, for the workflows' `now_ms`.
fn clock() -> impl Fn() -> f64 {
    let t0 = Instant::now();
    move || t0.elapsed().as_secs_f64() * 1e3
}

/// A workflow request from the client's parameters (unknown fields refused, each error
/// naming its field).
fn read_request<R: Request>(params: Map<String, Value>) -> Result<R, String> {
    R::from_json(Value::Object(params)).map_err(|e| e.to_string())
}

/// Fills the arm (the only one when none is named) and the model (the robot's, else the
/// arm's, else the PARAGRIP default `hybrid`) of a request from the campaign, and checks
/// that the model reads the arm's joint columns.
fn resolve_target(
    arm: &mut Option<String>,
    model_name: &mut Option<String>,
    robot: Option<&kinematics::mdh::RobotDescription>,
    campaign: &CampaignInfo,
    needs_data: bool,
) -> Result<(), String> {
    let named = model_name.clone().or_else(|| robot.map(|r| r.name.clone()));
    let resolved = resolve_arm(arm.as_deref(), named.as_deref(), campaign, needs_data)?;
    *arm = resolved.0;
    *model_name = Some(resolved.1);
    Ok(())
}

/// Why the arm's joint columns do not fit `model`, if they do not.
fn check_layout(
    arm: Option<&str>,
    model: &dyn Model,
    campaign: &CampaignInfo,
) -> Result<(), String> {
    match campaign.arms.iter().find(|a| Some(a.label.as_str()) == arm) {
        Some(a) => match layout_mismatch(&a.layout, model) {
            Some(problem) => Err(problem),
            None => Ok(()),
        },
        None => Ok(()),
    }
}

pub struct Identify;

impl JobKind for Identify {
    fn name(&self) -> &'static str {
        "identify"
    }

    fn description(&self) -> &'static str {
        "identify the model parameters of one arm (the result of `paracal identify --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "arm",
                "arm label; may be left out when the campaign has one arm",
            ),
            (
                "model",
                "serial, hybrid, ur5, ur10 or wam (default: the arm's model, else hybrid)",
            ),
            (
                "robot",
                "a serial robot of one's own: the robot description object that `--model-file` holds (replaces model)",
            ),
            (
                "fix",
                "parameters kept at nominal, e.g. \"dl1,dxaxis\" or [\"dl1\"]",
            ),
            (
                "free",
                "parameters identified that are fixed by default, e.g. \"dl4\"",
            ),
            (
                "effects",
                "effects added up front, e.g. [\"backlash_phi4\", \"transmission_phi4:3+5\"]",
            ),
            (
                "level",
                "calibration level; 2 (kinematic parameters) or 3 (the gravity sag of the stiffness model added, PARAGRIP arm)",
            ),
            (
                "residual",
                "l2 (Levenberg-Marquardt) or linf (Nelder-Mead); default l2",
            ),
            (
                "seed",
                "seed of the multi-start used when the first fit is poor; default 1",
            ),
            (
                "encoder_noise_deg",
                "encoder noise in deg (standard deviation) for the uncertainty: one value for every joint or one per joint, 0 for exact readings (default: the model's)",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        let mut req: IdentifyRequest = read_request(params)?;
        resolve_target(
            &mut req.arm,
            &mut req.model,
            req.robot.as_ref(),
            campaign,
            true,
        )?;
        let built = req.check().map_err(|e| e.to_string())?;
        check_layout(req.arm.as_deref(), built.model.as_ref(), campaign)?;
        if let Some(a) = campaign
            .arms
            .iter()
            .find(|a| Some(&a.label) == req.arm.as_ref())
        {
            if a.identification_rows == 0 {
                return Err(format!(
                    "arm {}: no rows with role 'identification' to identify from",
                    a.label
                ));
            }
        }
        serde_json::to_value(&req).map_err(|e| e.to_string())
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let req: IdentifyRequest = stored(params)?;
        ctx.progress.step(0.05, "reading the measurements")?;
        let campaign = ctx
            .campaign()?
            .ok_or_else(|| JobError::Failed("the campaign has no measurements".into()))?;
        ctx.progress.step(
            0.2,
            format!(
                "identifying arm {} ({} model, {})",
                req.arm.as_deref().unwrap_or("?"),
                req.model.as_deref().unwrap_or("hybrid"),
                req.residual.as_str()
            ),
        )?;
        let report = workflow::identify(&req, &campaign, &clock())
            .map_err(|e| JobError::Failed(e.to_string()))?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }
}

pub struct Diagnose;

impl JobKind for Diagnose {
    fn name(&self) -> &'static str {
        "diagnose"
    }

    fn description(&self) -> &'static str {
        "find what the model lacks, add it, report the error before and after (the result of \
         `paracal diagnose --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "arm",
                "arm label; may be left out when the campaign has one arm",
            ),
            (
                "model",
                "serial, hybrid, ur5, ur10 or wam (default: the arm's model, else hybrid)",
            ),
            (
                "robot",
                "a serial robot of one's own: the robot description object that `--model-file` holds (replaces model)",
            ),
            ("fix", "parameters kept at nominal"),
            ("free", "parameters identified that are fixed by default"),
            (
                "only",
                "candidate effects to try, e.g. [\"drift\", \"backlash_phi1\"]",
            ),
            (
                "cmm_noise_mm",
                "CMM noise per axis when known (default: from repeated cycles)",
            ),
            (
                "encoder_noise_deg",
                "encoder noise in deg (standard deviation): one value for every joint or one per joint, 0 for exact readings (default: the model's, scaled when the repeated cycles refute it)",
            ),
            ("folds", "cross-validation folds by pose, 2 to 20; default 5"),
            ("max_effects", "most effects to add; default 6"),
            ("seed", "seed of the fold assignment; default 1"),
            (
                "validate",
                "id of another campaign of the robot: an effect is kept only when it also improves it, base frame re-registered (unless validate_same_setup)",
            ),
            (
                "validate_same_setup",
                "true when the validate campaign was measured in this campaign's instrument setups: its base frames are the ones fitted here, not re-registered",
            ),
        ]
    }

    fn prepare(
        &self,
        mut params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        let validate = match params.remove("validate") {
            None | Some(Value::Null) => None,
            Some(Value::Number(n)) if n.as_i64().is_some_and(|i| i > 0) => n.as_i64(),
            Some(_) => {
                return Err("validate: the id of another campaign of the robot, e.g. 3".into())
            }
        };
        if validate == Some(campaign.id) {
            return Err(
                "validate: the campaign diagnosed itself; validate on another campaign of the \
                 robot"
                    .into(),
            );
        }
        let mut req: DiagnoseRequest = read_request(params)?;
        req.check_validation(validate.is_some())
            .map_err(|e| e.to_string())?;
        resolve_target(
            &mut req.arm,
            &mut req.model,
            req.robot.as_ref(),
            campaign,
            true,
        )?;
        let (built, _) = req.check().map_err(|e| e.to_string())?;
        check_layout(req.arm.as_deref(), built.model.as_ref(), campaign)?;
        let mut v = serde_json::to_value(&req).map_err(|e| e.to_string())?;
        if let (Some(id), Value::Object(m)) = (validate, &mut v) {
            m.insert("validate".into(), Value::from(id));
        }
        Ok(v)
    }

    fn validation_campaign(&self, params: &Value) -> Option<i64> {
        params.get("validate").and_then(Value::as_i64)
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let req = stored_diagnose_request(params).map_err(JobError::Failed)?;
        ctx.progress.step(0.05, "reading the measurements")?;
        let campaign = ctx
            .campaign()?
            .ok_or_else(|| JobError::Failed("the campaign has no measurements".into()))?;
        let other = ctx.validation_campaign()?;
        let validation = other
            .as_ref()
            .map(|(name, c)| workflow::ValidationCampaign {
                name: name.as_str(),
                campaign: c,
            });
        ctx.progress
            .step(0.1, "fitting the geometry and trying the candidate effects")?;
        // Cancelled between any two candidate fits, not only at the progress points.
        let threads = crate::parallel::Threads::default().with_cancel(ctx.progress.cancel_flag());
        let report = workflow::diagnose(&req, &campaign, validation, &threads, &clock()).map_err(
            |e| match e {
                WorkflowError::Failed(m) if m == kinematics::diagnose::CANCELLED => {
                    JobError::Cancelled
                }
                other => JobError::Failed(other.to_string()),
            },
        )?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }
}

/// The request of a stored `diagnose` job: its parameters without the validation campaign's
/// id, which `prepare` stored beside the request (read by the job itself and by `evaluate`
/// of the calibration it made).
fn stored_diagnose_request(params: &Value) -> Result<DiagnoseRequest, String> {
    let mut map = match params {
        Value::Object(m) => m.clone(),
        _ => return Err("stored diagnose parameters: not an object".into()),
    };
    map.remove("validate");
    serde_json::from_value(Value::Object(map)).map_err(|e| format!("diagnose parameters: {e}"))
}

/// The kinds whose result is a calibration that `evaluate` can apply.
pub const CALIBRATION_KINDS: &[&str] = &["identify", "diagnose"];

/// The calibration a finished job made: the `identify` result is itself a calibration
/// file; the `diagnose` result gives the geometry with the effects it found, on the base
/// model of its request.
pub fn calibration_of(kind: &str, params: &Value, result: &str) -> Result<CalibrationFile, String> {
    match kind {
        "identify" => serde_json::from_str(result).map_err(|e| format!("identify result: {e}")),
        "diagnose" => {
            let report: kinematics::diagnose::DiagnoseReport =
                serde_json::from_str(result).map_err(|e| format!("diagnose result: {e}"))?;
            let req = stored_diagnose_request(params)?;
            let base = req.model_choice().base_model().map_err(|e| e.to_string())?;
            Ok(report.calibration_file(base.as_ref()))
        }
        other => Err(format!(
            "a job of kind '{other}' makes no calibration; use an {} job",
            CALIBRATION_KINDS.join(" or ")
        )),
    }
}

pub struct Evaluate;

/// The `evaluate` job's stored parameters: the calibration's job id beside the request.
fn evaluate_params(params: &Value) -> Result<(i64, EvaluateRequest), String> {
    let mut map = match params {
        Value::Object(m) => m.clone(),
        _ => return Err("parameters: an object".into()),
    };
    let calibration = match map.remove("calibration") {
        Some(Value::Number(n)) if n.as_i64().is_some_and(|i| i > 0) => n.as_i64().unwrap_or(0),
        Some(_) => {
            return Err(
                "calibration: the id of a finished identify or diagnose job, e.g. 12".into(),
            )
        }
        None => return Err(
            "calibration: missing; the id of the identify or diagnose job whose result to evaluate"
                .into(),
        ),
    };
    Ok((calibration, read_request(map)?))
}

impl JobKind for Evaluate {
    fn name(&self) -> &'static str {
        "evaluate"
    }

    fn description(&self) -> &'static str {
        "the errors of a calibration (the result of an identify or diagnose job, of any \
         campaign) on this campaign's measurements, optionally with the base frame \
         re-registered (the result of `paracal evaluate --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "calibration",
                "id of the finished identify or diagnose job whose calibration to evaluate",
            ),
            (
                "arm",
                "arm label; may be left out when the campaign has one arm",
            ),
            (
                "rebase",
                "re-register the base frame (6 parameters) on this campaign first: true or false (default)",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        let (calibration, mut req) = evaluate_params(&Value::Object(params))?;
        // The calibration's model is checked against the arm's joint columns when the job
        // runs (its result is read then); here the arm is chosen.
        req.arm = pick_arm(req.arm.as_deref(), campaign, true)?;
        let mut v = serde_json::to_value(&req).map_err(|e| e.to_string())?;
        if let Value::Object(m) = &mut v {
            m.insert("calibration".into(), Value::from(calibration));
        }
        Ok(v)
    }

    fn calibration_job(&self, params: &Value) -> Option<i64> {
        params.get("calibration").and_then(Value::as_i64)
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let (id, req) = evaluate_params(params).map_err(JobError::Failed)?;
        let (kind, job_params, result) = ctx
            .calibration
            .as_ref()
            .ok_or_else(|| JobError::Failed(format!("calibration job {id} no longer exists")))?;
        let calib = calibration_of(kind, job_params, result)
            .map_err(|e| JobError::Failed(format!("calibration job {id}: {e}")))?;
        ctx.progress.step(0.1, "reading the measurements")?;
        let campaign = ctx
            .campaign()?
            .ok_or_else(|| JobError::Failed("the campaign has no measurements".into()))?;
        ctx.progress.step(
            0.3,
            format!(
                "evaluating the calibration of job {id}{}",
                if req.rebase {
                    " with the base frame re-registered"
                } else {
                    ""
                }
            ),
        )?;
        let report = workflow::evaluate(&calib, &campaign, &req)
            .map_err(|e| JobError::Failed(e.to_string()))?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }
}

// ---------------------------------------------------------------------------------------
// observability and select_poses
// ---------------------------------------------------------------------------------------

/// Checks shared by `observability` and `select_poses`; `count_key` is how the kind names
/// the number of poses to propose (`select`, `count`). The job stores the request.
fn prepare_observability(
    mut params: Map<String, Value>,
    campaign: &CampaignInfo,
    count_key: &str,
) -> Result<Value, String> {
    if count_key != "select" {
        if params.contains_key("select") {
            let takes: Vec<&str> = ObservabilityRequest::FIELDS
                .iter()
                .map(|f| if *f == "select" { count_key } else { f })
                .collect();
            return Err(format!(
                "unknown parameter(s) select; this kind takes {}",
                takes.join(", ")
            ));
        }
        if let Some(v) = params.remove(count_key) {
            params.insert("select".into(), v);
        }
    }
    let mut req: ObservabilityRequest =
        read_request(params).map_err(|e| e.replace("select", count_key))?;
    resolve_target(
        &mut req.arm,
        &mut req.model,
        req.robot.as_ref(),
        campaign,
        false,
    )?;
    let built = req
        .check()
        .map_err(|e| e.to_string().replace("select", count_key))?;
    check_layout(req.arm.as_deref(), built.model.as_ref(), campaign)?;
    serde_json::to_value(&req).map_err(|e| e.to_string())
}

fn run_observability(params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
    let req: ObservabilityRequest = stored(params)?;
    let built = req.check().map_err(|e| JobError::Failed(e.to_string()))?;
    ctx.progress.step(0.05, "reading the measurements")?;
    let campaign: Option<Campaign> = if req.arm.is_some() {
        ctx.campaign()?
    } else {
        None
    };
    let source = format!("campaign {} ({})", ctx.campaign_id, ctx.campaign_name);
    ctx.progress.step(
        0.1,
        format!(
            "choosing {} poses from {} candidates",
            req.select
                .map(|n| n.to_string())
                .unwrap_or_else(|| "as many".into()),
            req.candidates
        ),
    )?;
    let report = observability_report(
        built.model.as_ref(),
        &built.start,
        campaign
            .as_ref()
            .map(|c| (c, req.arm.as_deref(), source.as_str())),
        &req,
    )
    .map_err(JobError::Failed)?;
    ctx.progress.step(0.95, "storing the result")?;
    to_raw(&report)
}

pub struct ObservabilityKind;

impl JobKind for ObservabilityKind {
    fn name(&self) -> &'static str {
        "observability"
    }

    fn description(&self) -> &'static str {
        "observability indices O1..O5 of the campaign's identification poses (or of the \
         built-in boundary set when it has no measurements) and a better set proposed from \
         the workspace (the result of `paracal observability --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "arm",
                "arm label; may be left out when the campaign has one arm",
            ),
            (
                "model",
                "serial, hybrid, ur5, ur10 or wam (default: the arm's model, else hybrid); a serial robot proposes from the campaign's own poses",
            ),
            (
                "robot",
                "a serial robot of one's own: the robot description object that `--model-file` holds (replaces model)",
            ),
            ("fix", "parameters kept at nominal"),
            ("free", "parameters identified that are fixed by default"),
            ("select", "poses to propose (default: as many as analysed)"),
            (
                "candidates",
                "workspace grid candidates to choose from (default 2000)",
            ),
            (
                "min_distance_mm",
                "minimum distance between proposed poses (default 50)",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        prepare_observability(params, campaign, "select")
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        run_observability(params, ctx)
    }
}

pub struct SelectPoses;

impl JobKind for SelectPoses {
    fn name(&self) -> &'static str {
        "select_poses"
    }

    fn description(&self) -> &'static str {
        "choose `count` poses from a workspace grid that maximise O1 (exchange algorithm), \
         compared with the campaign's poses and the manual boundary set (the result of \
         `paracal observability --select COUNT --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "count",
                "poses to choose (default: as many as the campaign has)",
            ),
            (
                "candidates",
                "workspace grid candidates to choose from (default 2000)",
            ),
            (
                "min_distance_mm",
                "minimum distance between chosen poses (default 50)",
            ),
            (
                "arm",
                "arm label; may be left out when the campaign has one arm",
            ),
            (
                "model",
                "serial, hybrid, ur5, ur10 or wam (default: the arm's model, else hybrid); a serial robot chooses from the campaign's own poses",
            ),
            (
                "robot",
                "a serial robot of one's own: the robot description object that `--model-file` holds (replaces model)",
            ),
            ("fix", "parameters kept at nominal"),
            ("free", "parameters identified that are fixed by default"),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        prepare_observability(params, campaign, "count")
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        run_observability(params, ctx)
    }
}
