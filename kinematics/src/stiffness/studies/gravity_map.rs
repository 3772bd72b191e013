//! The gravity sag map over the workspace (thesis 5.5, Figure 5-24).

use super::*;

/// Minimum, mean and maximum (mm) over the valid poses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub min: f64,
    pub mean: f64,
    pub max: f64,
}

impl Stats {
    fn of(v: &[f64]) -> Option<Stats> {
        if v.is_empty() {
            return None;
        }
        Some(Stats {
            min: v.iter().cloned().fold(f64::INFINITY, f64::min),
            mean: v.iter().sum::<f64>() / v.len() as f64,
            max: v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// One pose of the gravity map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SagPose {
    /// phi0, phi1, phi4, deg.
    pub joints_deg: [f64; 3],
    /// Nominal TCP position, mm (arm base frame).
    pub tcp_mm: [f64; 3],
    /// TCP displacement under the arm's own weight, mm; `null` when invalid.
    pub sag_mm: Option<[f64; 3]>,
    /// |sag z|, mm.
    pub vertical_mm: Option<f64>,
    /// Norm of sag x and y, mm.
    pub horizontal_mm: Option<f64>,
    pub valid: bool,
    /// Why the pose has no result (ill-conditioned system, mechanism).
    pub reason: Option<String>,
}

/// A joint range in the map request (deg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorkspaceDeg {
    pub phi0_deg: [f64; 2],
    pub phi1_deg: [f64; 2],
    pub phi4_deg: [f64; 2],
    /// Allowed phi1 - phi4.
    pub spread_deg: [f64; 2],
}

impl From<&Workspace> for WorkspaceDeg {
    fn from(w: &Workspace) -> Self {
        WorkspaceDeg {
            phi0_deg: [w.phi0_deg.0, w.phi0_deg.1],
            phi1_deg: [w.phi1_deg.0, w.phi1_deg.1],
            phi4_deg: [w.phi4_deg.0, w.phi4_deg.1],
            spread_deg: [w.spread_deg.0, w.spread_deg.1],
        }
    }
}

impl WorkspaceDeg {
    pub fn workspace(&self) -> Workspace {
        Workspace {
            phi0_deg: (self.phi0_deg[0], self.phi0_deg[1]),
            phi1_deg: (self.phi1_deg[0], self.phi1_deg[1]),
            phi4_deg: (self.phi4_deg[0], self.phi4_deg[1]),
            spread_deg: (self.spread_deg[0], self.spread_deg[1]),
        }
    }

    /// Checks the ranges; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        for (name, r) in [
            ("phi0_deg", self.phi0_deg),
            ("phi1_deg", self.phi1_deg),
            ("phi4_deg", self.phi4_deg),
            ("spread_deg", self.spread_deg),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return Err(format!(
                    "{name}: [{}, {}] must be finite with min <= max",
                    r[0], r[1]
                ));
            }
            if r[0] < -360.0 || r[1] > 360.0 {
                return Err(format!("{name}: keep the range within -360..360 deg"));
            }
        }
        Ok(())
    }
}

/// `paracal stiffness gravity-map --json` and the `gravity_map` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GravityMapReport {
    /// Grid points per joint.
    pub grid: usize,
    pub workspace: WorkspaceDeg,
    /// Statistics over the valid poses (`null` when none is valid).
    pub vertical_mm: Option<Stats>,
    pub horizontal_mm: Option<Stats>,
    pub valid_poses: usize,
    pub invalid_poses: usize,
    pub poses: Vec<SagPose>,
}

/// Largest grid (points per joint) a request may ask for: 101^3 candidate poses.
pub const MAX_GRID: usize = 101;

/// Gravity map request: grid values per joint and the workspace (defaults: 11, the default
/// workspace).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GravityMapRequest {
    pub grid: usize,
    pub workspace: WorkspaceDeg,
}

impl Default for GravityMapRequest {
    fn default() -> Self {
        GravityMapRequest {
            grid: 11,
            workspace: WorkspaceDeg::from(&Workspace::default()),
        }
    }
}

impl GravityMapRequest {
    /// Checks the request; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.grid == 0 || self.grid > MAX_GRID {
            return Err(format!("grid: between 1 and {MAX_GRID} values per joint"));
        }
        self.workspace.validate()
    }
}

/// A regular grid of `grid` values per joint over the workspace box, keeping the poses inside
/// (the spread limit), phi0 slowest. A joint whose range is a single value, or `grid` 1,
/// gets one value (the middle of the range).
pub fn grid_poses_deg(ws: &Workspace, grid: usize) -> Vec<[f64; 3]> {
    let axis = |r: (f64, f64)| -> Vec<f64> {
        if grid <= 1 || r.0 == r.1 {
            vec![(r.0 + r.1) / 2.0]
        } else {
            (0..grid)
                .map(|i| r.0 + (r.1 - r.0) * i as f64 / (grid - 1) as f64)
                .collect()
        }
    };
    let (a0, a1, a4) = (axis(ws.phi0_deg), axis(ws.phi1_deg), axis(ws.phi4_deg));
    let mut out = Vec::new();
    for &p0 in &a0 {
        for &p1 in &a1 {
            for &p4 in &a4 {
                let q = [p0, p1, p4];
                if ws.contains_deg(&q) {
                    out.push(q);
                }
            }
        }
    }
    out
}

/// The TCP of one pose (mm; `None` when the pose itself is invalid) and its sag under
/// self-weight (mm), or why it could not be solved.
fn sag_of(a: &ArmStiffness, q_deg: &[f64; 3]) -> (Option<[f64; 3]>, Result<[f64; 3], String>) {
    let q = q_deg.map(f64::to_radians);
    let pose = match a.pose(&q, ArmConfig::default()) {
        Ok(pose) => pose,
        Err(e) => return (None, Err(reason(&e))),
    };
    let tcp = mm(&pose.tcp);
    match pose.tcp_displacement(&pose.gravity_loads(), &SolveOptions::default()) {
        Ok(d) => (Some(tcp), Ok(mm(&d))),
        Err(e) => (Some(tcp), Err(reason(&e))),
    }
}

fn reason(e: &StiffnessError) -> String {
    match e {
        StiffnessError::IllConditioned { residual } => format!(
            "ill-conditioned stiffness matrix (relative residual {:.1e}); the pose is too close \
             to a singularity",
            residual.max(0.0)
        ),
        StiffnessError::Mechanism { .. } => "the structure is a mechanism in this pose".into(),
        StiffnessError::Invalid(_) => "invalid pose".into(),
    }
}

/// The gravity sag map (thesis 5.5, Figure 5-24): the arm's self-weight deformation at the
/// TCP on a grid of `grid` values per joint. `None` when cancelled.
pub fn gravity_map(
    a: &ArmStiffness,
    req: &GravityMapRequest,
    runner: &dyn Runner,
    progress: StudyProgress,
) -> Option<GravityMapReport> {
    let (ws, grid) = (&req.workspace, req.grid);
    let qs = grid_poses_deg(&ws.workspace(), grid);
    let rows = map_chunked(runner, qs.len(), 250, progress, &|i| sag_of(a, &qs[i]))?;
    let mut poses = Vec::with_capacity(qs.len());
    let (mut v, mut h) = (Vec::new(), Vec::new());
    for (q, (tcp, sag)) in qs.iter().zip(rows) {
        let tcp_mm = tcp.unwrap_or([f64::NAN; 3]);
        let sag = match sag {
            Ok(sag) => sag,
            Err(reason) => {
                poses.push(SagPose {
                    joints_deg: *q,
                    tcp_mm,
                    sag_mm: None,
                    vertical_mm: None,
                    horizontal_mm: None,
                    valid: false,
                    reason: Some(reason),
                });
                continue;
            }
        };
        let (vert, hor) = (sag[2].abs(), sag[0].hypot(sag[1]));
        v.push(vert);
        h.push(hor);
        poses.push(SagPose {
            joints_deg: *q,
            tcp_mm,
            sag_mm: Some(sag),
            vertical_mm: Some(vert),
            horizontal_mm: Some(hor),
            valid: true,
            reason: None,
        });
    }
    Some(GravityMapReport {
        grid,
        workspace: *ws,
        vertical_mm: Stats::of(&v),
        horizontal_mm: Stats::of(&h),
        valid_poses: v.len(),
        invalid_poses: poses.len() - v.len(),
        poses,
    })
}
