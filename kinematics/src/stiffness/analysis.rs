//! Influence analysis (thesis 5.4.3, eq. 5.57) and stiffness identification from load tests
//! (5.4.1, eq. 5.52-5.56).

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use nalgebra::{DVector, Vector3};
use rand::{Rng, SeedableRng};

use super::arm::{self, ArmConfig, ArmStiffness, LoadCase};
use super::{NodeLoad, SolveOptions, StiffnessError, Structure};

/// A component or group of components: members and the directions of each that stay
/// compliant (everything else is made rigid).
#[derive(Debug, Clone, PartialEq)]
pub struct ComponentGroup {
    pub name: String,
    /// (member index, compliant directions).
    pub parts: Vec<(usize, [bool; 6])>,
}

/// `|dx_i| / |dx|` of eq. 5.57 for each group at `point` of `node`: every direction outside
/// the group that has stiffness is made rigid (free directions of joints stay free).
pub fn influence(
    s: &Structure,
    loads: &[NodeLoad],
    node: usize,
    point: &Vector3<f64>,
    groups: &[ComponentGroup],
    opts: &SolveOptions,
) -> Result<Vec<f64>, StiffnessError> {
    let full = s.solve(loads, opts)?;
    let dx = full.translation_at(s, node, point).norm();
    let mut out = Vec::with_capacity(groups.len());
    for g in groups {
        let mut t = s.clone();
        for (i, m) in t.members.iter_mut().enumerate() {
            let k = m.element.local_stiffness(None);
            let keep: [bool; 6] = g
                .parts
                .iter()
                .filter(|(j, _)| *j == i)
                .fold([false; 6], |acc, (_, d)| {
                    std::array::from_fn(|x| acc[x] || d[x])
                });
            m.rigid_override = std::array::from_fn(|d| !keep[d] && k[(d, d)] > 0.0);
        }
        let sol = t.solve(loads, opts)?;
        out.push(sol.translation_at(&t, node, point).norm() / dx.max(f64::MIN_POSITIVE));
    }
    Ok(out)
}

/// The thesis' grouping of the arm (Figure 5-23). Actuators: the rotation of drive 1 and
/// drive 4 about their axes and of D0 about the main axis; base attachment: D0's tilts and
/// link 5; links; joints (bearings); end-effector.
pub fn arm_groups(s: &Structure) -> Vec<ComponentGroup> {
    let dir = |ds: &[usize]| -> [bool; 6] { std::array::from_fn(|d| ds.contains(&d)) };
    let all = [true; 6];
    let mut groups: Vec<ComponentGroup> = ["actuators", "base", "links", "joints", "end-effector"]
        .iter()
        .map(|n| ComponentGroup {
            name: n.to_string(),
            parts: Vec::new(),
        })
        .collect();
    for (i, m) in s.members.iter().enumerate() {
        match m.name.as_str() {
            "drive D0" => {
                groups[0].parts.push((i, dir(&[5])));
                groups[1].parts.push((i, dir(&[3, 4])));
            }
            "link 5" => groups[1].parts.push((i, all)),
            "drive 1" | "drive 4" => groups[0].parts.push((i, all)),
            _ => {
                let g = match m.group.as_str() {
                    "links" => 2,
                    "joints" => 3,
                    "end-effector" => 4,
                    _ => continue,
                };
                groups[g].parts.push((i, all));
            }
        }
    }
    groups
}

/// Share of each group (Figure 5-23) for the single arm, averaged over `n` random poses of
/// `ws` and random TCP forces of `force_n` newtons (seeded). Returns (name, mean of eq. 5.57,
/// mean share normalised to sum 1) and the number of poses skipped as ill-conditioned.
pub fn arm_influence(
    a: &ArmStiffness,
    ws: &crate::paragrip::Workspace,
    n: usize,
    force_n: f64,
    seed: u64,
) -> (Vec<(String, f64, f64)>, usize) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let poses = ws.random_deg(n, seed);
    let mut sum: Vec<f64> = Vec::new();
    let mut norm_sum: Vec<f64> = Vec::new();
    let mut names = Vec::new();
    let (mut used, mut skipped) = (0usize, 0usize);
    for q in poses {
        let dir = loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if v.norm() > 0.1 && v.norm() <= 1.0 {
                break v.normalize();
            }
        };
        let Ok(pose) = a.pose(&q.map(f64::to_radians), ArmConfig::default()) else {
            skipped += 1;
            continue;
        };
        let groups = arm_groups(&pose.structure);
        let load = NodeLoad {
            node: arm::node::TCP,
            force: dir * force_n,
            moment: Vector3::zeros(),
            point: Some(pose.tcp),
        };
        let opts = SolveOptions::default();
        match influence(
            &pose.structure,
            &[load],
            arm::node::TCP,
            &pose.tcp,
            &groups,
            &opts,
        ) {
            Ok(r) => {
                if sum.is_empty() {
                    sum = vec![0.0; r.len()];
                    norm_sum = vec![0.0; r.len()];
                    names = groups.iter().map(|g| g.name.clone()).collect();
                }
                let total: f64 = r.iter().sum();
                for (i, v) in r.iter().enumerate() {
                    sum[i] += v;
                    norm_sum[i] += v / total;
                }
                used += 1;
            }
            Err(_) => skipped += 1,
        }
    }
    let u = used.max(1) as f64;
    (
        names
            .into_iter()
            .enumerate()
            .map(|(i, n)| (n, sum[i] / u, norm_sum[i] / u))
            .collect(),
        skipped,
    )
}

/// Deviation of one load case (eq. 5.53-5.55), mm: absolute plus relative above 0.03 mm,
/// 0.05 times the absolute below.
pub fn load_case_deviation(measured_mm: f64, modelled_mm: f64) -> f64 {
    let abs = (measured_mm - modelled_mm).abs(); // eq. 5.53
    if abs > 0.03 {
        abs + abs / measured_mm.abs().max(f64::MIN_POSITIVE) // eq. 5.54, 5.55
    } else {
        0.05 * abs
    }
}

/// Residual R of eq. 5.56 over the load cases.
pub fn load_case_residual(measured_mm: &[f64], modelled_mm: &[f64]) -> f64 {
    measured_mm
        .iter()
        .zip(modelled_mm)
        .map(|(m, c)| load_case_deviation(*m, *c).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// An arm stiffness value the identification can fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmParam {
    Drive1,
    Drive4,
    /// D0 tilts (x and y together).
    D0Tilt,
    /// D0 about the main axis.
    D0Main,
    /// Link 5, x and z together.
    Link5,
}

impl ArmParam {
    pub const ALL: [ArmParam; 5] = [
        ArmParam::Drive1,
        ArmParam::Drive4,
        ArmParam::D0Tilt,
        ArmParam::D0Main,
        ArmParam::Link5,
    ];
    pub fn get(self, a: &ArmStiffness) -> f64 {
        match self {
            ArmParam::Drive1 => a.drive1_k,
            ArmParam::Drive4 => a.drive4_k,
            ArmParam::D0Tilt => a.d0_krx,
            ArmParam::D0Main => a.d0_krz,
            ArmParam::Link5 => a.link5_kx,
        }
    }
    pub fn set(self, a: &mut ArmStiffness, v: f64) {
        match self {
            ArmParam::Drive1 => a.drive1_k = v,
            ArmParam::Drive4 => a.drive4_k = v,
            ArmParam::D0Tilt => {
                a.d0_krx = v;
                a.d0_kry = v;
            }
            ArmParam::D0Main => a.d0_krz = v,
            ArmParam::Link5 => {
                a.link5_kx = v;
                a.link5_kz = v;
            }
        }
    }
}

/// Result of the stiffness identification.
#[derive(Debug, Clone)]
pub struct StiffnessFit {
    pub arm: ArmStiffness,
    pub residual: f64,
    pub modelled_mm: Vec<f64>,
    pub iterations: u64,
}

struct Problem<'a> {
    start: &'a ArmStiffness,
    params: &'a [ArmParam],
    cases: &'a [LoadCase],
}

impl Problem<'_> {
    fn arm(&self, x: &DVector<f64>) -> ArmStiffness {
        let mut a = self.start.clone();
        for (p, v) in self.params.iter().zip(x.iter()) {
            p.set(&mut a, p.get(self.start) * v.exp());
        }
        a
    }
    fn modelled(&self, a: &ArmStiffness) -> Option<Vec<f64>> {
        self.cases
            .iter()
            .map(|c| arm::model_load_case(a, c).ok())
            .collect()
    }
}

impl CostFunction for Problem<'_> {
    type Param = DVector<f64>;
    type Output = f64;
    fn cost(&self, x: &DVector<f64>) -> Result<f64, argmin::core::Error> {
        let measured: Vec<f64> = self.cases.iter().map(|c| c.measured_mm).collect();
        Ok(match self.modelled(&self.arm(x)) {
            Some(m) => load_case_residual(&measured, &m),
            None => f64::INFINITY,
        })
    }
}

/// Fits `params` (log scale, from `start`) to the measured load cases by Nelder-Mead
/// minimising R (eq. 5.52, 5.56), as the thesis does with fminsearch.
pub fn identify_arm_stiffness(
    start: &ArmStiffness,
    params: &[ArmParam],
    cases: &[LoadCase],
    max_iters: u64,
) -> Result<StiffnessFit, StiffnessError> {
    let n = params.len();
    if n == 0 {
        return Err(StiffnessError::Invalid("no parameter to identify".into()));
    }
    let mut simplex = vec![DVector::zeros(n)];
    for i in 0..n {
        let mut v = DVector::zeros(n);
        v[i] = 0.3;
        simplex.push(v);
    }
    let problem = Problem {
        start,
        params,
        cases,
    };
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-7)
        .map_err(|e| StiffnessError::Invalid(e.to_string()))?;
    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(max_iters))
        .run()
        .map_err(|e| StiffnessError::Invalid(e.to_string()))?;
    let state = res.state();
    let x = state
        .best_param
        .clone()
        .ok_or_else(|| StiffnessError::Invalid("no result".into()))?;
    let problem = Problem {
        start,
        params,
        cases,
    };
    let a = problem.arm(&x);
    let modelled = problem
        .modelled(&a)
        .ok_or_else(|| StiffnessError::Invalid("a load case failed at the optimum".into()))?;
    let measured: Vec<f64> = cases.iter().map(|c| c.measured_mm).collect();
    Ok(StiffnessFit {
        residual: load_case_residual(&measured, &modelled),
        arm: a,
        modelled_mm: modelled,
        iterations: state.iter,
    })
}
