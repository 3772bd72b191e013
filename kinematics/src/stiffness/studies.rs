//! The stiffness studies behind `paracal stiffness` and the server's jobs (`gravity_map`,
//! `influence`, `loadcases`), so both give the same JSON: a structure solve, the gravity sag
//! map over the workspace (thesis 5.5, Figure 5-24), the identification load cases (Annex
//! 9.6, 9.7, Table 9-6) and the influence analysis (5.4.3, eq. 5.57, Figure 5-23) for the
//! single arm and for the handling system of three arms holding one object.
//!
//! Interfaces in mm and deg; the models inside in SI. Independent poses or samples are
//! evaluated through a [`PoseRunner`], so a caller with threads (the server, the CLI) can map
//! them in parallel while this crate stays without threads (it builds for wasm32).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::analysis::{identify_arm_stiffness, load_case_residual, ArmParam};
use super::arm::{self, ArmConfig, ArmStiffness};
use super::{Member, Node, NodeLoad, SolveOptions, StiffnessError, Structure};
use crate::paragrip::{nominal_inverse, Workspace};

/// Maps `f` over `0..n` and returns the results in index order. The default runs them one
/// after another; the server and the CLI pass threads.
pub trait PoseRunner: Sync {
    fn map(&self, n: usize, f: &(dyn Fn(usize) -> Vec<f64> + Sync)) -> Vec<Vec<f64>>;
}

/// One after another.
pub struct Sequential;

impl PoseRunner for Sequential {
    fn map(&self, n: usize, f: &(dyn Fn(usize) -> Vec<f64> + Sync)) -> Vec<Vec<f64>> {
        (0..n).map(f).collect()
    }
}

/// Progress callback: `(done, total)`; returning `false` cancels the study.
pub type Progress<'a> = &'a (dyn Fn(usize, usize) -> bool + Sync);

/// A progress callback that never cancels.
pub fn no_progress(_: usize, _: usize) -> bool {
    true
}

fn mm(v: &Vector3<f64>) -> [f64; 3] {
    [v.x * 1e3, v.y * 1e3, v.z * 1e3]
}

/// Maps `n` items in chunks, reporting progress after each chunk and stopping when the
/// callback cancels (then `None`).
fn map_chunked(
    runner: &dyn PoseRunner,
    n: usize,
    chunk: usize,
    progress: Progress,
    f: &(dyn Fn(usize) -> Vec<f64> + Sync),
) -> Option<Vec<Vec<f64>>> {
    let chunks = n.div_ceil(chunk.max(1));
    let done = AtomicUsize::new(0);
    let cancelled = AtomicBool::new(false);
    let parts = runner.map(chunks, &|c| {
        if cancelled.load(Ordering::Relaxed) {
            return Vec::new();
        }
        let range = c * chunk..((c + 1) * chunk).min(n);
        let len = range.len();
        let mut out = Vec::new();
        for i in range {
            let r = f(i);
            out.push(r.len() as f64);
            out.extend(r);
        }
        let d = done.fetch_add(len, Ordering::Relaxed) + len;
        if !progress(d, n) {
            cancelled.store(true, Ordering::Relaxed);
        }
        out
    });
    if cancelled.load(Ordering::Relaxed) {
        return None;
    }
    let mut all = Vec::with_capacity(n);
    for p in parts {
        let mut k = 0;
        while k < p.len() {
            let len = p[k] as usize;
            all.push(p[k + 1..k + 1 + len].to_vec());
            k += 1 + len;
        }
    }
    (all.len() == n).then_some(all)
}

// ---------------------------------------------------------------------------------------------
// solve

/// Displacement of one node (mm, deg; global axes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeDisplacement {
    pub name: String,
    pub translation_mm: [f64; 3],
    pub rotation_deg: [f64; 3],
}

/// Cut load of one element (eq. 5.35): the load that the element transmits (its stiffness
/// times its deformation), at the origin of the element frame and in its axes (N, N m).
/// `null` in a rigid direction: the exact elimination carries that load without computing it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElementCutLoad {
    pub name: String,
    pub kind: String,
    pub group: String,
    pub nodes: [String; 2],
    pub force_n: [Option<f64>; 3],
    pub moment_nm: [Option<f64>; 3],
}

/// `paracal stiffness solve --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    /// What was solved (the file name, or `paragrip arm` with the pose).
    pub structure: String,
    /// Independent DOFs after eliminating the fixed and rigid directions.
    pub dofs: usize,
    pub method: String,
    /// Linear solves made (load iterations, fig. 5-9).
    pub solves: usize,
    /// Largest change of a displacement in the last load iteration, relative to the largest
    /// displacement (0 without load-dependent elements); the iteration stops below 1e-3 or
    /// after 3 solves.
    pub last_change: f64,
    pub residual: f64,
    /// Unloaded free motions that were pinned.
    pub free_modes: usize,
    pub nodes: Vec<NodeDisplacement>,
    pub elements: Vec<ElementCutLoad>,
    /// The PARAGRIP arm: the TCP's translation (mm) and its position (mm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tcp_mm: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tcp_position_mm: Option<[f64; 3]>,
}

/// Solves `s` for `loads` and reports every node's displacement.
pub fn solve_report(
    s: &Structure,
    loads: &[NodeLoad],
    name: &str,
    tcp: Option<(usize, Vector3<f64>)>,
) -> Result<SolveReport, StiffnessError> {
    let sol = s.solve(loads, &SolveOptions::default())?;
    let nodes = s
        .nodes
        .iter()
        .zip(&sol.displacements)
        .map(|(n, d)| NodeDisplacement {
            name: n.name.clone(),
            translation_mm: [d[0] * 1e3, d[1] * 1e3, d[2] * 1e3],
            rotation_deg: [d[3].to_degrees(), d[4].to_degrees(), d[5].to_degrees()],
        })
        .collect();
    let elements = s
        .members
        .iter()
        .zip(&sol.cut_loads)
        .map(|(m, c)| ElementCutLoad {
            name: m.name.clone(),
            kind: m.element.kind().to_string(),
            group: m.group.clone(),
            nodes: [
                s.nodes[m.nodes.0].name.clone(),
                s.nodes[m.nodes.1].name.clone(),
            ],
            force_n: [c[0], c[1], c[2]],
            moment_nm: [c[3], c[4], c[5]],
        })
        .collect();
    Ok(SolveReport {
        structure: name.to_string(),
        dofs: sol.dofs,
        method: sol.method.to_string(),
        solves: sol.solves,
        last_change: sol.last_change,
        residual: sol.residual,
        free_modes: sol.free_modes,
        nodes,
        elements,
        tcp_mm: tcp.map(|(n, p)| mm(&sol.translation_at(s, n, &p))),
        tcp_position_mm: tcp.map(|(_, p)| mm(&p)),
    })
}

// ---------------------------------------------------------------------------------------------
// gravity map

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

/// The sag of one pose, encoded for the runner: `[x, y, z, tcp x, y, z]` in m, or
/// `[NaN, code]` when the solve failed.
fn sag_row(a: &ArmStiffness, q_deg: &[f64; 3]) -> Vec<f64> {
    let q = q_deg.map(f64::to_radians);
    match a.pose(&q, ArmConfig::default()) {
        Ok(pose) => match pose.tcp_displacement(&pose.gravity_loads(), &SolveOptions::default()) {
            Ok(d) => vec![d.x, d.y, d.z, pose.tcp.x, pose.tcp.y, pose.tcp.z],
            Err(e) => vec![f64::NAN, error_code(&e), pose.tcp.x, pose.tcp.y, pose.tcp.z],
        },
        Err(e) => vec![f64::NAN, error_code(&e), f64::NAN, f64::NAN, f64::NAN],
    }
}

fn error_code(e: &StiffnessError) -> f64 {
    match e {
        StiffnessError::Invalid(_) => 0.0,
        StiffnessError::Mechanism { .. } => 1.0,
        StiffnessError::IllConditioned { residual } => 2.0 + residual.max(0.0),
    }
}

fn reason(code: f64) -> String {
    if code >= 2.0 {
        format!(
            "ill-conditioned stiffness matrix (relative residual {:.1e}); the pose is too close \
             to a singularity",
            code - 2.0
        )
    } else if code >= 1.0 {
        "the structure is a mechanism in this pose".into()
    } else {
        "invalid pose".into()
    }
}

/// The gravity sag map (thesis 5.5, Figure 5-24): the arm's self-weight deformation at the
/// TCP on a grid of `grid` values per joint. `None` when cancelled.
pub fn gravity_map(
    a: &ArmStiffness,
    req: &GravityMapRequest,
    runner: &dyn PoseRunner,
    progress: Progress,
) -> Option<GravityMapReport> {
    let (ws, grid) = (&req.workspace, req.grid);
    let qs = grid_poses_deg(&ws.workspace(), grid);
    let rows = map_chunked(runner, qs.len(), 250, progress, &|i| sag_row(a, &qs[i]))?;
    let mut poses = Vec::with_capacity(qs.len());
    let (mut v, mut h) = (Vec::new(), Vec::new());
    for (q, r) in qs.iter().zip(rows) {
        if r[0].is_nan() {
            poses.push(SagPose {
                joints_deg: *q,
                tcp_mm: [r[2] * 1e3, r[3] * 1e3, r[4] * 1e3],
                sag_mm: None,
                vertical_mm: None,
                horizontal_mm: None,
                valid: false,
                reason: Some(reason(r[1])),
            });
            continue;
        }
        let sag = [r[0] * 1e3, r[1] * 1e3, r[2] * 1e3];
        let (vert, hor) = (sag[2].abs(), sag[0].hypot(sag[1]));
        v.push(vert);
        h.push(hor);
        poses.push(SagPose {
            joints_deg: *q,
            tcp_mm: [r[3] * 1e3, r[4] * 1e3, r[5] * 1e3],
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

// ---------------------------------------------------------------------------------------------
// load cases

/// One load case of Table 9-5 / 9-6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadCaseRow {
    pub case: u32,
    pub joints_deg: [f64; 3],
    /// The structure's modification (Table 9-5).
    pub structure: String,
    /// `joint_a`, `joint_b` or `tcp`.
    pub at: String,
    pub force_n: [f64; 3],
    /// Measured direction: `x`, `y` or `z`.
    pub axis: String,
    /// Table 9-6, measured.
    pub measured_mm: f64,
    /// This model.
    pub modelled_mm: f64,
    /// Table 9-6, the thesis' model after its identification.
    pub thesis_modelled_mm: f64,
    /// Deviation of eq. 5.53-5.55 for this model.
    pub deviation: f64,
}

/// `paracal stiffness loadcases --json` and the `loadcases` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadCasesReport {
    pub cases: Vec<LoadCaseRow>,
    /// R of eq. 5.56 for this model and for the thesis' modelled values.
    pub residual: f64,
    pub thesis_residual: f64,
}

pub fn load_cases_report(a: &ArmStiffness) -> Result<LoadCasesReport, StiffnessError> {
    let cases = arm::load_cases();
    let mut rows = Vec::new();
    for c in &cases {
        let m = arm::model_load_case(a, c)?;
        let mut parts = Vec::new();
        if c.config.without_link3 {
            parts.push("link 3 removed");
        }
        if c.config.link5_fixed {
            parts.push("drive D0 and link 5 fixed");
        } else if c.config.d0_fixed {
            parts.push("drive D0 fixed");
        }
        let structure = if parts.is_empty() {
            "unmodified".to_string()
        } else {
            parts.join(", ")
        };
        rows.push(LoadCaseRow {
            case: c.case,
            joints_deg: c.joints_deg,
            structure,
            at: match c.at {
                arm::LoadPoint::JointA => "joint_a",
                arm::LoadPoint::JointB => "joint_b",
                arm::LoadPoint::Tcp => "tcp",
            }
            .into(),
            force_n: c.force,
            axis: ["x", "y", "z"][c.axis].into(),
            measured_mm: c.measured_mm,
            modelled_mm: m,
            thesis_modelled_mm: c.thesis_modelled_mm,
            deviation: super::analysis::load_case_deviation(c.measured_mm, m),
        });
    }
    let measured: Vec<f64> = rows.iter().map(|r| r.measured_mm).collect();
    let ours: Vec<f64> = rows.iter().map(|r| r.modelled_mm).collect();
    let thesis: Vec<f64> = rows.iter().map(|r| r.thesis_modelled_mm).collect();
    Ok(LoadCasesReport {
        residual: load_case_residual(&measured, &ours),
        thesis_residual: load_case_residual(&measured, &thesis),
        cases: rows,
    })
}

// ---------------------------------------------------------------------------------------------
// verification load cases (section 5.4.2, Annex 9.8, Table 9-7)

/// The eight positions of Table 9-7: joints phi0, phi1, phi4 (deg) and the TCP the thesis
/// gives for them (m, arm base frame).
pub const VERIFICATION_POSITIONS: [([f64; 3], [f64; 3]); 8] = [
    ([35.0, 45.0, 3.10], [0.7119, 0.4985, 0.2812]),
    ([25.0, 47.85, 17.80], [0.7500, 0.3497, 0.4498]),
    ([15.0, 57.70, 32.50], [0.6878, 0.1843, 0.6303]),
    ([5.0, 91.29, 24.99], [0.5542, 0.0485, 0.6129]),
    ([-5.0, 149.00, 45.99], [0.1320, -0.0115, 0.6280]),
    ([-15.0, 146.00, 26.51], [0.2578, -0.0691, 0.4736]),
    ([-25.0, 143.00, 6.99], [0.3066, -0.1430, 0.2864]),
    ([-35.0, 90.50, 5.05], [0.5054, -0.3539, 0.4048]),
];

/// The load of each direction in Table 9-7 (N), along x, y, z of the base frame. The OCR
/// of the header reads "F Fe Fe"; the order x, y, z is ASSUMED.
pub const VERIFICATION_FORCES_N: [f64; 3] = [23.05, 11.53, 11.53];

/// One verification case: a position of Table 9-7 and one load direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerificationCase {
    /// 1..24: position 1 with x, y, z, then position 2, ...
    pub case: u32,
    pub position: u32,
    pub joints_deg: [f64; 3],
    /// The TCP of Table 9-7 (mm) and this model's nominal TCP at the joints (mm).
    pub thesis_tcp_mm: [f64; 3],
    pub model_tcp_mm: [f64; 3],
    /// `x`, `y` or `z`.
    pub axis: String,
    pub force_n: [f64; 3],
    /// The modelled TCP displacement under the load (mm), unmodified arm, drives active.
    pub displacement_mm: [f64; 3],
    /// Its component along the load.
    pub along_load_mm: f64,
}

/// `paracal stiffness loadcases --verification --json` and the `loadcases` job with
/// `verification: true`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerificationReport {
    pub cases: Vec<VerificationCase>,
    /// What is read into the table and how: for a lab that measures the cases.
    pub notes: Vec<String>,
    /// A lab's measurements of the cases against the model (`--measured FILE`), with the
    /// statistics of Table 5-2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured: Option<super::verification::MeasuredComparison>,
}

/// The 24 verification cases of Table 9-7 (8 positions, 3 load directions; the thesis
/// measured 21 of them) through the stiffness model: the displacement a lab measuring them
/// compares with.
pub fn verification_report(a: &ArmStiffness) -> Result<VerificationReport, StiffnessError> {
    let hybrid = crate::paragrip::HybridModel::default();
    let nominal = vec![0.0; crate::Model::parameters(&hybrid).len()];
    let mut cases = Vec::new();
    for (k, (joints_deg, tcp_m)) in VERIFICATION_POSITIONS.iter().enumerate() {
        let q = joints_deg.map(f64::to_radians);
        let model_tcp = crate::Model::position(
            &hybrid,
            &nominal,
            &crate::model::Observation::from_joints(q.to_vec()),
        ) * 1e3;
        let pose = a.pose(&q, ArmConfig::default())?;
        for axis in 0..3 {
            let mut force = [0.0; 3];
            force[axis] = VERIFICATION_FORCES_N[axis];
            let load = NodeLoad {
                node: arm::node::TCP,
                force: Vector3::from(force),
                moment: Vector3::zeros(),
                point: Some(pose.tcp),
            };
            let d = pose.tcp_displacement(&[load], &SolveOptions::default())? * 1e3;
            cases.push(VerificationCase {
                case: (3 * k + axis + 1) as u32,
                position: (k + 1) as u32,
                joints_deg: *joints_deg,
                thesis_tcp_mm: tcp_m.map(|v| v * 1e3),
                model_tcp_mm: [model_tcp.x, model_tcp.y, model_tcp.z],
                axis: ["x", "y", "z"][axis].into(),
                force_n: force,
                displacement_mm: [d.x, d.y, d.z],
                along_load_mm: d[axis],
            });
        }
    }
    Ok(VerificationReport {
        cases,
        notes: vec![
            "positions and loads of thesis Table 9-7 (Annex 9.8); the thesis measured 21 of \
             the 24 cases with an optical CMM of 0.15 mm absolute accuracy"
                .into(),
            "load directions x, y, z of the arm base frame in the order of the table's \
             columns (ASSUMED: the OCR of the header is garbled); the load acts at the TCP, \
             the arm unmodified, drives active"
                .into(),
            "the table's TCP lies 6.8 mm short of the kinematic model's TCP along link k at \
             all eight positions (6.77-6.85 mm, tested): the verification point is a target \
             on the gripper; the load and the displacement here are at the kinematic TCP"
                .into(),
        ],
        measured: None,
    })
}

// ---------------------------------------------------------------------------------------------
// stiffness identification from load tests (5.4.1)

/// One load test of an arm, in the form of Table 9-5 / 9-6: a pose, a modification of the
/// structure, a force at a point and the displacement measured along one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadTest {
    pub joints_deg: [f64; 3],
    /// Link 3 (and joints B, C) removed.
    #[serde(default)]
    pub without_link3: bool,
    /// Drive D0 bridged by a rigid connection.
    #[serde(default)]
    pub d0_fixed: bool,
    /// `joint_a`, `joint_b` or `tcp`.
    pub at: String,
    pub force_n: [f64; 3],
    /// `x`, `y` or `z`.
    pub axis: String,
    pub measured_mm: f64,
}

/// `paracal stiffness identify` and the `stiffness_identify` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessIdentifyRequest {
    /// Values to identify ([`ArmParam::name`]); the thesis fitted drives 1, 4, D0 and link 5.
    #[serde(default = "default_identify_values")]
    pub values: Vec<String>,
    /// The load tests; `None`: the eight of Table 9-6.
    #[serde(default)]
    pub cases: Option<Vec<LoadTest>>,
    /// Nelder-Mead iterations at most.
    #[serde(default = "default_identify_iterations")]
    pub iterations: u64,
}

fn default_identify_values() -> Vec<String> {
    ["drive1", "drive4", "d0_tilt", "d0_main", "link5"]
        .map(String::from)
        .to_vec()
}

fn default_identify_iterations() -> u64 {
    300
}

impl Default for StiffnessIdentifyRequest {
    fn default() -> Self {
        StiffnessIdentifyRequest {
            values: default_identify_values(),
            cases: None,
            iterations: default_identify_iterations(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifiedStiffness {
    pub name: String,
    pub unit: String,
    /// The model's value before (Table 9-4 as read, `docs/stiffness.md`).
    pub start: f64,
    pub identified: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifiedCase {
    pub case: usize,
    pub measured_mm: f64,
    pub before_mm: f64,
    pub after_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StiffnessIdentifyReport {
    /// `table_9_6` or `given`.
    pub source: String,
    pub values: Vec<IdentifiedStiffness>,
    pub cases: Vec<IdentifiedCase>,
    /// R of eq. 5.56 before and after.
    pub residual_before: f64,
    pub residual_after: f64,
    pub iterations: u64,
}

impl StiffnessIdentifyRequest {
    /// The parameters and load cases, or a message naming the offending field.
    pub fn validate(&self) -> Result<(Vec<ArmParam>, Vec<arm::LoadCase>), String> {
        let mut params = Vec::new();
        for name in &self.values {
            let p = ArmParam::from_name(name).ok_or_else(|| {
                let all: Vec<&str> = ArmParam::ALL.iter().map(|p| p.name()).collect();
                format!("values: unknown value '{name}' (one of {})", all.join(", "))
            })?;
            if params.contains(&p) {
                return Err(format!("values: '{name}' is given twice"));
            }
            params.push(p);
        }
        if params.is_empty() {
            return Err("values: give at least one value to identify".into());
        }
        if !(1..=100_000).contains(&self.iterations) {
            return Err(format!(
                "iterations: {} is out of range 1..=100000",
                self.iterations
            ));
        }
        let cases = match &self.cases {
            None => arm::load_cases(),
            Some(tests) => tests
                .iter()
                .enumerate()
                .map(|(i, t)| load_test_case(i, t))
                .collect::<Result<Vec<_>, _>>()?,
        };
        if cases.len() < params.len() {
            return Err(format!(
                "cases: {} load tests cannot determine {} values",
                cases.len(),
                params.len()
            ));
        }
        Ok((params, cases))
    }
}

fn load_test_case(i: usize, t: &LoadTest) -> Result<arm::LoadCase, String> {
    let field = |f: &str| format!("cases[{i}].{f}");
    if t.joints_deg.iter().any(|v| !v.is_finite()) {
        return Err(format!("{}: must be finite", field("joints_deg")));
    }
    if t.force_n.iter().any(|v| !v.is_finite()) || t.force_n.iter().all(|&v| v == 0.0) {
        return Err(format!("{}: must be finite and not zero", field("force_n")));
    }
    if !t.measured_mm.is_finite() || t.measured_mm == 0.0 {
        return Err(format!(
            "{}: must be finite and not zero (eq. 5.54 divides by it)",
            field("measured_mm")
        ));
    }
    let at = match t.at.as_str() {
        "joint_a" => arm::LoadPoint::JointA,
        "joint_b" => arm::LoadPoint::JointB,
        "tcp" => arm::LoadPoint::Tcp,
        other => {
            return Err(format!(
                "{}: '{other}' is not joint_a, joint_b or tcp",
                field("at")
            ))
        }
    };
    let axis = match t.axis.as_str() {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        other => return Err(format!("{}: '{other}' is not x, y or z", field("axis"))),
    };
    if t.without_link3 && at == arm::LoadPoint::Tcp {
        // Without link 3 the TCP hangs on joint A alone: a mechanism under any TCP load.
        return Err(format!(
            "{}: a load at the TCP needs link 3 (without_link3 is set)",
            field("at")
        ));
    }
    Ok(arm::LoadCase {
        case: i as u32 + 1,
        joints_deg: t.joints_deg,
        config: ArmConfig {
            without_link3: t.without_link3,
            d0_fixed: t.d0_fixed,
            link5_fixed: false,
        },
        at,
        force: t.force_n,
        axis,
        measured_mm: t.measured_mm,
        thesis_modelled_mm: f64::NAN,
    })
}

/// Identifies the requested stiffness values from load tests (section 5.4.1: Nelder-Mead on
/// R of eq. 5.52-5.56, as the thesis does with fminsearch), starting from `a`.
pub fn identify_report(
    a: &ArmStiffness,
    req: &StiffnessIdentifyRequest,
) -> Result<StiffnessIdentifyReport, String> {
    let (params, cases) = req.validate()?;
    let before: Vec<f64> = cases
        .iter()
        .map(|c| arm::model_load_case(a, c))
        .collect::<Result<_, _>>()
        .map_err(|e| format!("the model cannot solve a load test before the fit: {e}"))?;
    // A value that none of the tests sees cannot be identified from them: say so instead of
    // returning its start value as if it were a result.
    for p in &params {
        let mut changed = a.clone();
        p.set(&mut changed, 2.0 * p.get(a));
        let moved = cases.iter().zip(&before).any(|(c, &b)| {
            arm::model_load_case(&changed, c)
                .is_ok_and(|m| (m - b).abs() > 1e-9 * b.abs().max(1e-6))
        });
        if !moved {
            return Err(format!(
                "values: '{}' does not change any of the load tests (doubled, every modelled \
                 displacement stays the same); it cannot be identified from them",
                p.name()
            ));
        }
    }
    let fit = identify_arm_stiffness(a, &params, &cases, req.iterations)
        .map_err(|e| format!("identification failed: {e}"))?;
    let measured: Vec<f64> = cases.iter().map(|c| c.measured_mm).collect();
    Ok(StiffnessIdentifyReport {
        source: if req.cases.is_some() {
            "given"
        } else {
            "table_9_6"
        }
        .into(),
        values: params
            .iter()
            .map(|p| IdentifiedStiffness {
                name: p.name().into(),
                unit: p.unit().into(),
                start: p.get(a),
                identified: p.get(&fit.arm),
            })
            .collect(),
        cases: cases
            .iter()
            .enumerate()
            .map(|(i, c)| IdentifiedCase {
                case: c.case as usize,
                measured_mm: c.measured_mm,
                before_mm: before[i],
                after_mm: fit.modelled_mm[i],
            })
            .collect(),
        residual_before: load_case_residual(&measured, &before),
        residual_after: fit.residual,
        iterations: fit.iterations,
    })
}

// ---------------------------------------------------------------------------------------------
// influence analysis

/// The components of the influence analysis (Figure 5-23): name, group, and for each member
/// name (without an `arm N: ` prefix) the directions that belong to the component.
/// (component, group, [(member, directions)]).
type Component = (
    &'static str,
    &'static str,
    &'static [(&'static str, &'static [usize])],
);

const COMPONENTS: &[Component] = &[
    ("drive D0", "actuators", &[("drive D0", &[5])]),
    ("drive 1", "actuators", &[("drive 1", &[0, 1, 2, 3, 4, 5])]),
    ("drive 4", "actuators", &[("drive 4", &[0, 1, 2, 3, 4, 5])]),
    ("drive D0 tilt", "base", &[("drive D0", &[3, 4])]),
    ("link 5", "base", &[("link 5", &[0, 1, 2, 3, 4, 5])]),
    ("link 1", "links", &[("link 1", &[0, 1, 2, 3, 4, 5])]),
    ("link 2", "links", &[("link 2", &[0, 1, 2, 3, 4, 5])]),
    ("link k", "links", &[("link k", &[0, 1, 2, 3, 4, 5])]),
    ("link 3", "links", &[("link 3", &[0, 1, 2, 3, 4, 5])]),
    ("link 4", "links", &[("link 4", &[0, 1, 2, 3, 4, 5])]),
    (
        "joint A0",
        "joints",
        &[
            ("joint A0 bearing 1", &[0, 1, 2, 3, 4, 5]),
            ("joint A0 bearing 2", &[0, 1, 2, 3, 4, 5]),
        ],
    ),
    (
        "joint A",
        "joints",
        &[
            ("joint A bearing 1", &[0, 1, 2, 3, 4, 5]),
            ("joint A bearing 2", &[0, 1, 2, 3, 4, 5]),
        ],
    ),
    (
        "joint B0",
        "joints",
        &[
            ("joint B0 bearing 1", &[0, 1, 2, 3, 4, 5]),
            ("joint B0 bearing 2", &[0, 1, 2, 3, 4, 5]),
        ],
    ),
    ("joint B", "joints", &[("joint B", &[0, 1, 2, 3, 4, 5])]),
    ("joint C", "joints", &[("joint C", &[0, 1, 2, 3, 4, 5])]),
    (
        "end-effector",
        "end-effector",
        &[("end-effector", &[0, 1, 2, 3, 4, 5])],
    ),
];

/// The groups of Figure 5-23, in the thesis' order.
pub const GROUPS: [&str; 5] = ["actuators", "base", "links", "joints", "end-effector"];

/// The thesis' shares (section 5.4.3 text): single arm and handling system; `None` where the
/// text gives no number (the OCR of the pie chart cannot be assigned to its slices).
fn thesis_share(variant: &str, group: &str) -> Option<f64> {
    match (variant, group) {
        ("arm", "actuators") => Some(0.41),
        ("arm", "base") => Some(0.25),
        ("arm", "links") => Some(0.12),
        ("arm", "joints") => Some(0.09),
        ("handling_system", "base") => Some(0.12),
        ("handling_system", "links") => Some(0.29),
        ("handling_system", "joints") => Some(0.21),
        _ => None,
    }
}

fn member_base_name(name: &str) -> &str {
    match name.split_once(": ") {
        Some((prefix, rest)) if prefix.starts_with("arm ") => rest,
        _ => name,
    }
}

/// Compliant directions of each member when only `parts` (component names) stay compliant.
fn keep_mask(s: &Structure, parts: &[&str]) -> Vec<[bool; 6]> {
    s.members
        .iter()
        .map(|m| {
            let base = member_base_name(&m.name);
            let mut keep = [false; 6];
            for (name, _, members) in COMPONENTS {
                if !parts.contains(name) {
                    continue;
                }
                for (mname, dirs) in *members {
                    if *mname == base {
                        for &d in *dirs {
                            keep[d] = true;
                        }
                    }
                }
            }
            keep
        })
        .collect()
}

/// |dx_i| / |dx| (eq. 5.57) of the point for each set of compliant components; every other
/// direction with stiffness is made rigid (free directions stay free).
fn influence_ratios(
    s: &Structure,
    loads: &[NodeLoad],
    node: usize,
    point: &Vector3<f64>,
    sets: &[Vec<&str>],
) -> Result<Vec<f64>, StiffnessError> {
    let masks: Vec<Vec<[bool; 6]>> = sets.iter().map(|set| keep_mask(s, set)).collect();
    influence_ratios_of_masks(s, loads, node, point, &masks)
}

/// [`influence_ratios`] for sets given as the compliant directions of each member.
fn influence_ratios_of_masks(
    s: &Structure,
    loads: &[NodeLoad],
    node: usize,
    point: &Vector3<f64>,
    masks: &[Vec<[bool; 6]>],
) -> Result<Vec<f64>, StiffnessError> {
    let opts = SolveOptions::default();
    let dx = s.solve(loads, &opts)?.translation_at(s, node, point).norm();
    let has_k: Vec<[bool; 6]> = s
        .members
        .iter()
        .map(|m| {
            let k = m.element.local_stiffness(None);
            std::array::from_fn(|d| k[(d, d)] > 0.0)
        })
        .collect();
    let mut t = s.clone();
    let mut out = Vec::with_capacity(masks.len());
    for keep in masks {
        for (i, m) in t.members.iter_mut().enumerate() {
            m.rigid_override = std::array::from_fn(|d| !keep[i][d] && has_k[i][d]);
        }
        let d = t
            .solve(loads, &opts)?
            .translation_at(&t, node, point)
            .norm();
        out.push(d / dx.max(f64::MIN_POSITIVE));
    }
    Ok(out)
}

/// `paracal stiffness influence --structure S.json --load ...`: the influence analysis
/// (eq. 5.57) of a structure of one's own for the given loads, at one node: each group of
/// elements (the elements' `group`; the structure JSON's default is the element type) alone
/// compliant, and each element alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StructureInfluenceReport {
    pub structure: String,
    /// The node whose translation is compared, and that translation with every element
    /// compliant (mm).
    pub at: String,
    pub displacement_mm: [f64; 3],
    pub groups: Vec<Share>,
    pub elements: Vec<Share>,
}

/// The influence analysis of a structure for one load case at node `at` (its reference
/// point). Shares are the ratios normalised to sum 1 over the groups, and over the elements.
pub fn structure_influence(
    s: &Structure,
    loads: &[NodeLoad],
    name: &str,
    at: usize,
) -> Result<StructureInfluenceReport, StiffnessError> {
    let point = s.nodes[at].position;
    let sol = s.solve(loads, &SolveOptions::default())?;
    let dx = sol.translation_at(s, at, &point);
    if dx.norm() == 0.0 {
        return Err(StiffnessError::Invalid(format!(
            "node '{}' does not move under the loads: no shares to compare",
            s.nodes[at].name
        )));
    }
    let group_of = |m: &super::Member| {
        if m.group.is_empty() {
            m.name.clone()
        } else {
            m.group.clone()
        }
    };
    let mut groups: Vec<String> = Vec::new();
    for m in &s.members {
        let g = group_of(m);
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let mask = |pick: &dyn Fn(&super::Member) -> bool| -> Vec<[bool; 6]> {
        s.members.iter().map(|m| [pick(m); 6]).collect()
    };
    let group_masks: Vec<Vec<[bool; 6]>> = groups
        .iter()
        .map(|g| mask(&|m| &group_of(m) == g))
        .collect();
    let element_masks: Vec<Vec<[bool; 6]>> = s
        .members
        .iter()
        .map(|e| mask(&|m| std::ptr::eq(m, e)))
        .collect();
    let shares = |names: Vec<(String, String)>, ratios: Vec<f64>| -> Vec<Share> {
        let sum: f64 = ratios.iter().sum::<f64>().max(f64::MIN_POSITIVE);
        names
            .into_iter()
            .zip(ratios)
            .map(|((name, group), ratio)| Share {
                name,
                group,
                ratio,
                share: ratio / sum,
                share_in_group: 1.0,
                thesis_share: None,
            })
            .collect()
    };
    // One call for both lists: it solves the whole structure once for |dx|.
    let masks: Vec<Vec<[bool; 6]>> = group_masks.into_iter().chain(element_masks).collect();
    let mut group_ratios = influence_ratios_of_masks(s, loads, at, &point, &masks)?;
    let element_ratios = group_ratios.split_off(groups.len());
    Ok(StructureInfluenceReport {
        structure: name.to_string(),
        at: s.nodes[at].name.clone(),
        displacement_mm: mm(&dx),
        groups: shares(
            groups.iter().map(|g| (g.clone(), g.clone())).collect(),
            group_ratios,
        ),
        elements: shares(
            s.members
                .iter()
                .map(|m| (m.name.clone(), group_of(m)))
                .collect(),
            element_ratios,
        ),
    })
}

/// A share of the TCP (or object) displacement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Share {
    pub name: String,
    pub group: String,
    /// Mean over the samples of |dx_i| / |dx| (eq. 5.57), this set alone compliant.
    pub ratio: f64,
    /// Mean over the samples of the ratio normalised to sum 1 over the groups (for a group)
    /// or over all components (for a component): the slice of Figure 5-23.
    pub share: f64,
    /// Components: the ratio normalised over the components of its group (the sub-pies of
    /// Figure 5-23); groups: 1.
    pub share_in_group: f64,
    /// The thesis' share (section 5.4.3), where its text gives one.
    pub thesis_share: Option<f64>,
}

/// One variant of the influence analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfluenceVariant {
    /// `arm` or `handling_system`.
    pub variant: String,
    pub description: String,
    pub samples_used: usize,
    pub samples_skipped: usize,
    pub groups: Vec<Share>,
    pub components: Vec<Share>,
}

/// `paracal stiffness influence --json` and the `influence` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfluenceReport {
    pub samples: usize,
    pub force_n: f64,
    pub seed: u64,
    pub variants: Vec<InfluenceVariant>,
}

/// Influence request (defaults: the thesis' 100 samples).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InfluenceRequest {
    pub samples: usize,
    /// Magnitude of the random force on the TCP or the object, N.
    pub force_n: f64,
    pub seed: u64,
}

impl Default for InfluenceRequest {
    fn default() -> Self {
        InfluenceRequest {
            samples: 100,
            force_n: 50.0,
            seed: 1,
        }
    }
}

pub const MAX_SAMPLES: usize = 10_000;

impl InfluenceRequest {
    pub fn validate(&self) -> Result<(), String> {
        if self.samples == 0 || self.samples > MAX_SAMPLES {
            return Err(format!("samples: between 1 and {MAX_SAMPLES}"));
        }
        if !(self.force_n.is_finite() && self.force_n > 0.0 && self.force_n <= 1e4) {
            return Err("force_n: a positive force up to 10000 N".into());
        }
        Ok(())
    }
}

fn random_direction(rng: &mut rand::rngs::StdRng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.norm() > 0.1 && v.norm() <= 1.0 {
            return v.normalize();
        }
    }
}

/// The sets solved per sample: each group, then each component.
fn influence_sets() -> Vec<Vec<&'static str>> {
    let mut sets: Vec<Vec<&str>> = GROUPS
        .iter()
        .map(|g| {
            COMPONENTS
                .iter()
                .filter(|c| c.1 == *g)
                .map(|c| c.0)
                .collect()
        })
        .collect();
    sets.extend(COMPONENTS.iter().map(|c| vec![c.0]));
    sets
}

fn summarise(
    variant: &str,
    description: String,
    rows: &[Vec<f64>],
    samples: usize,
) -> InfluenceVariant {
    let ng = GROUPS.len();
    let nc = COMPONENTS.len();
    let ok: Vec<&Vec<f64>> = rows.iter().filter(|r| r.len() == ng + nc).collect();
    let u = ok.len().max(1) as f64;
    let mean = |f: &dyn Fn(&Vec<f64>) -> f64| ok.iter().map(|r| f(r)).sum::<f64>() / u;
    let groups = (0..ng)
        .map(|g| Share {
            name: GROUPS[g].into(),
            group: GROUPS[g].into(),
            ratio: mean(&|r| r[g]),
            share: mean(&|r| r[g] / r[..ng].iter().sum::<f64>()),
            share_in_group: 1.0,
            thesis_share: thesis_share(variant, GROUPS[g]),
        })
        .collect();
    let components = (0..nc)
        .map(|c| {
            let group = COMPONENTS[c].1;
            let in_group: Vec<usize> = (0..nc).filter(|&k| COMPONENTS[k].1 == group).collect();
            Share {
                name: COMPONENTS[c].0.into(),
                group: group.into(),
                ratio: mean(&|r| r[ng + c]),
                share: mean(&|r| r[ng + c] / r[ng..].iter().sum::<f64>()),
                share_in_group: mean(&|r| {
                    r[ng + c] / in_group.iter().map(|&k| r[ng + k]).sum::<f64>()
                }),
                thesis_share: None,
            }
        })
        .collect();
    InfluenceVariant {
        variant: variant.into(),
        description,
        samples_used: ok.len(),
        samples_skipped: samples - ok.len(),
        groups,
        components,
    }
}

/// The handling system of the influence analysis: three arms around one rigid object.
#[derive(Debug, Clone, PartialEq)]
pub struct HandlingSystem {
    /// Distance of each arm's main axis from the system's centre, m.
    pub base_radius: f64,
    /// Distance of each gripping point from the object's centre, m.
    pub object_radius: f64,
    /// Range of the object centre's height over the arm bases, m, and of its horizontal
    /// offset from the system's centre (uniform in a disc), m.
    pub height: (f64, f64),
    pub offset: f64,
}

impl Default for HandlingSystem {
    /// ASSUMED layout (the thesis gives none in its text): arm axes 0.8 m from the centre at
    /// 120 deg, the object gripped 0.2 m from its centre, so the arms reach 0.45-0.75 m, as in
    /// Table 9-7's poses.
    fn default() -> Self {
        HandlingSystem {
            base_radius: 0.8,
            object_radius: 0.2,
            height: (0.3, 0.55),
            offset: 0.1,
        }
    }
}

/// Node index of the object in [`HandlingSystem::structure`].
pub fn object_node(s: &Structure) -> usize {
    s.nodes.len() - 1
}

impl HandlingSystem {
    /// The three arms holding the object with its centre at `center` (system frame, z up, the
    /// arm bases at z = 0): arm i stands at angle 120 i deg and grips the object at the point
    /// facing it; its end-effector connects to the object's node (reference point: the centre)
    /// instead of its own TCP node. `None` when a gripping point is outside an arm's workspace.
    pub fn structure(
        &self,
        a: &ArmStiffness,
        center: &Vector3<f64>,
        ws: &Workspace,
    ) -> Option<Result<Structure, StiffnessError>> {
        let mut nodes: Vec<Node> = Vec::new();
        let mut members: Vec<Member> = Vec::new();
        let mut object_refs = Vec::new();
        for i in 0..3 {
            let theta = 2.0 * std::f64::consts::PI * i as f64 / 3.0;
            let out = Vector3::new(theta.cos(), theta.sin(), 0.0);
            let base = out * self.base_radius;
            let rot = Matrix3::from_columns(&[-out, Vector3::z().cross(&-out), Vector3::z()]);
            let grip = center + out * self.object_radius;
            let local = rot.transpose() * (grip - base);
            let q = nominal_inverse(&local)?;
            if !ws.contains_deg(&q.iter().map(|v| v.to_degrees()).collect::<Vec<_>>()) {
                return None;
            }
            let pose = match a.pose(&q, ArmConfig::default()) {
                Ok(p) => p,
                Err(e) => return Some(Err(e)),
            };
            let offset = nodes.len();
            let tcp = arm::node::TCP;
            for (k, n) in pose.structure.nodes.iter().enumerate() {
                if k == tcp {
                    continue;
                }
                nodes.push(Node {
                    name: format!("arm {}: {}", i + 1, n.name),
                    position: base + rot * n.position,
                    fixed: n.fixed,
                });
            }
            let map = |k: usize| if k < tcp { offset + k } else { usize::MAX };
            for m in &pose.structure.members {
                let mut mm = Member::new(
                    &format!("arm {}: {}", i + 1, m.name),
                    &m.group,
                    (map(m.nodes.0), map(m.nodes.1)),
                    base + rot * m.position,
                    rot * m.rotation,
                    Arc::clone(&m.element),
                );
                mm.rigid_override = m.rigid_override;
                if m.nodes.1 == tcp {
                    object_refs.push(members.len());
                }
                members.push(mm);
            }
        }
        let object = nodes.len();
        nodes.push(Node {
            name: "object".into(),
            position: *center,
            fixed: [false; 6],
        });
        for i in object_refs {
            members[i].nodes.1 = object;
        }
        Some(Ok(Structure { nodes, members }))
    }
}

/// The influence analysis (eq. 5.57) for the single arm and the handling system, averaged over
/// `req.samples` random poses (object positions) and random force directions.
pub fn influence_report(
    a: &ArmStiffness,
    req: &InfluenceRequest,
    runner: &dyn PoseRunner,
    progress: Progress,
) -> Option<InfluenceReport> {
    let ws = Workspace::default();
    let sets = influence_sets();
    let n = req.samples;
    // Arm: random poses and force directions, drawn up front (seeded), so a parallel runner
    // gives the same numbers.
    let poses = ws.random_deg(n, req.seed);
    let mut rng = rand::rngs::StdRng::seed_from_u64(req.seed);
    let dirs: Vec<Vector3<f64>> = (0..n).map(|_| random_direction(&mut rng)).collect();
    let total = 2 * n;
    let arm_progress = |d: usize, _: usize| progress(d, total);
    let arm_rows = map_chunked(runner, n, 1, &arm_progress, &|i| {
        let Ok(pose) = a.pose(&poses[i].map(f64::to_radians), ArmConfig::default()) else {
            return Vec::new();
        };
        let load = NodeLoad {
            node: arm::node::TCP,
            force: dirs[i] * req.force_n,
            moment: Vector3::zeros(),
            point: Some(pose.tcp),
        };
        influence_ratios(&pose.structure, &[load], arm::node::TCP, &pose.tcp, &sets)
            .unwrap_or_default()
    })?;
    // Handling system: random object centres; a sample whose gripping points leave an arm's
    // workspace is drawn again (at most 50 times).
    let sys = HandlingSystem::default();
    let mut centers = Vec::with_capacity(n);
    let mut rng = rand::rngs::StdRng::seed_from_u64(req.seed.wrapping_add(1));
    for _ in 0..n {
        let mut found = None;
        for _ in 0..50 {
            let r = sys.offset * rng.random_range(0.0f64..1.0).sqrt();
            let t = rng.random_range(0.0..std::f64::consts::TAU);
            let c = Vector3::new(
                r * t.cos(),
                r * t.sin(),
                rng.random_range(sys.height.0..sys.height.1),
            );
            if sys.structure(a, &c, &ws).is_some() {
                found = Some(c);
                break;
            }
        }
        centers.push(found);
    }
    let sdirs: Vec<Vector3<f64>> = (0..n).map(|_| random_direction(&mut rng)).collect();
    let sys_progress = |d: usize, _: usize| progress(n + d, total);
    let sys_rows = map_chunked(runner, n, 1, &sys_progress, &|i| {
        let Some(c) = centers[i] else {
            return Vec::new();
        };
        let Some(Ok(s)) = sys.structure(a, &c, &ws) else {
            return Vec::new();
        };
        let obj = object_node(&s);
        let load = NodeLoad {
            node: obj,
            force: sdirs[i] * req.force_n,
            moment: Vector3::zeros(),
            point: None,
        };
        influence_ratios(&s, &[load], obj, &c, &sets).unwrap_or_default()
    })?;
    Some(InfluenceReport {
        samples: n,
        force_n: req.force_n,
        seed: req.seed,
        variants: vec![
            summarise(
                "arm",
                format!(
                    "single arm, {n} random poses of the default workspace, a {} N force of \
                     random direction at the TCP",
                    req.force_n
                ),
                &arm_rows,
                n,
            ),
            summarise(
                "handling_system",
                format!(
                    "three arms at 120 deg, {} m from the centre, holding a rigid object at \
                     {} m from its centre with their end-effectors; {n} random object \
                     positions, a {} N force of random direction at the object's centre",
                    sys.base_radius, sys.object_radius, req.force_n
                ),
                &sys_rows,
                n,
            ),
        ],
    })
}
