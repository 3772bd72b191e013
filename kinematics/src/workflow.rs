//! The end-to-end steps behind the CLI commands and the server's jobs, so both give the same
//! result for the same file. Timing is left to the caller (no clock on wasm32).

use crate::accuracy::group_by_pose;
use crate::campaign::Campaign;
use crate::dataset::arm_data;
use crate::identify::{identify_with_replicates, IdentifyOptions};
use crate::model::{Model, Observation};
use crate::observability::{observability, select_poses, Observability, SelectOptions};
use crate::paragrip::{boundary_poses_deg, Workspace};
use crate::params::ParameterSet;
use crate::report::{
    accuracy_block, identify_report, EvaluateReport, IdentifyReport, RebaseReport,
};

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
    let replicates: Vec<_> = data
        .identification
        .iter()
        .chain(&data.reference)
        .cloned()
        .collect();
    let id = identify_with_replicates(model, start, &data.identification, &replicates, opts)
        .map_err(|e| e.to_string())?;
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
) -> Result<(ParameterSet, RebaseReport), String> {
    let base = base_frame_parameters(model)?;
    let poses = group_by_pose(samples).len();
    if poses < base.len() {
        return Err(format!(
            "--rebase: {poses} identification poses; re-registering the base frame ({} \
             parameters) needs at least {}",
            base.len(),
            base.len()
        ));
    }
    let mut start = params.clone();
    start.free.iter_mut().for_each(|f| *f = false);
    for n in &base {
        start.set_free(n, true).map_err(|e| e.to_string())?;
    }
    let id = crate::identify::identify(model, &start, samples, &IdentifyOptions::default())
        .map_err(|e| format!("--rebase: {e}"))?;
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
) -> Result<EvaluateReport, String> {
    let data = arm_data(campaign, arm, model)?;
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

/// One pose set with its observability.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseSetReport {
    pub poses_deg: Vec<Vec<f64>>,
    #[serde(flatten)]
    pub observability: Observability,
}

/// Result of `paracal observability --json` and of the `observability` / `select_poses` jobs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObservabilityReport {
    pub model: String,
    /// Where the analysed poses come from (a campaign, or the built-in boundary set).
    pub source: String,
    pub current: PoseSetReport,
    /// The set chosen from the workspace grid that maximises O1.
    pub proposed: PoseSetReport,
    pub proposed_exchanges: usize,
    /// The thesis-style manual boundary set, for comparison (PARAGRIP arms; a serial robot
    /// has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary: Option<PoseSetReport>,
    pub candidates: usize,
    pub min_distance_mm: f64,
}

/// What to analyse and what to propose.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservabilityRequest {
    /// Number of poses to propose; `None`: as many as analysed.
    pub select: Option<usize>,
    /// Workspace grid candidates to choose from.
    pub candidates: usize,
    /// Minimum distance between proposed TCP positions, mm.
    pub min_distance_mm: f64,
}

impl Default for ObservabilityRequest {
    fn default() -> Self {
        ObservabilityRequest {
            select: None,
            candidates: 2000,
            min_distance_mm: 50.0,
        }
    }
}

fn obs_deg(q: &[f64]) -> Observation {
    Observation::from_joints(q.iter().map(|d| d.to_radians()).collect())
}

fn deg(o: &Observation) -> Vec<f64> {
    o.joints.iter().map(|q| q.to_degrees()).collect()
}

/// Observability of a campaign's identification poses (one per pose label; cycles add no
/// information) or, without a campaign, of the built-in boundary set; and a proposed set from
/// the workspace grid that maximises O1 (thesis 4.6).
pub fn observability_report(
    model: &dyn Model,
    start: &ParameterSet,
    campaign: Option<(&Campaign, Option<&str>, &str)>,
    req: &ObservabilityRequest,
) -> Result<ObservabilityReport, String> {
    let p = start.si();
    let columns = start.free_indices();
    if columns.is_empty() {
        return Err("all parameters are fixed".into());
    }
    if !(req.min_distance_mm.is_finite() && req.min_distance_mm >= 0.0) {
        return Err("min_distance_mm must be a non-negative number".into());
    }
    if req.candidates == 0 || req.candidates > 200_000 {
        return Err("candidates: between 1 and 200000".into());
    }
    let paragrip = model.joint_names() == crate::paragrip::JOINTS;
    if !paragrip {
        return serial_observability_report(model, &p, &columns, campaign, req);
    }
    let default_count = if model.name() == "serial" { 12 } else { 15 };
    let boundary: Vec<Observation> = boundary_poses_deg(default_count)
        .iter()
        .map(|q| obs_deg(q))
        .collect();
    let (source, current) = match campaign {
        Some((c, arm, name)) => {
            let data = arm_data(c, arm, model)?;
            let poses: Vec<Observation> = group_by_pose(&data.identification)
                .into_iter()
                .map(|(_, g)| g[0].obs.clone())
                .collect();
            if poses.is_empty() {
                return Err(format!("{name}: no identification poses"));
            }
            (name.to_string(), poses)
        }
        None => ("built-in boundary set".to_string(), boundary.clone()),
    };
    let count = req.select.unwrap_or(current.len());
    let grid: Vec<Observation> = Workspace::default()
        .grid_deg(req.candidates)
        .iter()
        .map(|q| obs_deg(q))
        .collect();
    let sel = select_poses(
        model,
        &p,
        &grid,
        &columns,
        &SelectOptions {
            count,
            min_distance_m: req.min_distance_mm * 1e-3,
            max_passes: 20,
        },
    )?;
    Ok(ObservabilityReport {
        model: model.name().to_string(),
        source,
        current: PoseSetReport {
            poses_deg: current.iter().map(deg).collect(),
            observability: observability(model, &p, &current, &columns),
        },
        proposed: PoseSetReport {
            poses_deg: sel.chosen.iter().map(|&i| deg(&grid[i])).collect(),
            observability: sel.observability,
        },
        proposed_exchanges: sel.exchanges,
        boundary: Some(PoseSetReport {
            poses_deg: boundary.iter().map(deg).collect(),
            observability: observability(model, &p, &boundary, &columns),
        }),
        candidates: grid.len(),
        min_distance_mm: req.min_distance_mm,
    })
}

/// A serial robot has no workspace model here, so the candidates are the campaign's own
/// identification poses (one per label): the proposal says which of the poses measured are
/// worth measuring again, or which few to keep when a campaign must be short. Default size:
/// twice the free parameters (at most all poses).
fn serial_observability_report(
    model: &dyn Model,
    p: &[f64],
    columns: &[usize],
    campaign: Option<(&Campaign, Option<&str>, &str)>,
    req: &ObservabilityRequest,
) -> Result<ObservabilityReport, String> {
    let Some((c, arm, name)) = campaign else {
        return Err(format!(
            "the {} model has no workspace to propose poses from: give a campaign, whose \
             poses are then the candidates",
            model.name()
        ));
    };
    let data = arm_data(c, arm, model)?;
    let poses: Vec<Observation> = group_by_pose(&data.identification)
        .into_iter()
        .map(|(_, g)| g[0].obs.clone())
        .collect();
    if poses.is_empty() {
        return Err(format!("{name}: no identification poses"));
    }
    let count = req.select.unwrap_or(2 * columns.len()).min(poses.len());
    let sel = select_poses(
        model,
        p,
        &poses,
        columns,
        &SelectOptions {
            count,
            min_distance_m: req.min_distance_mm * 1e-3,
            max_passes: 20,
        },
    )?;
    Ok(ObservabilityReport {
        model: model.name().to_string(),
        source: name.to_string(),
        current: PoseSetReport {
            poses_deg: poses.iter().map(deg).collect(),
            observability: observability(model, p, &poses, columns),
        },
        proposed: PoseSetReport {
            poses_deg: sel.chosen.iter().map(|&i| deg(&poses[i])).collect(),
            observability: sel.observability,
        },
        proposed_exchanges: sel.exchanges,
        boundary: None,
        candidates: poses.len(),
        min_distance_mm: req.min_distance_mm,
    })
}

/// Diagnoses one arm of a campaign ([`crate::diagnose`]). `elapsed_ms` is left to the caller.
pub fn diagnose_campaign(
    model: &dyn Model,
    start: &ParameterSet,
    campaign: &Campaign,
    arm: Option<&str>,
    opts: &crate::diagnose::DiagnoseOptions,
    runner: &dyn crate::diagnose::CandidateRunner,
) -> Result<crate::diagnose::DiagnoseReport, String> {
    let data = arm_data(campaign, arm, model)?;
    crate::diagnose::diagnose(
        model,
        start,
        &data.arm,
        &data.identification,
        &data.reference,
        opts,
        runner,
    )
}

/// The model a calibration file describes: its base model and the effects it lists.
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
                    "level 3: the stiffness model exists for the PARAGRIP arm only, not for {}",
                    model.name()
                ));
            }
            Ok(Box::new(crate::stiffness::level3::WithGravity::new(
                model,
                crate::stiffness::arm::ArmStiffness::default(),
            )))
        }
        other => Err(format!(
            "level {other}: 2 (kinematic parameters) or 3 (with the gravity sag)"
        )),
    }
}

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
    model_at_level(model, file.level.unwrap_or(2))
}
