//! `paracal observability`: how good a pose set is, and a better one.

use std::path::{Path, PathBuf};

use clap::Args;

use kinematics::workflow::{observability_report, ObservabilityReport, ObservabilityRequest};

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
    /// Workspace grid candidates to choose from, at least: the grid is the smallest k x k x k
    /// lattice of joint angles with this many points inside the workspace, so the report's
    /// count is a little higher (2310 for 2000). A serial robot's candidates are the
    /// campaign's own poses.
    #[arg(long, default_value_t = 2000)]
    pub candidates: usize,
    /// Minimum distance between proposed TCP positions, mm (0: no limit).
    #[arg(long, default_value_t = 50.0)]
    pub min_distance_mm: f64,
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ObservabilityArgs) -> Result<(), CliError> {
    let req = ObservabilityRequest {
        arm: a.arm.clone(),
        model: a.model.model_name(),
        robot: a.model.robot()?,
        fix: a.model.fix(),
        free: a.model.free(),
        select: a.select,
        candidates: a.candidates,
        min_distance_mm: a.min_distance_mm,
    };
    // The request is checked before the campaign is read, as the job checks it.
    let built = req
        .check()
        .map_err(|e| super::workflow_error(e, a.campaign.as_deref().unwrap_or(Path::new(""))))?;
    let campaign = match &a.campaign {
        Some(path) => Some((read_campaign(path)?, path.display().to_string())),
        None => None,
    };
    let report = observability_report(
        built.model.as_ref(),
        &built.start,
        campaign
            .as_ref()
            .map(|(c, name)| (c, a.arm.as_deref(), name.as_str())),
        &req,
    )
    .map_err(CliError::input)?;
    if a.json {
        outln!("{}", to_json(&report));
    } else {
        out!("{}", text(&report));
    }
    Ok(())
}

fn text(r: &ObservabilityReport) -> String {
    let mut s = format!(
        "{} model, parameters: {}\n\n",
        r.model,
        r.current.observability.parameters.join(", ")
    );
    s.push_str(
        "set                        poses  rank        O1          O2          O3          O4          O5\n",
    );
    let mut sets = vec![
        (r.source.as_str(), &r.current),
        ("proposed (max O1)", &r.proposed),
    ];
    if let Some(b) = &r.boundary {
        sets.push(("boundary (manual)", b));
    }
    for (name, set) in sets {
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
    let from = if r.boundary.is_some() {
        "the workspace grid"
    } else {
        "the campaign's poses"
    };
    s.push_str(&format!(
        "\nproposed poses (joints in deg), {} of {} candidates from {from}, min distance {} mm:\n",
        r.proposed.poses_deg.len(),
        r.candidates,
        r.min_distance_mm
    ));
    for q in &r.proposed.poses_deg {
        let row: Vec<String> = q.iter().map(|v| format!("{v:8.2}")).collect();
        s.push_str(&format!("  {}\n", row.join(" ")));
    }
    s
}

fn truncate(s: &str, n: usize) -> String {
    let count = s.chars().count();
    if count <= n {
        s.to_string()
    } else {
        let tail: String = s.chars().skip(count - (n - 1)).collect();
        format!("…{tail}")
    }
}
