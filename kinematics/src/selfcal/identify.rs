//! Identification of the grasp points and wrist-joint offsets (thesis 6.3, eq. 6.22-6.34).
//!
//! The parameter vector p_sc (eq. 6.27) holds two surface coordinates of each grasp point
//! (mm) and one wrist-joint offset dalpha_R per arm (deg): 9 parameters for 3 arms. The thesis
//! treats them as homogeneous (6.4), so the solvers work in mm and deg directly.
//!
//! Two solvers:
//! - Nelder-Mead on R_sc = R_alpha / 9 + R_TCP (eq. 6.34), as the thesis (fminsearch);
//! - Levenberg-Marquardt on the weighted least-squares form of the same two residuals: every
//!   wrist-angle residual divided by its expected standard deviation, every distance residual
//!   of eq. 6.31-6.33 by its own. This is the maximum-likelihood reading of eq. 6.28 for
//!   Gaussian errors and gives a covariance of the parameters.

use std::cell::Cell;

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::object::{frame_of_points, object_rotation, wrist_angles};
use super::system::{Joints, System};
use super::SelfcalError;

/// The readings of one object pose: per arm (in the system's arm order) the joints phi0,
/// phi1, phi4 and the measured wrist-joint angle alpha_R, all rad.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseReading {
    pub pose: String,
    pub joints: Vec<Joints>,
    pub alpha_r: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Solver {
    /// Weighted least squares by Levenberg-Marquardt.
    LevenbergMarquardt,
    /// R_sc (eq. 6.34) by Nelder-Mead, the thesis' method.
    NelderMead,
}

impl Solver {
    pub fn parse(s: &str) -> Option<Solver> {
        match s {
            "lm" | "levenberg-marquardt" => Some(Solver::LevenbergMarquardt),
            "nm" | "nelder-mead" => Some(Solver::NelderMead),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Solver::LevenbergMarquardt => "levenberg-marquardt",
            Solver::NelderMead => "nelder-mead",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SelfcalIdentifyOptions {
    pub solver: Solver,
    /// Expected standard deviation of a wrist-angle residual (deg): the encoder (0.02 deg,
    /// Table 6-1) and the object orientation error that arm errors of about 0.25 mm over the
    /// 0.5 m between the TCPs cause (about 0.04 deg). Weight of the least-squares form only.
    pub sigma_alpha_deg: f64,
    /// Expected standard deviation of a distance residual (mm): two TCPs with about 0.25 mm
    /// error each. Weight of the least-squares form only.
    pub sigma_distance_mm: f64,
    /// Poses with an arm closer than this to alpha_S = 0 are rejected (deg).
    pub min_alpha_s_deg: f64,
    /// The scale of R_alpha in eq. 6.34 (the thesis' empirical 1/9).
    pub alpha_scale: f64,
}

impl Default for SelfcalIdentifyOptions {
    fn default() -> Self {
        SelfcalIdentifyOptions {
            solver: Solver::LevenbergMarquardt,
            sigma_alpha_deg: 0.045,
            sigma_distance_mm: 0.35,
            min_alpha_s_deg: super::system::MIN_ALPHA_S_DEG,
            alpha_scale: 1.0 / 9.0,
        }
    }
}

/// What the solver needs of one pose; none of it depends on p_sc, so it is computed once:
/// the TCPs (eq. 6.10), the frame 0T_H (eq. 6.6-6.9), the wrist axes (eq. 6.16-6.21) and the
/// TCP distances of eq. 6.31-6.33.
#[derive(Debug, Clone)]
struct Prepared {
    th: Matrix3<f64>,
    axes: Vec<(Vector3<f64>, Vector3<f64>)>,
    alpha_deg: Vec<f64>,
    distances: Vec<f64>,
}

/// The identification problem of one measurement set.
#[derive(Debug, Clone)]
pub struct Problem<'a> {
    pub system: &'a System,
    poses: Vec<Prepared>,
    pairs: Vec<(usize, usize)>,
    pub pose_names: Vec<String>,
    /// Smallest alpha_S (deg) per pose over the arms, at the nominal grasp points.
    pub min_alpha_s_deg: Vec<f64>,
    /// alpha_S (deg) per pose and arm, at the nominal grasp points.
    pub per_arm_alpha_s_deg: Vec<Vec<f64>>,
    opts: SelfcalIdentifyOptions,
}

fn wrap_deg(a: f64) -> f64 {
    let r = (a + 180.0).rem_euclid(360.0) - 180.0;
    if r <= -180.0 {
        r + 360.0
    } else {
        r
    }
}

/// The residuals of one parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Residuals {
    /// alpha_R,nominal + dalpha_R - alpha_R,measured per pose and arm (deg), eq. 6.25, 6.29.
    pub alpha_deg: Vec<f64>,
    /// Distance of two TCPs minus distance of their grasp points, per pose and pair (mm),
    /// eq. 6.31-6.33.
    pub distance_mm: Vec<f64>,
}

impl Residuals {
    /// R_alpha (eq. 6.29): Euclidean norm, deg.
    pub fn r_alpha_deg(&self) -> f64 {
        self.alpha_deg.iter().map(|a| a * a).sum::<f64>().sqrt()
    }
    /// R_TCP (eq. 6.30): sum of the absolute distance deviations, in m.
    pub fn r_tcp_m(&self) -> f64 {
        self.distance_mm.iter().map(|d| d.abs()).sum::<f64>() * 1e-3
    }
}

impl<'a> Problem<'a> {
    /// Prepares the readings; rejects poses in or near the wrist singularity.
    pub fn new(
        system: &'a System,
        readings: &[PoseReading],
        opts: &SelfcalIdentifyOptions,
    ) -> Result<Problem<'a>, SelfcalError> {
        Problem::build(system, readings, opts, 3)
    }

    /// As [`Problem::new`] with a smaller minimum number of poses (the observability analysis
    /// looks at single poses).
    pub fn build(
        system: &'a System,
        readings: &[PoseReading],
        opts: &SelfcalIdentifyOptions,
        min_poses: usize,
    ) -> Result<Problem<'a>, SelfcalError> {
        let n = system.arms.len();
        if readings.len() < min_poses {
            return Err(SelfcalError::Input(format!(
                "{} object pose(s): at least 3 are needed for the {} parameters (thesis: 12)",
                readings.len(),
                3 * n
            )));
        }
        let mut pairs = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                pairs.push((a, b));
            }
        }
        let nominal_b: Vec<Vector3<f64>> = system
            .arms
            .iter()
            .map(|a| a.grasp_point(a.nominal_uv))
            .collect();
        let gh = frame_of_points(&nominal_b[0], &nominal_b[1], &nominal_b[2]).ok_or_else(|| {
            SelfcalError::Geometry("the nominal grasp points of arms 1-3 are collinear".into())
        })?;
        let mut poses = Vec::with_capacity(readings.len());
        let mut min_alpha_s_deg = Vec::with_capacity(readings.len());
        let mut per_arm_alpha_s_deg = Vec::with_capacity(readings.len());
        for r in readings {
            if r.joints.len() != n || r.alpha_r.len() != n {
                return Err(SelfcalError::Input(format!(
                    "pose {}: readings of {} arm(s), the system has {n}",
                    r.pose,
                    r.joints.len()
                )));
            }
            let tcps: Vec<Vector3<f64>> = system
                .arms
                .iter()
                .zip(&r.joints)
                .map(|(arm, q)| arm.tcp(&arm.calibrated, q))
                .collect();
            if tcps.iter().any(|t| !t.iter().all(|v| v.is_finite())) {
                return Err(SelfcalError::Input(format!(
                    "pose {}: the arm model has no TCP for these joints",
                    r.pose
                )));
            }
            let th = frame_of_points(&tcps[0], &tcps[1], &tcps[2]).ok_or_else(|| {
                SelfcalError::Input(format!(
                    "pose {}: the TCPs of arms 1-3 are collinear, no object orientation",
                    r.pose
                ))
            })?;
            let axes: Vec<_> = system
                .arms
                .iter()
                .zip(&r.joints)
                .map(|(arm, q)| arm.wrist_axes(&arm.calibrated, q))
                .collect();
            // Singularity check at the nominal grasp points (3 mm of grasp error moves
            // alpha_S by well under a degree).
            let rot = object_rotation(&th, &gh);
            let mut worst = f64::INFINITY;
            let mut per_arm = Vec::with_capacity(n);
            for (k, arm) in system.arms.iter().enumerate() {
                let normal = rot * arm.plane.normal;
                let alpha_s = wrist_angles(&axes[k].0, &axes[k].1, &normal)
                    .map(|(_, s)| s.to_degrees())
                    .unwrap_or(0.0);
                if alpha_s < opts.min_alpha_s_deg {
                    return Err(SelfcalError::Geometry(format!(
                        "pose {}, arm {}: wrist angle alpha_S = {alpha_s:.2} deg: the wrist axes R \
                         and T are (nearly) collinear, the singular configuration of thesis 6.4, \
                         where a rotation about R cannot be told from one about T and alpha_R \
                         carries no information; remove this pose or move the object so that \
                         alpha_S >= {} deg (20 deg or more recommended)",
                        r.pose, arm.label, opts.min_alpha_s_deg
                    )));
                }
                worst = worst.min(alpha_s);
                per_arm.push(alpha_s);
            }
            min_alpha_s_deg.push(worst);
            per_arm_alpha_s_deg.push(per_arm);
            let distances = pairs
                .iter()
                .map(|&(a, b)| (tcps[a] - tcps[b]).norm())
                .collect();
            poses.push(Prepared {
                th,
                axes,
                alpha_deg: r.alpha_r.iter().map(|a| a.to_degrees()).collect(),
                distances,
            });
        }
        Ok(Problem {
            system,
            poses,
            pairs,
            pose_names: readings.iter().map(|r| r.pose.clone()).collect(),
            min_alpha_s_deg,
            per_arm_alpha_s_deg,
            opts: *opts,
        })
    }

    pub fn n_params(&self) -> usize {
        3 * self.system.arms.len()
    }

    pub fn n_poses(&self) -> usize {
        self.poses.len()
    }

    /// The nominal parameter vector: nominal surface coordinates, zero offsets.
    pub fn nominal(&self) -> Vec<f64> {
        let mut x: Vec<f64> = self.system.arms.iter().flat_map(|a| a.nominal_uv).collect();
        x.extend(std::iter::repeat_n(0.0, self.system.arms.len()));
        x
    }

    /// Surface coordinates of arm k in x.
    pub fn uv(x: &[f64], k: usize) -> [f64; 2] {
        [x[2 * k], x[2 * k + 1]]
    }

    /// Residuals for the parameter vector x; None where the grasp points of arms 1-3 become
    /// collinear or an arm reaches the wrist singularity.
    pub fn residuals(&self, x: &[f64]) -> Option<Residuals> {
        let n = self.system.arms.len();
        let b: Vec<Vector3<f64>> = self
            .system
            .arms
            .iter()
            .enumerate()
            .map(|(k, a)| a.grasp_point(Self::uv(x, k)))
            .collect();
        let gh = frame_of_points(&b[0], &b[1], &b[2])?;
        let grasp_distances: Vec<f64> = self
            .pairs
            .iter()
            .map(|&(a, c)| (b[a] - b[c]).norm())
            .collect();
        let mut alpha = Vec::with_capacity(n * self.poses.len());
        let mut dist = Vec::with_capacity(self.pairs.len() * self.poses.len());
        for p in &self.poses {
            let rot = object_rotation(&p.th, &gh); // eq. 6.5
            for k in 0..n {
                let normal = rot * self.system.arms[k].plane.normal; // eq. 6.19
                let (ar, _) = wrist_angles(&p.axes[k].0, &p.axes[k].1, &normal)?;
                // eq. 6.25: measured = actual + offset
                alpha.push(wrap_deg(ar.to_degrees() + x[2 * n + k] - p.alpha_deg[k]));
            }
            for (d, g) in p.distances.iter().zip(&grasp_distances) {
                dist.push(d - g); // eq. 6.31-6.33
            }
        }
        // A hybrid arm whose four-bar does not close gives NaN: no residual, not a fit.
        if !alpha.iter().chain(&dist).all(|v| v.is_finite()) {
            return None;
        }
        Some(Residuals {
            alpha_deg: alpha,
            distance_mm: dist,
        })
    }

    /// R_sc of eq. 6.34 (R_alpha in deg, R_TCP in m).
    pub fn r_sc(&self, x: &[f64]) -> f64 {
        match self.residuals(x) {
            Some(r) => r.r_alpha_deg() * self.opts.alpha_scale + r.r_tcp_m(),
            None => f64::INFINITY,
        }
    }

    /// The weighted residual vector of the least-squares form.
    pub fn weighted(&self, x: &[f64]) -> Option<DVector<f64>> {
        let r = self.residuals(x)?;
        let sa = self.opts.sigma_alpha_deg;
        let sd = self.opts.sigma_distance_mm;
        Some(DVector::from_iterator(
            r.alpha_deg.len() + r.distance_mm.len(),
            r.alpha_deg
                .iter()
                .map(|a| a / sa)
                .chain(r.distance_mm.iter().map(|d| d / sd)),
        ))
    }

    /// Jacobian of the weighted residuals by central differences (the residuals are cheap:
    /// everything that does not depend on p_sc is prepared).
    pub fn jacobian(&self, x: &[f64]) -> Option<DMatrix<f64>> {
        let m = self.weighted(x)?.len();
        let mut j = DMatrix::zeros(m, x.len());
        let mut xp = x.to_vec();
        for c in 0..x.len() {
            let h = 1e-6 * (1.0 + x[c].abs());
            xp[c] = x[c] + h;
            let fp = self.weighted(&xp)?;
            xp[c] = x[c] - h;
            let fm = self.weighted(&xp)?;
            xp[c] = x[c];
            j.set_column(c, &((fp - fm) / (2.0 * h)));
        }
        Some(j)
    }
}

/// The outcome of an identification.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// p_sc: surface coordinates (mm) of each arm, then the offsets (deg).
    pub x: Vec<f64>,
    /// Covariance of x (mm, deg), from the weighted Jacobian at the solution scaled by the
    /// residual's variance.
    pub covariance: DMatrix<f64>,
    pub residuals: Residuals,
    pub r_sc: f64,
    pub solver: Solver,
    pub iterations: usize,
    pub evaluations: usize,
}

struct LmProblem<'a, 'b> {
    problem: &'b Problem<'a>,
    x: Vec<f64>,
    jacobians: Cell<usize>,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for LmProblem<'_, '_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from_slice(x.as_slice());
    }
    fn params(&self) -> DVector<f64> {
        DVector::from_column_slice(&self.x)
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        self.problem.weighted(&self.x)
    }
    fn jacobian(&self) -> Option<DMatrix<f64>> {
        self.jacobians.set(self.jacobians.get() + 1);
        self.problem.jacobian(&self.x)
    }
}

struct RscCost<'a, 'b>(&'b Problem<'a>);

impl CostFunction for RscCost<'_, '_> {
    type Param = DVector<f64>;
    type Output = f64;
    fn cost(&self, x: &DVector<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.0.r_sc(x.as_slice()))
    }
}

/// Nelder-Mead on R_sc from x0 with restarts from the best vertex (as repeated fminsearch
/// calls), until a restart gains less than a relative 1e-9.
fn nelder_mead(problem: &Problem, x0: &[f64]) -> Result<(Vec<f64>, usize, usize), SelfcalError> {
    let n = problem.system.arms.len();
    let mut current = x0.to_vec();
    let mut best = problem.r_sc(&current);
    let mut iterations = 0;
    let mut evaluations = 0;
    for restart in 0..8 {
        // 1 mm on the surface coordinates, 0.1 deg on the offsets, shrinking with restarts.
        let scale = 0.3f64.powi(restart);
        let v0 = DVector::from_column_slice(&current);
        let mut simplex = vec![v0.clone()];
        for k in 0..current.len() {
            let mut v = v0.clone();
            v[k] += if k < 2 * n { 1.0 } else { 0.1 } * scale;
            simplex.push(v);
        }
        let solver = NelderMead::new(simplex)
            .with_sd_tolerance(1e-12)
            .map_err(|e| SelfcalError::Failed(format!("nelder-mead: {e}")))?;
        let res = Executor::new(RscCost(problem), solver)
            .configure(|s| s.max_iters(4000))
            .run()
            .map_err(|e| SelfcalError::Failed(format!("nelder-mead: {e}")))?;
        let state = res.state();
        iterations += state.iter as usize;
        evaluations += state.counts.values().copied().sum::<u64>() as usize;
        let Some(x) = state.best_param.clone() else {
            break;
        };
        let c = state.best_cost;
        let gain = (best - c) / best.max(1e-300);
        if c < best {
            current = x.as_slice().to_vec();
            best = c;
        }
        if gain < 1e-9 && restart > 0 {
            break;
        }
    }
    Ok((current, iterations, evaluations))
}

/// Identifies p_sc from the prepared problem, starting from the nominal grasp points.
pub fn identify(problem: &Problem) -> Result<Identified, SelfcalError> {
    let x0 = problem.nominal();
    let j0 = problem.jacobian(&x0).ok_or_else(|| {
        SelfcalError::Failed("the residuals are undefined at the nominal grasp points".into())
    })?;
    check_rank(problem, &j0)?;
    let (x, iterations, evaluations) = match problem.opts.solver {
        Solver::LevenbergMarquardt => {
            let lm = LmProblem {
                problem,
                x: x0.clone(),
                jacobians: Cell::new(0),
            };
            let (lm, report) = LevenbergMarquardt::new()
                .with_ftol(1e-15)
                .with_xtol(1e-15)
                .with_gtol(1e-15)
                .with_patience(100)
                .minimize(lm);
            (lm.x, lm.jacobians.get(), report.number_of_evaluations)
        }
        Solver::NelderMead => nelder_mead(problem, &x0)?,
    };
    let residuals = problem
        .residuals(&x)
        .ok_or_else(|| SelfcalError::Failed("the solution reached the wrist singularity".into()))?;
    if !x.iter().all(|v| v.is_finite()) {
        return Err(SelfcalError::Failed("the solver diverged".into()));
    }
    let j = problem
        .jacobian(&x)
        .ok_or_else(|| SelfcalError::Failed("no Jacobian at the solution".into()))?;
    let w = problem
        .weighted(&x)
        .ok_or_else(|| SelfcalError::Failed("no residual at the solution".into()))?;
    let dof = (w.len() as f64 - x.len() as f64).max(1.0);
    // Variance factor: the weights' assumed sigmas times the observed misfit; never below 1,
    // so noise-free data do not claim zero uncertainty from the weights' point of view.
    let s2 = (w.norm_squared() / dof).max(1.0);
    let jtj = j.transpose() * &j;
    let covariance = jtj
        .try_inverse()
        .map(|inv| inv * s2)
        .ok_or_else(|| SelfcalError::Failed("singular normal matrix at the solution".into()))?;
    Ok(Identified {
        r_sc: problem.r_sc(&x),
        x,
        covariance,
        residuals,
        solver: problem.opts.solver,
        iterations,
        evaluations,
    })
}

/// Refuses pose sets that cannot determine all parameters, naming the weakest combination.
fn check_rank(problem: &Problem, j: &DMatrix<f64>) -> Result<(), SelfcalError> {
    let svd = j.clone().svd(false, true);
    let s = &svd.singular_values;
    let smax = s.max();
    let (k, smin) =
        s.iter().enumerate().fold(
            (0, f64::INFINITY),
            |acc, (k, &v)| if v < acc.1 { (k, v) } else { acc },
        );
    if smax.is_nan() || smax <= 0.0 || smin / smax < 1e-7 {
        let names = parameter_names(problem.system);
        let dir = svd
            .v_t
            .as_ref()
            .map(|vt| {
                let mut comps: Vec<(f64, &str)> = (0..vt.ncols())
                    .map(|c| (vt[(k, c)], names[c].as_str()))
                    .filter(|(v, _)| v.abs() > 0.2)
                    .collect();
                comps.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
                comps
                    .iter()
                    .map(|(v, n)| format!("{v:+.2} {n}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .unwrap_or_default();
        return Err(SelfcalError::Geometry(format!(
            "the {} poses do not determine the {} parameters (condition {:.1e}); the \
             combination {dir} is not observable: add poses that rotate the object",
            problem.n_poses(),
            problem.n_params(),
            smax / smin.max(1e-300)
        )));
    }
    Ok(())
}

/// Names of the parameters of p_sc in order: u_1, v_1, ..., dalpha_R1, ...
pub fn parameter_names(system: &System) -> Vec<String> {
    let mut names: Vec<String> = system
        .arms
        .iter()
        .flat_map(|a| [format!("u_{}", a.label), format!("v_{}", a.label)])
        .collect();
    names.extend(system.arms.iter().map(|a| format!("dalpha_r_{}", a.label)));
    names
}
