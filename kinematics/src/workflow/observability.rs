//! `observability`: the observability indices of a pose set (thesis 4.6) and a better set
//! proposed from the workspace.

use crate::accuracy::group_by_pose;
use crate::campaign::Campaign;
use crate::dataset::arm_data;
use crate::model::{Model, Observation};
use crate::observability::{observability, select_poses, Observability, SelectOptions};
use crate::paragrip::{boundary_poses_deg, Workspace};
use crate::params::ParameterSet;

/// The largest minimum distance between proposed poses: DATA.md bounds a TCP position to
/// 5000 mm from the origin, so no two are further apart than this.
pub const MAX_MIN_DISTANCE_MM: f64 = 10_000.0;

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

/// `paracal observability` and the `observability` / `select_poses` jobs: what to analyse
/// and what to propose. (The `select_poses` job calls `select` `count`.)
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservabilityRequest {
    /// Arm label; may be left out when the campaign has one arm.
    #[serde(deserialize_with = "super::request::label")]
    pub arm: Option<String>,
    /// A built-in model: serial, hybrid (the default), ur5, ur10, wam.
    pub model: Option<String>,
    /// A serial robot of one's own (what `--model-file` holds); replaces `model`.
    pub robot: Option<crate::mdh::RobotDescription>,
    /// Parameters kept at nominal.
    #[serde(deserialize_with = "super::request::names")]
    pub fix: Vec<String>,
    /// Parameters identified that are fixed by default.
    #[serde(deserialize_with = "super::request::names")]
    pub free: Vec<String>,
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
            arm: None,
            model: None,
            robot: None,
            fix: vec![],
            free: vec![],
            select: None,
            candidates: 2000,
            min_distance_mm: 50.0,
        }
    }
}

impl super::request::Request for ObservabilityRequest {
    const FIELDS: &'static [&'static str] = &[
        "arm",
        "model",
        "robot",
        "fix",
        "free",
        "select",
        "candidates",
        "min_distance_mm",
    ];
}

impl ObservabilityRequest {
    pub fn model_choice(&self) -> super::request::ModelChoice<'_> {
        super::request::ModelChoice {
            model: self.model.as_deref(),
            robot: self.robot.as_ref(),
            fix: &self.fix,
            free: &self.free,
            effects: &[],
            level: 2,
        }
    }

    /// Checks the request before any data is read; gives the model and its start.
    pub fn check(&self) -> Result<super::request::BuiltModel, super::WorkflowError> {
        use super::WorkflowError;
        if self.select == Some(0) {
            return Err(WorkflowError::field("select", "at least 1 pose"));
        }
        if self.candidates == 0 || self.candidates > 200_000 {
            return Err(WorkflowError::field("candidates", "between 1 and 200000"));
        }
        if !(self.min_distance_mm.is_finite()
            && (0.0..=MAX_MIN_DISTANCE_MM).contains(&self.min_distance_mm))
        {
            return Err(WorkflowError::field(
                "min_distance_mm",
                "between 0 and 10000 mm (two TCP positions within DATA.md's 5000 mm of the \
                 origin are at most that far apart)",
            ));
        }
        self.model_choice().build()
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
    if !(req.min_distance_mm.is_finite()
        && (0.0..=MAX_MIN_DISTANCE_MM).contains(&req.min_distance_mm))
    {
        return Err("min_distance_mm: between 0 and 10000 mm".into());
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
