//! `paracal observability`: how good a pose set is, and a better one.

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use kinematics::accuracy::group_by_pose;
use kinematics::campaign::Role;
use kinematics::dataset::arm_data;
use kinematics::observability::{observability, select_poses, Observability, SelectOptions};
use kinematics::paragrip::{boundary_poses_deg, Workspace};
use kinematics::Observation;

use super::{read_campaign, to_json, CliError, ModelArgs};

#[derive(Debug, Args)]
pub struct ObservabilityArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Campaign whose identification poses are analysed; without it, the built-in boundary set.
    pub campaign: Option<PathBuf>,
    #[arg(long)]
    pub arm: Option<String>,
    /// Number of poses to propose (default: as many as analysed).
    #[arg(long)]
    pub select: Option<usize>,
    /// Number of workspace grid candidates to choose from.
    #[arg(long, default_value_t = 2000)]
    pub candidates: usize,
    /// Minimum distance between proposed TCP positions, mm (0: no limit).
    #[arg(long, default_value_t = 50.0)]
    pub min_distance_mm: f64,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
pub struct PoseSetReport {
    pub poses_deg: Vec<Vec<f64>>,
    #[serde(flatten)]
    pub observability: Observability,
}

#[derive(Debug, Serialize)]
pub struct ObservabilityReport {
    pub model: String,
    pub source: String,
    pub current: PoseSetReport,
    pub proposed: PoseSetReport,
    pub proposed_exchanges: usize,
    pub boundary: PoseSetReport,
    pub candidates: usize,
    pub min_distance_mm: f64,
}

fn deg(o: &Observation) -> Vec<f64> {
    o.joints.iter().map(|q| q.to_degrees()).collect()
}

fn obs_deg(q: &[f64]) -> Observation {
    Observation::from_joints(q.iter().map(|d| d.to_radians()).collect())
}

pub fn run(a: ObservabilityArgs) -> Result<(), CliError> {
    let model = a.model.model()?;
    let start = a.model.start(model.as_ref())?;
    let p = start.si();
    let columns = start.free_indices();
    if columns.is_empty() {
        return Err(CliError::input("all parameters are fixed"));
    }
    let default_count = if model.name() == "serial" { 12 } else { 15 };
    let boundary: Vec<Observation> = boundary_poses_deg(default_count)
        .iter()
        .map(|q| obs_deg(q))
        .collect();
    let (source, current) = match &a.campaign {
        Some(path) => {
            let c = read_campaign(path)?;
            let data = arm_data(&c, a.arm.as_deref(), model.as_ref()).map_err(CliError::input)?;
            // One observation per pose (its first cycle); cycles add no new information.
            let poses: Vec<Observation> = group_by_pose(&data.identification)
                .into_iter()
                .map(|(_, g)| g[0].obs.clone())
                .collect();
            if poses.is_empty() {
                return Err(CliError::input(format!(
                    "{}: no {:?} poses",
                    path.display(),
                    Role::Identification
                )));
            }
            (path.display().to_string(), poses)
        }
        None => ("built-in boundary set".to_string(), boundary.clone()),
    };
    let count = a.select.unwrap_or(current.len());
    if !(a.min_distance_mm.is_finite() && a.min_distance_mm >= 0.0) {
        return Err(CliError::input(
            "--min-distance-mm must be a non-negative number",
        ));
    }
    if a.candidates == 0 || a.candidates > 200_000 {
        return Err(CliError::input("--candidates: between 1 and 200000"));
    }
    let grid: Vec<Observation> = Workspace::default()
        .grid_deg(a.candidates)
        .iter()
        .map(|q| obs_deg(q))
        .collect();
    let sel = select_poses(
        model.as_ref(),
        &p,
        &grid,
        &columns,
        &SelectOptions {
            count,
            min_distance_m: a.min_distance_mm * 1e-3,
            max_passes: 20,
        },
    )
    .map_err(CliError::input)?;
    let report = ObservabilityReport {
        model: model.name().to_string(),
        source,
        current: PoseSetReport {
            poses_deg: current.iter().map(deg).collect(),
            observability: observability(model.as_ref(), &p, &current, &columns),
        },
        proposed: PoseSetReport {
            poses_deg: sel.chosen.iter().map(|&i| deg(&grid[i])).collect(),
            observability: sel.observability,
        },
        proposed_exchanges: sel.exchanges,
        boundary: PoseSetReport {
            poses_deg: boundary.iter().map(deg).collect(),
            observability: observability(model.as_ref(), &p, &boundary, &columns),
        },
        candidates: grid.len(),
        min_distance_mm: a.min_distance_mm,
    };
    if a.json {
        println!("{}", to_json(&report));
    } else {
        print!("{}", text(&report));
    }
    Ok(())
}

fn text(r: &ObservabilityReport) -> String {
    let mut s = format!(
        "{} model, parameters: {}\n\n",
        r.model,
        r.current.observability.parameters.join(", ")
    );
    s.push_str("set                        poses  rank        O1          O2          O3          O4          O5\n");
    for (name, set) in [
        (r.source.as_str(), &r.current),
        ("proposed (max O1)", &r.proposed),
        ("boundary (manual)", &r.boundary),
    ] {
        let o = &set.observability;
        let i = &o.indices;
        s.push_str(&format!(
            "{:<26} {:>5} {:>5} {:>11.4e} {:>11.4e} {:>11.4e} {:>11.4e} {:>11.4e}\n",
            truncate(name, 26),
            o.poses,
            o.rank,
            i.o1,
            i.o2,
            i.o3,
            i.o4,
            i.o5
        ));
    }
    s.push_str(&format!(
        "\nproposed poses (phi0, phi1, phi4 deg), from {} candidates, min distance {} mm:\n",
        r.candidates, r.min_distance_mm
    ));
    for q in &r.proposed.poses_deg {
        s.push_str(&format!("  {:8.2} {:8.2} {:8.2}\n", q[0], q[1], q[2]));
    }
    s
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let tail: String = s
            .chars()
            .rev()
            .take(n - 1)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        format!("…{tail}")
    }
}
