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

/// A direction of eq. 5.57's "arbitrary load", uniform on the sphere: a point drawn in the
/// cube, kept when inside the unit ball (and not too near its centre), normalised. One
/// sampler for the influence analysis here, its study and the tests, so that they draw the
/// same directions from the same seed.
pub fn random_direction(rng: &mut rand::rngs::StdRng) -> Vector3<f64> {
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
        let dir = random_direction(&mut rng);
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
    /// Vacuum gripper, normal stiffness under tension (load case 6 pulls along link k); the
    /// curve is scaled, its shape kept.
    GripperTension,
    /// Vacuum gripper, lateral parallel to the S axis (load cases 7, 8).
    GripperParallel,
    /// Vacuum gripper, lateral perpendicular to the S axis (load case 5).
    GripperPerpendicular,
}

impl ArmParam {
    pub const ALL: [ArmParam; 8] = [
        ArmParam::Drive1,
        ArmParam::Drive4,
        ArmParam::D0Tilt,
        ArmParam::D0Main,
        ArmParam::Link5,
        ArmParam::GripperTension,
        ArmParam::GripperParallel,
        ArmParam::GripperPerpendicular,
    ];
    /// The name in requests and reports (`paracal stiffness identify --params`).
    pub fn name(self) -> &'static str {
        match self {
            ArmParam::Drive1 => "drive1",
            ArmParam::Drive4 => "drive4",
            ArmParam::D0Tilt => "d0_tilt",
            ArmParam::D0Main => "d0_main",
            ArmParam::Link5 => "link5",
            ArmParam::GripperTension => "gripper_tension",
            ArmParam::GripperParallel => "gripper_parallel",
            ArmParam::GripperPerpendicular => "gripper_perpendicular",
        }
    }
    /// SI unit of the value.
    pub fn unit(self) -> &'static str {
        match self {
            ArmParam::Drive1 | ArmParam::Drive4 | ArmParam::D0Tilt | ArmParam::D0Main => "N m/rad",
            _ => "N/m",
        }
    }
    pub fn from_name(name: &str) -> Option<ArmParam> {
        ArmParam::ALL.into_iter().find(|p| p.name() == name)
    }
    /// The gripper's curves are linear in the defaults, so their stiffness is the same at
    /// every load; it is read at 10 N.
    pub fn get(self, a: &ArmStiffness) -> f64 {
        let g = &a.gripper;
        match self {
            ArmParam::Drive1 => a.drive1_k,
            ArmParam::Drive4 => a.drive4_k,
            ArmParam::D0Tilt => a.d0_krx,
            ArmParam::D0Main => a.d0_krz,
            ArmParam::Link5 => a.link5_kx,
            ArmParam::GripperTension => g.tension.stiffness(10.0, g.threshold),
            ArmParam::GripperParallel => g.lateral_parallel.stiffness(10.0, g.threshold),
            ArmParam::GripperPerpendicular => g.lateral_perpendicular.stiffness(10.0, g.threshold),
        }
    }
    pub fn set(self, a: &mut ArmStiffness, v: f64) {
        let by = v / self.get(a);
        let g = &mut a.gripper;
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
            ArmParam::GripperTension => g.tension = arm::scaled(&g.tension, by),
            ArmParam::GripperParallel => g.lateral_parallel = arm::scaled(&g.lateral_parallel, by),
            ArmParam::GripperPerpendicular => {
                g.lateral_perpendicular = arm::scaled(&g.lateral_perpendicular, by)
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
    /// Asked before every evaluation; `true` ends the fit with an error (a cancelled job).
    stop: &'a (dyn Fn() -> bool + Sync),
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
        if (self.stop)() {
            return Err(argmin::core::Error::msg("stopped"));
        }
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
    identify_arm_stiffness_until(start, params, cases, max_iters, &|| false)
}

/// [`identify_arm_stiffness`] that ends with an error as soon as `stop` says so (asked before
/// each evaluation of R), so that a cancelled job does not wait for the fit's iterations.
pub fn identify_arm_stiffness_until(
    start: &ArmStiffness,
    params: &[ArmParam],
    cases: &[LoadCase],
    max_iters: u64,
    stop: &(dyn Fn() -> bool + Sync),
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
        stop,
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
        stop,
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

/// A Table 9-4 value whose mantissa is legible but whose exponent is not: the OCR prints
/// "10°" for drive D0's main axis (7.6735), link 5 (1.2137, kx and kz), link 4's ky (9.2065)
/// and drive 4 (8.4562); link 4's kx prints "15353 105", read here as a candidate too (the
/// "105" may be 10^5 or a misread superscript).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GarbledValue {
    /// Drive D0 about the main axis, N m/rad.
    D0Main,
    /// Link 5, kx and kz together (the same printed number twice), N/m.
    Link5,
    /// Drive 4 about its axis, N m/rad.
    Drive4,
    /// Link 4 along the link, N/m.
    Link4Kx,
    /// Link 4 out of the arm plane, N/m.
    Link4Ky,
}

impl GarbledValue {
    pub const ALL: [GarbledValue; 5] = [
        GarbledValue::D0Main,
        GarbledValue::Link5,
        GarbledValue::Drive4,
        GarbledValue::Link4Kx,
        GarbledValue::Link4Ky,
    ];

    pub fn name(self) -> &'static str {
        match self {
            GarbledValue::D0Main => "drive D0 main axis",
            GarbledValue::Link5 => "link 5 kx, kz",
            GarbledValue::Drive4 => "drive 4",
            GarbledValue::Link4Kx => "link 4 kx",
            GarbledValue::Link4Ky => "link 4 ky",
        }
    }

    /// The printed mantissa (Table 9-4).
    pub fn mantissa(self) -> f64 {
        match self {
            GarbledValue::D0Main => 7.6735,
            GarbledValue::Link5 => 1.2137,
            GarbledValue::Drive4 => 8.4562,
            GarbledValue::Link4Kx => 1.5353,
            GarbledValue::Link4Ky => 9.2065,
        }
    }

    /// Exponents that are physically possible: a geared drive or a bearing-supported axis
    /// between 10^2 and 10^6 N m/rad (Table 9-4's legible drive values are 7.0e3 and 5.4e4),
    /// a structural part between 10^5 and 10^9 N/m (link 4's legible kz is 2.6e7).
    pub fn exponents(self) -> std::ops::RangeInclusive<i32> {
        match self {
            GarbledValue::D0Main | GarbledValue::Drive4 => 2..=6,
            GarbledValue::Link5 | GarbledValue::Link4Kx | GarbledValue::Link4Ky => 5..=9,
        }
    }

    pub fn get(self, a: &ArmStiffness) -> f64 {
        match self {
            GarbledValue::D0Main => a.d0_krz,
            GarbledValue::Link5 => a.link5_kx,
            GarbledValue::Drive4 => a.drive4_k,
            GarbledValue::Link4Kx => a.link4_k[0],
            GarbledValue::Link4Ky => a.link4_k[1],
        }
    }

    pub fn set(self, a: &mut ArmStiffness, v: f64) {
        match self {
            GarbledValue::D0Main => a.d0_krz = v,
            GarbledValue::Link5 => {
                a.link5_kx = v;
                a.link5_kz = v;
            }
            GarbledValue::Drive4 => a.drive4_k = v,
            GarbledValue::Link4Kx => a.link4_k[0] = v,
            GarbledValue::Link4Ky => a.link4_k[1] = v,
        }
    }

    /// The exponent of the value in `a` (the power of ten of its leading digit).
    pub fn exponent(self, a: &ArmStiffness) -> i32 {
        self.get(a).log10().floor() as i32
    }
}

/// One combination of exponents and its fit to the load cases.
#[derive(Debug, Clone)]
pub struct ExponentFit {
    /// Exponent of each value, in the order asked for.
    pub exponents: Vec<i32>,
    /// R of eq. 5.56.
    pub residual: f64,
    pub modelled_mm: Vec<f64>,
    /// The model of this combination (with the identified values, if any).
    pub arm: ArmStiffness,
}

/// Every combination of the exponents of `values` (each over its [`GarbledValue::exponents`],
/// the printed mantissa kept), all other values from `start`, with R of eq. 5.56 over
/// `cases`; sorted by R, best first. With `identify` non-empty, each combination first fits
/// those values (Nelder-Mead, [`identify_arm_stiffness`], at most `max_iters` iterations), so
/// that unknown values (the gripper's) do not decide the exponents by their start values.
///
/// This is how the garbled exponents of Table 9-4 are derived: the thesis identified the
/// same values from the same measurements (section 5.4.1), so the printed exponent is the
/// one whose model fits them.
pub fn rank_exponents(
    start: &ArmStiffness,
    values: &[GarbledValue],
    cases: &[LoadCase],
    identify: &[ArmParam],
    max_iters: u64,
) -> Result<Vec<ExponentFit>, StiffnessError> {
    let measured: Vec<f64> = cases.iter().map(|c| c.measured_mm).collect();
    let mut combos: Vec<Vec<i32>> = vec![Vec::new()];
    for v in values {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                v.exponents().map(move |e| {
                    let mut c = c.clone();
                    c.push(e);
                    c
                })
            })
            .collect();
    }
    let mut out = Vec::with_capacity(combos.len());
    for exponents in combos {
        let mut a = start.clone();
        for (v, e) in values.iter().zip(&exponents) {
            v.set(&mut a, v.mantissa() * 10f64.powi(*e));
        }
        let (arm, residual, modelled_mm) = if identify.is_empty() {
            let modelled = cases
                .iter()
                .map(|c| arm::model_load_case(&a, c))
                .collect::<Result<Vec<f64>, _>>()?;
            (a, load_case_residual(&measured, &modelled), modelled)
        } else {
            let fit = identify_arm_stiffness(&a, identify, cases, max_iters)?;
            (fit.arm, fit.residual, fit.modelled_mm)
        };
        out.push(ExponentFit {
            exponents,
            residual,
            modelled_mm,
            arm,
        });
    }
    out.sort_by(|a, b| a.residual.total_cmp(&b.residual));
    Ok(out)
}
