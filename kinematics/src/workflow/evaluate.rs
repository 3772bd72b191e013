//! `evaluate`: the errors of a saved calibration on a campaign, optionally with the base
//! frame re-registered first (a campaign measured with the instrument set up elsewhere).

use serde::{Deserialize, Serialize};

use super::request::{self, WorkflowError};
use crate::accuracy::group_by_pose;
use crate::campaign::Campaign;
use crate::dataset::arm_data;
use crate::identify::IdentifyOptions;
use crate::model::Model;
use crate::params::ParameterSet;
use crate::report::{
    accuracy_block, parameters_from_file, CalibrationFile, EvaluateReport, RebaseReport,
};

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

/// The model a calibration file describes and its parameter values.
pub fn calibrated_model(
    file: &CalibrationFile,
) -> Result<(Box<dyn Model>, ParameterSet), WorkflowError> {
    let model =
        super::model_from_calibration(file).map_err(|m| WorkflowError::field("calibration", m))?;
    let params = parameters_from_file(model.parameters(), &file.parameters)
        .map_err(|m| WorkflowError::field("calibration", m))?;
    Ok((model, params))
}

/// `paracal evaluate`: the calibration's errors on the campaign (all its rows; reference
/// poses by ISO 9283), beside the nominal model's.
pub fn evaluate(
    calibration: &CalibrationFile,
    campaign: &Campaign,
    req: &EvaluateRequest,
) -> Result<EvaluateReport, WorkflowError> {
    let (model, params) = calibrated_model(calibration)?;
    evaluate_campaign_rebased(
        model.as_ref(),
        &params,
        campaign,
        req.arm.as_deref(),
        req.rebase,
    )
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

/// The six parameters that place a model's base frame in the measuring instrument's frame:
/// the base translation and rotation of a serial chain (`base.x` .. `base.rz`); for the
/// PARAGRIP arm the offset `dx, dy, dz`, the tilts `dalpha, dbeta` and, about the vertical
/// axis, `dphi0` (a turn of the base and an offset of joint D0 are the same motion).
pub fn base_frame_parameters(model: &dyn Model) -> Result<Vec<String>, String> {
    let names: Vec<&str> = model.parameters().iter().map(|s| s.name.as_str()).collect();
    for set in [
        &[
            "base.x", "base.y", "base.z", "base.rx", "base.ry", "base.rz",
        ][..],
        &["dx", "dy", "dz", "dalpha", "dbeta", "dphi0"][..],
    ] {
        if set.iter().all(|n| names.contains(n)) {
            return Ok(set.iter().map(|s| s.to_string()).collect());
        }
    }
    Err(format!(
        "model {}: no base frame parameters (base.x .. base.rz or dx, dy, dz, dalpha, dbeta, \
         dphi0) to re-register",
        model.name()
    ))
}

/// `params` with only its base frame identified anew on `samples`: the robot's parameters
/// kept, the instrument's setup re-registered.
fn rebase(
    model: &dyn Model,
    params: &ParameterSet,
    samples: &[crate::accuracy::Sample],
) -> Result<(ParameterSet, RebaseReport), WorkflowError> {
    let base = base_frame_parameters(model).map_err(|m| WorkflowError::field("rebase", m))?;
    let poses = group_by_pose(samples).len();
    if poses < base.len() {
        return Err(WorkflowError::field(
            "rebase",
            format!(
                "{poses} identification poses; re-registering the base frame ({} \
                 parameters) needs at least {}",
                base.len(),
                base.len()
            ),
        ));
    }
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
/// campaign's identification rows (6 parameters, [`base_frame_parameters`]), for the
/// calibration and for the nominal model alike, so that a campaign measured with the
/// instrument set up elsewhere shows the robot's error and not the setup's.
pub fn evaluate_campaign_rebased(
    model: &dyn Model,
    params: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
    rebase_frame: bool,
) -> Result<EvaluateReport, WorkflowError> {
    let data = arm_data(campaign, arm, model).map_err(WorkflowError::Campaign)?;
    let mut params = params.clone();
    let mut nominal = ParameterSet::nominal(model.parameters());
    let mut rebase_report = None;
    if rebase_frame {
        let (p, r) = rebase(model, &params, &data.identification)?;
        params = p;
        rebase_report = Some(r);
        nominal = rebase(model, &nominal, &data.identification)?.0;
    }
    let after = accuracy_block(model, &params.si(), &data.identification, &data.reference);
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
