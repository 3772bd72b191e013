//! `evaluate`: the errors of a saved calibration on a campaign, optionally with the base
//! frame re-registered first (a campaign measured with the instrument set up elsewhere).

use serde::{Deserialize, Serialize};

use super::request::{self, WorkflowError};
use crate::accuracy::{group_by_pose, Sample};
use crate::campaign::Campaign;
use crate::dataset::{arm_data, ArmData};
use crate::effects::map_by_name;
use crate::identify::IdentifyOptions;
use crate::model::Model;
use crate::params::ParameterSet;
use crate::report::{
    accuracy_block, parameters_from_file, CalibrationFile, EvaluateReport, ParameterReport,
    RebaseReport,
};
pub use crate::setups::base_frame_parameters;
use crate::setups::{frames_of, is_setup_parameter, setup_parameter_names, SetupFrames};

/// What `paracal evaluate` and the `evaluate` job take besides the calibration and the
/// campaign.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluateRequest {
    /// Arm label, when the campaign holds several arms.
    #[serde(deserialize_with = "request::label")]
    pub arm: Option<String>,
    /// Re-register the base frame (6 parameters) on the campaign's identification rows
    /// first, for the calibration and the nominal model alike.
    pub rebase: bool,
}

impl request::Request for EvaluateRequest {
    const FIELDS: &'static [&'static str] = &["arm", "rebase"];
}

/// The model a calibration file describes and its parameter values. Setup frames
/// (`setup.<label>.*`) belong to the campaign the calibration was made on and are left out.
pub fn calibrated_model(
    file: &CalibrationFile,
) -> Result<(Box<dyn Model>, ParameterSet), WorkflowError> {
    let model =
        super::model_from_calibration(file).map_err(|m| WorkflowError::field("calibration", m))?;
    let robot_params: Vec<ParameterReport> = file
        .parameters
        .iter()
        .filter(|p| !is_setup_parameter(&p.name))
        .cloned()
        .collect();
    let params = parameters_from_file(model.parameters(), &robot_params)
        .map_err(|m| WorkflowError::field("calibration", m))?;
    Ok((model, params))
}

/// `model` as measured from the arm's setups: itself for one setup, else with a frame per
/// further setup ([`SetupFrames`]); `params` mapped onto it by name (new frames at zero).
pub fn with_setup_frames(
    model: Box<dyn Model>,
    params: &ParameterSet,
    setups: &[String],
) -> Result<ModelWithStart, WorkflowError> {
    if setups.len() < 2 {
        return Ok((model, params.clone()));
    }
    let wrapped = SetupFrames::new(model, setups.to_vec()).map_err(WorkflowError::Campaign)?;
    let specs = wrapped.parameters().to_vec();
    let mut set = ParameterSet::nominal(&specs);
    set.values = map_by_name(&params.specs, &params.values, &specs);
    for (i, s) in specs.iter().enumerate() {
        if let Some(j) = params.index_of(&s.name) {
            set.free[i] = params.free[j];
        }
    }
    Ok((Box::new(wrapped), set))
}

/// A model and its parameters.
pub type ModelWithStart = (Box<dyn Model>, ParameterSet);

/// [`with_setup_frames`] for a borrowed model, for the functions that take one: None for a
/// single setup, else its copy wrapped. A model that cannot copy itself (one with effects
/// added) is refused rather than rebuilt by name without them.
pub(crate) fn copy_with_setup_frames(
    model: &dyn Model,
    params: &ParameterSet,
    setups: &[String],
) -> Result<Option<ModelWithStart>, WorkflowError> {
    if setups.len() < 2 {
        return Ok(None);
    }
    let own = model.boxed_clone().ok_or_else(|| {
        WorkflowError::Failed(format!(
            "model {} cannot be copied to add the setups' frames; use the request functions",
            model.name()
        ))
    })?;
    with_setup_frames(own, params, setups).map(Some)
}

/// Each setup needs as many identification poses as its frame has parameters.
pub fn check_setup_poses(samples: &[Sample], setups: &[String]) -> Result<(), WorkflowError> {
    if setups.len() < 2 {
        return Ok(());
    }
    for (k, label) in setups.iter().enumerate() {
        let of_setup: Vec<Sample> = samples
            .iter()
            .filter(|s| s.obs.setup == k)
            .cloned()
            .collect();
        let poses = group_by_pose(&of_setup).len();
        if poses < 6 {
            return Err(WorkflowError::Campaign(format!(
                "setup {label}: {poses} identification poses; its base frame (6 parameters) \
                 needs at least 6"
            )));
        }
    }
    Ok(())
}

/// `paracal evaluate`: the calibration's errors on the campaign (all its rows; reference
/// poses by ISO 9283), beside the nominal model's. A campaign of several setups needs the
/// calibration's frames of them (a calibration made on that campaign) or `rebase`.
pub fn evaluate(
    calibration: &CalibrationFile,
    campaign: &Campaign,
    req: &EvaluateRequest,
) -> Result<EvaluateReport, WorkflowError> {
    let (model, params) = calibrated_model(calibration)?;
    let data =
        arm_data(campaign, req.arm.as_deref(), model.as_ref()).map_err(WorkflowError::Campaign)?;
    let mut notes = calibration_notes(calibration, model.as_ref(), &data);
    notes.extend(super::orientation_unused(campaign, &data.arm));
    let (model, mut params) = with_setup_frames(model, &params, &data.setups)?;
    if data.setups.len() > 1 {
        let mut missing = Vec::new();
        for label in &data.setups[1..] {
            for name in setup_parameter_names(label) {
                match calibration.parameters.iter().find(|p| p.name == name) {
                    Some(p) => params
                        .set(&name, p.value)
                        .map_err(|e| WorkflowError::field("calibration", e.to_string()))?,
                    None => {
                        if !missing.contains(label) {
                            missing.push(label.clone());
                        }
                    }
                }
            }
        }
        if !missing.is_empty() && !req.rebase {
            return Err(WorkflowError::field(
                "rebase",
                format!(
                    "the campaign's setups {} have no base frame in the calibration; \
                     re-register them with rebase",
                    missing.join(", ")
                ),
            ));
        }
    }
    let mut report = evaluate_data(model.as_ref(), &params, data, req.rebase)?;
    report.warnings.extend(notes);
    Ok(report)
}

/// What a calibration file leaves to assumption on this campaign: parameters it does not
/// give, and effects whose column the campaign lacks (no correction from them there).
fn calibration_notes(
    calibration: &CalibrationFile,
    model: &dyn Model,
    data: &ArmData,
) -> Vec<String> {
    let mut notes: Vec<String> =
        crate::report::missing_parameters_warning(model.parameters(), calibration)
            .into_iter()
            .collect();
    let joints = model.joint_names();
    notes.extend(super::column_notes(
        &calibration.effect_list(),
        &joints,
        data,
        "the campaign",
    ));
    notes
}

/// Errors of a saved parameter set on a campaign (all its rows; reference poses by ISO 9283).
pub fn evaluate_campaign(
    model: &dyn Model,
    params: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
) -> Result<EvaluateReport, WorkflowError> {
    evaluate_campaign_rebased(model, params, campaign, arm, false)
}

/// `params` with only the setups' frames identified anew on `samples`: the robot's
/// parameters kept, the instrument's setups re-registered.
fn rebase(
    model: &dyn Model,
    params: &ParameterSet,
    samples: &[Sample],
    setups: &[String],
) -> Result<(ParameterSet, RebaseReport), WorkflowError> {
    let frames = frames_of(model, setups).map_err(|m| WorkflowError::field("rebase", m))?;
    let base: Vec<String> = frames.concat();
    let poses = group_by_pose(samples).len();
    if poses < 6 {
        return Err(WorkflowError::field(
            "rebase",
            format!(
                "{poses} identification poses; re-registering the base frame (6 parameters) \
                 needs at least 6"
            ),
        ));
    }
    check_setup_poses(samples, setups)
        .map_err(|e| WorkflowError::field("rebase", e.to_string()))?;
    let mut start = params.clone();
    start.free.iter_mut().for_each(|f| *f = false);
    for n in &base {
        start
            .set_free(n, true)
            .map_err(|e| WorkflowError::Failed(e.to_string()))?;
    }
    let id = crate::identify::identify(model, &start, samples, &IdentifyOptions::default())
        .map_err(|e| WorkflowError::Failed(format!("re-registering the base frame: {e}")))?;
    let rms = crate::accuracy::error_stats(model, &id.params.si(), samples).rms_mm;
    let all = crate::report::parameter_reports(&id.params, Some(&id.std));
    let parameters = all.into_iter().filter(|p| base.contains(&p.name)).collect();
    Ok((
        id.params.clone(),
        RebaseReport {
            poses,
            parameters,
            rms_mm: rms,
        },
    ))
}

/// As [`evaluate_campaign`]; with `rebase` the base frame is first re-registered on the
/// campaign's identification rows (6 parameters, [`base_frame_parameters`]; 6 more per
/// further setup), for the calibration and for the nominal model alike, so that a campaign
/// measured with the instrument set up elsewhere shows the robot's error and not the
/// setup's. A campaign of several setups needs `rebase` here (`params` has no frames of its
/// setups).
pub fn evaluate_campaign_rebased(
    model: &dyn Model,
    params: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
    rebase_frame: bool,
) -> Result<EvaluateReport, WorkflowError> {
    let data = arm_data(campaign, arm, model).map_err(WorkflowError::Campaign)?;
    if data.setups.len() > 1 {
        if !rebase_frame {
            return Err(WorkflowError::field(
                "rebase",
                format!(
                    "the campaign has {} setups; their base frames are re-registered with rebase",
                    data.setups.len()
                ),
            ));
        }
        if let Some((wrapped, p)) = copy_with_setup_frames(model, params, &data.setups)? {
            return evaluate_data(wrapped.as_ref(), &p, data, true);
        }
    }
    evaluate_data(model, params, data, rebase_frame)
}

fn evaluate_data(
    model: &dyn Model,
    params: &ParameterSet,
    data: ArmData,
    rebase_frame: bool,
) -> Result<EvaluateReport, WorkflowError> {
    let mut params = params.clone();
    let mut nominal = ParameterSet::nominal(model.parameters());
    let mut rebase_report = None;
    if rebase_frame {
        let (p, r) = rebase(model, &params, &data.identification, &data.setups)?;
        params = p;
        rebase_report = Some(r);
        nominal = rebase(model, &nominal, &data.identification, &data.setups)?.0;
    }
    // Where the calibration's linkage cannot close, its error is not a number: say where,
    // as identify does, instead of statistics over NaN.
    let p = params.si();
    let open: Vec<String> = data
        .identification
        .iter()
        .chain(&data.reference)
        .filter(|s| !model.position(&p, &s.obs).iter().all(|v| v.is_finite()))
        .map(|s| format!("{} (cycle {})", s.pose, s.cycle))
        .collect();
    if !open.is_empty() {
        let shown: Vec<&str> = open.iter().take(10).map(String::as_str).collect();
        return Err(WorkflowError::field(
            "params",
            format!(
                "the calibration has no solution at {} of the campaign's measurements, e.g. \
                 {} (the four-bar linkage cannot close with these parameters); check the \
                 calibration file",
                open.len(),
                shown.join(", ")
            ),
        ));
    }
    let after = accuracy_block(model, &p, &data.identification, &data.reference);
    let before = accuracy_block(model, &nominal.si(), &data.identification, &data.reference);
    let mut warnings = Vec::new();
    if data.reference.is_empty() {
        warnings.push("no reference poses in the campaign: no ISO 9283 accuracy".into());
    }
    if data.identification.is_empty() {
        warnings.push("no identification poses in the campaign".into());
    }
    Ok(EvaluateReport {
        model: model.name().to_string(),
        arm: data.arm,
        identification: after.identification,
        reference: after.reference,
        nominal: before,
        rebase: rebase_report,
        warnings,
    })
}
