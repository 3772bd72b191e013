//! The end-to-end steps behind the CLI commands and the server's jobs, so both give the same
//! result for the same file. Timing is left to the caller (no clock on wasm32).

use crate::campaign::Campaign;
use crate::dataset::arm_data;
use crate::identify::{identify, IdentifyOptions};
use crate::model::Model;
use crate::params::ParameterSet;
use crate::report::{accuracy_block, identify_report, EvaluateReport, IdentifyReport};

/// Identifies one arm of a campaign at level 2. `elapsed_ms` of the result is 0; the caller
/// times this call.
pub fn identify_campaign(
    model: &dyn Model,
    start: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
    opts: &IdentifyOptions,
) -> Result<IdentifyReport, String> {
    let data = arm_data(campaign, arm, model)?;
    if data.identification.is_empty() {
        return Err(format!(
            "arm {}: no rows with role 'identification' to identify from",
            data.arm
        ));
    }
    let id = identify(model, start, &data.identification, opts).map_err(|e| e.to_string())?;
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

/// Errors of a saved parameter set on a campaign (all its rows; reference poses by ISO 9283).
pub fn evaluate_campaign(
    model: &dyn Model,
    params: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
) -> Result<EvaluateReport, String> {
    let data = arm_data(campaign, arm, model)?;
    let after = accuracy_block(model, &params.si(), &data.identification, &data.reference);
    let nominal = ParameterSet::nominal(model.parameters());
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
        warnings,
    })
}
