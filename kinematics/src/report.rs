//! The JSON shapes that scripts, the REST API and the dashboard rely on (issue: "JSON result of
//! `identify`"). Built here so the CLI, the server and the browser produce the same thing.

use serde::{Deserialize, Serialize};

use crate::accuracy::{error_stats, reference_accuracy, ErrorStats, ReferenceAccuracy, Sample};
use crate::identify::{Identification, Redundancy, Residual, SolverReport};
use crate::model::Model;
use crate::params::{ParamSpec, ParameterSet, Unit};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterReport {
    pub name: String,
    pub unit: Unit,
    pub value: f64,
    #[serde(default)]
    pub std: Option<f64>,
    #[serde(default)]
    pub free: bool,
}

/// Errors of one parameter set on one campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct AccuracyBlock {
    pub identification: ErrorStats,
    pub reference: ReferenceAccuracy,
}

pub fn accuracy_block(
    model: &dyn Model,
    p: &[f64],
    identification: &[Sample],
    reference: &[Sample],
) -> AccuracyBlock {
    AccuracyBlock {
        identification: error_stats(model, p, identification),
        reference: reference_accuracy(model, p, reference),
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    pub parameters: Vec<String>,
    pub matrix: Vec<Vec<f64>>,
}

/// Result of `paracal identify --json` (and of the server's `identify` job).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifyReport {
    pub model: String,
    /// Effects declared up front (`--effects`), with their configuration.
    #[serde(default)]
    pub effects: Vec<crate::effects::EffectSpec>,
    pub level: u8,
    pub residual: Residual,
    pub arm: String,
    pub parameters: Vec<ParameterReport>,
    pub identification: ErrorStats,
    pub reference: ReferenceAccuracy,
    pub nominal: AccuracyBlock,
    /// R2 (eq. 4.49) and R_inf (eq. 4.50) of the identification poses, mm.
    pub r2_mm: f64,
    pub rinf_mm: f64,
    /// Residual standard deviation per coordinate, mm.
    pub sigma_mm: f64,
    pub redundant: Vec<Redundancy>,
    pub correlation: Correlation,
    pub singular_values: Vec<f64>,
    pub solver: SolverReport,
    pub warnings: Vec<String>,
    /// Time of the identification itself (solver and statistics), ms.
    pub elapsed_ms: f64,
    /// The robot's description when it is not a built-in model (`--model-file`), so that
    /// this report is a calibration file `evaluate` can apply without the original file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<crate::mdh::RobotDescription>,
}

pub fn parameter_reports(set: &ParameterSet, std: Option<&[Option<f64>]>) -> Vec<ParameterReport> {
    set.specs
        .iter()
        .enumerate()
        .map(|(i, s)| ParameterReport {
            name: s.name.clone(),
            unit: s.unit,
            value: set.values[i],
            std: std.and_then(|v| v[i]),
            free: set.free[i],
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
pub fn identify_report(
    model: &dyn Model,
    level: u8,
    residual: Residual,
    arm: &str,
    start: &ParameterSet,
    id: &Identification,
    identification: &[Sample],
    reference: &[Sample],
    elapsed_ms: f64,
) -> IdentifyReport {
    let p = id.params.si();
    let after = accuracy_block(model, &p, identification, reference);
    let before = accuracy_block(model, &start.si(), identification, reference);
    let mut warnings = id.warnings.clone();
    if reference.is_empty() {
        warnings.push("no reference poses in the campaign: no ISO 9283 accuracy".into());
    }
    IdentifyReport {
        model: model.name().to_string(),
        effects: vec![],
        level,
        residual,
        arm: arm.to_string(),
        parameters: parameter_reports(&id.params, Some(&id.std)),
        identification: after.identification,
        reference: after.reference,
        nominal: before,
        r2_mm: id.r2_mm,
        rinf_mm: id.rinf_mm,
        sigma_mm: id.sigma_mm,
        redundant: id.redundant.clone(),
        correlation: Correlation {
            parameters: id.free_names.clone(),
            matrix: id
                .correlation
                .row_iter()
                .map(|r| r.iter().cloned().collect())
                .collect(),
        },
        singular_values: id.singular_values.clone(),
        solver: id.solver.clone(),
        warnings,
        elapsed_ms,
        robot: custom_robot(model),
    }
}

/// The description of a robot that is not built in, for reports and calibration files.
pub fn custom_robot(model: &dyn Model) -> Option<crate::mdh::RobotDescription> {
    let desc = model.robot_description()?;
    let builtin = crate::mdh::builtin(&desc.name);
    match builtin {
        Some(b) if b.description() == desc => None,
        _ => Some(desc.clone()),
    }
}

/// What a saved calibration file must contain: the model name and the parameter values (the
/// `identify` JSON has both, so it is itself a calibration file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    pub model: String,
    #[serde(default)]
    pub level: Option<u8>,
    /// Effects added to the model: names or specs (`{"name": "transmission_phi1",
    /// "orders": [2]}`).
    #[serde(default)]
    pub effects: Vec<EffectEntry>,
    /// The `diagnose` result writes the effects with their configuration here.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub effect_specs: Vec<crate::effects::EffectSpec>,
    pub parameters: Vec<ParameterReport>,
    /// The robot's description when it is not a built-in model (`--model-file`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<crate::mdh::RobotDescription>,
}

/// An effect in a calibration file: its bare name or its full spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum EffectEntry {
    Name(String),
    Spec(crate::effects::EffectSpec),
}

impl CalibrationFile {
    /// The effects with their configuration: `effect_specs` when present, else `effects`.
    pub fn effect_list(&self) -> Vec<crate::effects::EffectSpec> {
        if !self.effect_specs.is_empty() {
            return self.effect_specs.clone();
        }
        self.effects
            .iter()
            .map(|e| match e {
                EffectEntry::Name(n) => crate::effects::EffectSpec {
                    name: n.clone(),
                    orders: None,
                    t0_c: None,
                },
                EffectEntry::Spec(s) => s.clone(),
            })
            .collect()
    }
}

/// Builds the parameter set of `specs` from a calibration file's parameters, by name. Unknown
/// names, a name given twice and non-finite values are errors; parameters the file lacks
/// stay nominal.
pub fn parameters_from_file(
    specs: &[ParamSpec],
    params: &[ParameterReport],
) -> Result<ParameterSet, String> {
    let mut set = ParameterSet::nominal(specs);
    for (i, p) in params.iter().enumerate() {
        // Two values for one parameter: the later would win without a word.
        if params[..i].iter().any(|q| q.name == p.name) {
            return Err(format!("parameter {}: given twice in the file", p.name));
        }
        set.set(&p.name, p.value).map_err(|e| e.to_string())?;
        if let Some(i) = set.index_of(&p.name) {
            if specs[i].unit != p.unit {
                return Err(format!(
                    "parameter {}: unit {} in the file, the model uses {}",
                    p.name,
                    p.unit.symbol(),
                    specs[i].unit.symbol()
                ));
            }
            set.free[i] = p.free;
        }
    }
    Ok(set)
}

/// The robot parameters of `specs` (setup frames aside) that a calibration file does not
/// give, as a warning: they are taken as nominal, which a truncated or hand-written file
/// would otherwise do without a word.
pub fn missing_parameters_warning(specs: &[ParamSpec], file: &CalibrationFile) -> Option<String> {
    let missing: Vec<&str> = specs
        .iter()
        .map(|s| s.name.as_str())
        .filter(|n| !crate::setups::is_setup_parameter(n))
        .filter(|n| !file.parameters.iter().any(|p| p.name == *n))
        .collect();
    if missing.is_empty() {
        return None;
    }
    let shown: Vec<&str> = missing.iter().take(12).copied().collect();
    Some(format!(
        "the calibration file gives {} of the model's {} parameters; {} taken as nominal: {}{}",
        specs.len() - missing.len(),
        specs.len(),
        if missing.len() == 1 {
            "1 is"
        } else {
            "the others are"
        },
        shown.join(", "),
        if missing.len() > shown.len() {
            ", ..."
        } else {
            ""
        }
    ))
}

/// Result of `paracal evaluate --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluateReport {
    pub model: String,
    pub arm: String,
    pub identification: ErrorStats,
    pub reference: ReferenceAccuracy,
    pub nominal: AccuracyBlock,
    /// The base frame re-registered on this campaign (`evaluate --rebase`); `nominal` is
    /// then the nominal model with its base frame re-registered the same way.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rebase: Option<RebaseReport>,
    pub warnings: Vec<String>,
}

/// The base frame of `evaluate --rebase`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RebaseReport {
    /// Identification poses the frame was fitted to.
    pub poses: usize,
    /// The six base frame parameters with their standard deviation.
    pub parameters: Vec<ParameterReport>,
    /// RMS position error of the identification rows after the rebase, mm.
    pub rms_mm: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A calibration file with one parameter twice is refused: the later value would win
    /// without a word.
    #[test]
    fn a_parameter_given_twice_is_refused() {
        let hybrid = crate::model_by_name("hybrid").unwrap();
        let p = |value: f64| ParameterReport {
            name: "dl1".into(),
            unit: hybrid.parameters()[hybrid
                .parameters()
                .iter()
                .position(|s| s.name == "dl1")
                .unwrap()]
            .unit,
            value,
            std: None,
            free: true,
        };
        let e = parameters_from_file(hybrid.parameters(), &[p(1.0), p(2.0)]).unwrap_err();
        assert_eq!(e, "parameter dl1: given twice in the file");
        assert!(parameters_from_file(hybrid.parameters(), &[p(1.0)]).is_ok());
    }
}
