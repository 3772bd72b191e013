//! Parameter identification (thesis 4.5, 4.7): minimise the residual of the position errors
//! over the identification poses.
//!
//! - R2 (eq. 4.49, the Euclidean norm of the error vector) by Levenberg-Marquardt on the
//!   3n position components ([`crate::least_squares`]), parameters in rad and m (the 1 m
//!   characteristic length of section 4.6).
//! - R_inf (eq. 4.50, the maximum norm) by Nelder-Mead (argmin) as in the thesis, started from
//!   the R2 solution and restarted until it stops improving.
//!
//! Before solving, the rank of the error propagation matrix (eq. 4.53-4.56) tells which free
//! parameters cannot be told apart with the given poses; they are fixed and reported, never
//! silently fitted (e.g. `dl2` and `dl4`, eq. 4.34). After solving, the parameter covariance
//! comes from the Jacobian at the solution and the residual variance.

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::accuracy::{error_stats, Sample};
use crate::model::Model;
use crate::params::ParameterSet;

/// Which norm of the position errors is minimised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Residual {
    /// Euclidean norm, eq. 4.49 (least squares).
    L2,
    /// Maximum norm, eq. 4.50 (minimax).
    Linf,
}

impl Residual {
    pub fn parse(s: &str) -> Option<Residual> {
        match s.to_ascii_lowercase().as_str() {
            "l2" | "r2" => Some(Residual::L2),
            "linf" | "l_inf" | "rinf" | "max" => Some(Residual::Linf),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Residual::L2 => "l2",
            Residual::Linf => "linf",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    pub residual: Residual,
    /// Extra random starts tried when the first fit is poor.
    pub multistart: usize,
    /// A fit whose RMS error (mm) is above this is "poor" and triggers the multi-start.
    pub poor_fit_rms_mm: f64,
    /// Seed of the multi-start.
    pub seed: u64,
    /// Relative tolerance below which a normalised Jacobian column counts as a linear
    /// combination of the earlier ones (rank analysis).
    pub rank_tolerance: f64,
    /// Iteration limit of the Nelder-Mead stage.
    pub max_nelder_mead_iterations: u64,
    /// Encoder noise per joint (rad) for the uncertainty; `None`: the model's default
    /// (thesis Table 6-1 for the PARAGRIP arm).
    pub encoder_noise_rad: Option<Vec<f64>>,
    /// Compute the parameters' uncertainty, correlations and singular values. Off, the
    /// result has the parameters and the residual only (the diagnosis' trial fits).
    pub uncertainty: bool,
    /// Levenberg-Marquardt's relative tolerances (reduction, step, gradient cosine;
    /// [`crate::least_squares::Settings`]). Near machine precision by default, so that
    /// noise-free data come back to far below a micrometre.
    pub tolerance: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            residual: Residual::L2,
            multistart: 8,
            poor_fit_rms_mm: 0.5,
            seed: 1,
            rank_tolerance: 1e-6,
            max_nelder_mead_iterations: 20_000,
            encoder_noise_rad: None,
            uncertainty: true,
            tolerance: 1e-15,
        }
    }
}

/// A free parameter that the poses cannot separate from others.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Redundancy {
    pub parameter: String,
    /// The free parameters it is a linear combination of (empty: it has no effect at all).
    pub with: Vec<String>,
    pub reason: String,
}

/// How the solver went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverReport {
    pub method: String,
    pub converged: bool,
    pub iterations: usize,
    pub evaluations: usize,
    pub starts: usize,
    pub termination: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// Identified parameters (interface units); fixed ones at their given values.
    pub params: ParameterSet,
    /// Standard deviation of each parameter (interface units), `None` for fixed ones.
    pub std: Vec<Option<f64>>,
    /// Names of the parameters that were identified, in order.
    pub free_names: Vec<String>,
    /// Correlation matrix of the identified parameters (order of `free_names`).
    pub correlation: DMatrix<f64>,
    /// Parameters found redundant and fixed.
    pub redundant: Vec<Redundancy>,
    /// Singular values of the column-normalised error propagation matrix at the solution.
    pub singular_values: Vec<f64>,
    /// R2 (eq. 4.49) in mm and R_inf (eq. 4.50) in mm at the solution.
    pub r2_mm: f64,
    pub rinf_mm: f64,
    /// Estimated CMM noise per coordinate (mm): the residual variance left after the part
    /// the encoder noise explains, sqrt((RSS - tr((I - H) S_enc)) / (3n - k)).
    pub sigma_mm: f64,
    /// Encoder noise (deg) used for the uncertainty.
    pub encoder_noise_deg: Vec<f64>,
    pub solver: SolverReport,
    pub warnings: Vec<String>,
}

/// Why an identification could not be done.
#[derive(Debug, Clone, PartialEq)]
pub enum IdentifyError {
    NoSamples,
    TooFewData {
        data: usize,
        free: usize,
    },
    NoFreeParameters,
    /// The model has no finite solution at some poses even at the start.
    InvalidPoses(Vec<String>),
    /// Every start failed to give finite parameters.
    Failed(String),
}

impl std::fmt::Display for IdentifyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IdentifyError::NoSamples => write!(f, "no identification poses in the campaign"),
            IdentifyError::TooFewData { data, free } => write!(
                f,
                "too few measurements: {data} data values (3 per pose) for {free} free parameters; \
                 measure more poses or fix parameters"
            ),
            IdentifyError::NoFreeParameters => write!(f, "all parameters are fixed"),
            IdentifyError::InvalidPoses(p) => write!(
                f,
                "the model has no solution at poses {} (the four-bar linkage cannot close); \
                 check the joint readings",
                p.join(", ")
            ),
            IdentifyError::Failed(m) => write!(f, "identification failed: {m}"),
        }
    }
}

impl std::error::Error for IdentifyError {}

/// Stacks the Jacobians of all samples for the given columns (SI units): the error
/// propagation matrix X of eq. 4.54.
pub fn stacked_jacobian(
    model: &dyn Model,
    p: &[f64],
    samples: &[Sample],
    columns: &[usize],
) -> DMatrix<f64> {
    let mut x = DMatrix::zeros(3 * samples.len(), columns.len());
    for (i, s) in samples.iter().enumerate() {
        let (_, j) = model.position_jacobian(p, &s.obs, columns);
        x.view_mut((3 * i, 0), (3, columns.len())).copy_from(&j);
    }
    x
}

/// Rank analysis of the error propagation matrix: walks the columns in parameter order and
/// flags each one that is (numerically) a linear combination of the earlier kept ones, after
/// normalising every column to unit length. Returns the kept columns and the redundancies.
pub fn rank_analysis(
    x: &DMatrix<f64>,
    columns: &[usize],
    names: &[String],
    tol: f64,
) -> (Vec<usize>, Vec<Redundancy>) {
    let mut basis: Vec<DVector<f64>> = Vec::new();
    let mut kept: Vec<usize> = Vec::new();
    let mut kept_pos: Vec<usize> = Vec::new();
    let mut redundant = Vec::new();
    for (k, &c) in columns.iter().enumerate() {
        let col = x.column(k).into_owned();
        let norm = col.norm();
        if norm < 1e-12 {
            redundant.push(Redundancy {
                parameter: names[c].clone(),
                with: vec![],
                reason: "has no effect on the TCP position at these poses".into(),
            });
            continue;
        }
        let mut v = col / norm;
        let v0 = v.clone();
        // Modified Gram-Schmidt, twice for stability.
        for _ in 0..2 {
            for b in &basis {
                let d = b.dot(&v);
                v -= b * d;
            }
        }
        let rest = v.norm();
        if rest < tol {
            // Which kept parameters does it depend on? Least squares of v0 on their
            // normalised columns.
            let cols: Vec<DVector<f64>> = kept_pos
                .iter()
                .map(|&kk| {
                    let cc = x.column(kk).into_owned();
                    let n = cc.norm();
                    cc / n
                })
                .collect();
            let a = DMatrix::from_columns(&cols);
            let coef = a
                .clone()
                .svd(true, true)
                .solve(&v0, 1e-12)
                .unwrap_or_else(|_| DVector::zeros(cols.len()));
            let mut with: Vec<String> = kept
                .iter()
                .zip(coef.iter())
                .filter(|(_, w)| w.abs() > 1e-3)
                .map(|(&cc, _)| names[cc].clone())
                .collect();
            with.dedup();
            redundant.push(Redundancy {
                parameter: names[c].clone(),
                reason: format!(
                    "is a linear combination of {} at these poses (relative residual {:.1e}); \
                     fixed at its given value",
                    if with.is_empty() {
                        "other parameters".to_string()
                    } else {
                        with.join(", ")
                    },
                    rest
                ),
                with,
            });
        } else {
            basis.push(v / rest);
            kept.push(c);
            kept_pos.push(k);
        }
    }
    (kept, redundant)
}

/// The least-squares problem for Levenberg-Marquardt: residuals r = r_model - r_measured over
/// the identification samples, parameters restricted to the free columns.
struct PositionProblem<'a> {
    model: &'a dyn Model,
    samples: &'a [Sample],
    full: Vec<f64>,
    free: &'a [usize],
    /// The Jacobian at the start, when the caller has it already (the rank analysis): the
    /// solver's first request is served from it.
    first_jacobian: Option<DMatrix<f64>>,
}

impl PositionProblem<'_> {
    fn set_free(&mut self, x: &DVector<f64>) {
        for (&i, &v) in self.free.iter().zip(x.iter()) {
            self.full[i] = v;
        }
    }
}

impl crate::least_squares::Problem for PositionProblem<'_> {
    fn residuals(&mut self, x: &DVector<f64>) -> Option<DVector<f64>> {
        self.set_free(x);
        let mut r = DVector::zeros(3 * self.samples.len());
        for (i, s) in self.samples.iter().enumerate() {
            let d = self.model.position(&self.full, &s.obs) - s.measured;
            if !d.iter().all(|v| v.is_finite()) {
                return None;
            }
            r.fixed_rows_mut::<3>(3 * i).copy_from(&d);
        }
        Some(r)
    }

    fn jacobian(&mut self, x: &DVector<f64>) -> Option<DMatrix<f64>> {
        if let Some(j) = self.first_jacobian.take() {
            return Some(j);
        }
        self.set_free(x);
        let j = stacked_jacobian(self.model, &self.full, self.samples, self.free);
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

struct LmOutcome {
    params: Vec<f64>,
    rms_mm: f64,
    converged: bool,
    iterations: usize,
    evaluations: usize,
    termination: String,
}

fn run_lm(
    model: &dyn Model,
    samples: &[Sample],
    start: &[f64],
    free: &[usize],
    tolerance: f64,
    first_jacobian: Option<DMatrix<f64>>,
) -> Option<LmOutcome> {
    let mut problem = PositionProblem {
        model,
        samples,
        full: start.to_vec(),
        free,
        first_jacobian,
    };
    let x0 = DVector::from_iterator(free.len(), free.iter().map(|&i| start[i]));
    let settings = crate::least_squares::Settings {
        ftol: tolerance,
        xtol: tolerance,
        gtol: tolerance,
        ..Default::default()
    };
    let out = crate::least_squares::minimize(&mut problem, x0, &settings)?;
    let mut params = start.to_vec();
    for (&i, &v) in free.iter().zip(out.x.iter()) {
        params[i] = v;
    }
    let rms = error_stats(model, &params, samples).rms_mm;
    if !rms.is_finite() {
        return None;
    }
    Some(LmOutcome {
        params,
        rms_mm: rms,
        converged: out.termination.converged(),
        iterations: out.iterations,
        evaluations: out.evaluations,
        termination: format!("{:?}", out.termination),
    })
}

/// Maximum position error (m) over the samples: the R_inf residual of eq. 4.50.
struct MaxNormCost<'a> {
    model: &'a dyn Model,
    samples: &'a [Sample],
    base: Vec<f64>,
    free: &'a [usize],
}

impl CostFunction for MaxNormCost<'_> {
    type Param = DVector<f64>;
    type Output = f64;
    fn cost(&self, x: &DVector<f64>) -> Result<f64, argmin::core::Error> {
        let mut p = self.base.clone();
        for (&i, &v) in self.free.iter().zip(x.iter()) {
            p[i] = v;
        }
        let mut worst: f64 = 0.0;
        for s in self.samples {
            let e = (self.model.position(&p, &s.obs) - s.measured).norm();
            if !e.is_finite() {
                return Ok(f64::INFINITY);
            }
            worst = worst.max(e);
        }
        Ok(worst)
    }
}

fn run_nelder_mead(
    model: &dyn Model,
    samples: &[Sample],
    start: &[f64],
    free: &[usize],
    steps: &[f64],
    max_iters: u64,
) -> Result<(Vec<f64>, f64, usize, usize), String> {
    let mut current = start.to_vec();
    let cost = MaxNormCost {
        model,
        samples,
        base: start.to_vec(),
        free,
    };
    let mut best = cost
        .cost(&DVector::from_iterator(
            free.len(),
            free.iter().map(|&i| start[i]),
        ))
        .map_err(|e| e.to_string())?;
    let mut iterations = 0usize;
    let mut restarts = 0usize;
    let mut scale = 1.0;
    // Restart from the best vertex with a fresh simplex until a restart gains less than
    // 0.1 % (the thesis' "several recursive restarts" of fminsearch).
    while restarts < 12 && iterations < max_iters as usize {
        restarts += 1;
        let x0 = DVector::from_iterator(free.len(), free.iter().map(|&i| current[i]));
        let mut simplex = vec![x0.clone()];
        for (k, &st) in steps.iter().enumerate() {
            let mut v = x0.clone();
            v[k] += st * scale;
            simplex.push(v);
        }
        let solver = NelderMead::new(simplex)
            .with_sd_tolerance(1e-13)
            .map_err(|e| e.to_string())?;
        let problem = MaxNormCost {
            model,
            samples,
            base: current.clone(),
            free,
        };
        let remaining = (max_iters as usize).saturating_sub(iterations).max(1) as u64;
        let res = Executor::new(problem, solver)
            .configure(|s| s.max_iters(remaining))
            .run()
            .map_err(|e| e.to_string())?;
        let state = res.state();
        iterations += state.iter as usize;
        let Some(x) = state.best_param.clone() else {
            break;
        };
        let c = state.best_cost;
        let gain = (best - c) / best.max(1e-300);
        if c < best {
            for (&i, &v) in free.iter().zip(x.iter()) {
                current[i] = v;
            }
            best = c;
        }
        if gain < 1e-3 {
            if scale < 0.02 {
                break;
            }
            scale *= 0.1;
        }
    }
    Ok((current, best, iterations, restarts))
}

/// Identifies the free parameters of `start` from the samples.
pub fn identify(
    model: &dyn Model,
    start: &ParameterSet,
    samples: &[Sample],
    opts: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    identify_with_replicates(model, start, samples, samples, opts)
}

/// The encoder noise carried to the TCP, S = Jq diag(sq^2) Jq^T (m^2), `enc` the encoders'
/// standard deviations (rad).
pub(crate) fn encoder_covariance(
    model: &dyn Model,
    p: &[f64],
    obs: &crate::model::Observation,
    enc: &[f64],
) -> nalgebra::Matrix3<f64> {
    let jq = model.joint_jacobian(p, obs);
    let mut c = nalgebra::Matrix3::zeros();
    for (j, sq) in enc.iter().enumerate().take(jq.ncols()) {
        let col = jq.column(j);
        c += col * col.transpose() * (sq * sq);
    }
    c
}

/// Cycles that may be pooled for pure error: the same pose, measured in the same condition.
///
/// Cycles of one pose approached from other directions or carrying another payload differ by
/// what backlash or compliance does between them, which is not noise (issue 15: backlash
/// between the cycles of a pose had been counted as a 0.27 mm noise floor on a 0.02 mm CMM).
/// So a group holds the cycles that agree in the pose and in every discrete covariate
/// (`dir_*`, `payload_kg`). Time and temperature are continuous and never repeat;
/// what drift or heat does between cycles is taken out by evaluating the residuals of a model
/// that has those effects (the diagnosis re-estimates with its final model).
pub(crate) fn replicate_groups(samples: &[Sample]) -> Vec<Vec<&Sample>> {
    type Condition<'a> = (&'a str, &'a [Option<i8>], Option<u64>);
    let mut index: std::collections::HashMap<Condition, usize> = std::collections::HashMap::new();
    let mut groups: Vec<Vec<&Sample>> = Vec::new();
    for s in samples {
        let key = (
            s.pose.as_str(),
            s.obs.dir.as_slice(),
            s.obs.payload_kg.map(f64::to_bits),
        );
        match index.get(&key) {
            Some(&g) => groups[g].push(s),
            None => {
                index.insert(key, groups.len());
                groups.push(vec![s]);
            }
        }
    }
    groups
}

/// Pure-error estimate of the CMM noise from repeated cycles of a pose in one condition
/// ([`replicate_groups`]): the scatter of the residuals r_ij = r_measured - r_model(reading_ij)
/// about their group mean, less what the encoder noise explains. Returns (sum of squares
/// left, degrees of freedom).
pub(crate) fn replicate_noise(
    model: &dyn Model,
    p: &[f64],
    replicates: &[Sample],
    enc: &[f64],
) -> (f64, usize) {
    let mut ss = 0.0;
    let mut dof = 0usize;
    for group in replicate_groups(replicates) {
        let n = group.len();
        if n < 2 {
            continue;
        }
        let res: Vec<nalgebra::Vector3<f64>> = group
            .iter()
            .map(|s| s.measured - model.position(p, &s.obs))
            .collect();
        if !res.iter().all(|r| r.iter().all(|v| v.is_finite())) {
            continue;
        }
        let mean = res.iter().sum::<nalgebra::Vector3<f64>>() / n as f64;
        let mut enc_tr = 0.0;
        for s in &group {
            let jq = model.joint_jacobian(p, &s.obs);
            for (c, sq) in enc.iter().enumerate().take(jq.ncols()) {
                enc_tr += jq.column(c).norm_squared() * sq * sq;
            }
        }
        // E[sum |r - mean|^2] = (n - 1)/n * sum_j tr(Sigma_j), Sigma_j = s_c^2 I + S_enc,j.
        let factor = (n - 1) as f64 / n as f64;
        ss += res.iter().map(|r| (r - mean).norm_squared()).sum::<f64>() - factor * enc_tr;
        dof += 3 * (n - 1);
    }
    (ss, dof)
}

/// As [`identify`], with the noise estimate also drawing on repeated cycles (`replicates`,
/// e.g. the ISO 9283 reference poses measured 30 times). The CMM noise used for the
/// uncertainty is the larger of the residual estimate and the pooled one, so a model that
/// does not fit keeps its larger uncertainty while a good fit gains the replicates' many
/// degrees of freedom.
pub fn identify_with_replicates(
    model: &dyn Model,
    start: &ParameterSet,
    samples: &[Sample],
    replicates: &[Sample],
    opts: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    if samples.is_empty() {
        return Err(IdentifyError::NoSamples);
    }
    let names: Vec<String> = start.specs.iter().map(|s| s.name.clone()).collect();
    let p0 = start.si();
    let invalid: Vec<String> = samples
        .iter()
        .filter(|s| !model.position(&p0, &s.obs).iter().all(|v| v.is_finite()))
        .map(|s| format!("{} (cycle {})", s.pose, s.cycle))
        .collect();
    if !invalid.is_empty() {
        return Err(IdentifyError::InvalidPoses(invalid));
    }
    let requested = start.free_indices();
    if requested.is_empty() {
        return Err(IdentifyError::NoFreeParameters);
    }
    let data = 3 * samples.len();
    if data < requested.len() {
        return Err(IdentifyError::TooFewData {
            data,
            free: requested.len(),
        });
    }
    let mut warnings = Vec::new();

    // Rank analysis at the start point (eq. 4.53-4.56).
    let x0 = stacked_jacobian(model, &p0, samples, &requested);
    let (free, redundant) = rank_analysis(&x0, &requested, &names, opts.rank_tolerance);
    for r in &redundant {
        warnings.push(format!("parameter {} {}", r.parameter, r.reason));
    }
    if data == free.len() {
        warnings.push(
            "as many data values as free parameters: the fit interpolates and gives no \
             uncertainty"
                .into(),
        );
    }

    let (lm, starts) = fit_with_restarts(model, start, samples, &x0, &requested, &free, opts)?;
    if lm.rms_mm > opts.poor_fit_rms_mm {
        warnings.push(format!(
            "poor fit: RMS position error {:.3} mm after {starts} starts; the campaign may \
             contain outliers or an effect the model lacks",
            lm.rms_mm
        ));
    }
    let mut params = lm.params.clone();
    let mut solver = SolverReport {
        method: "levenberg-marquardt".into(),
        converged: lm.converged,
        iterations: lm.iterations,
        evaluations: lm.evaluations,
        starts,
        termination: lm.termination.clone(),
    };
    if opts.residual == Residual::Linf {
        (params, solver) = minimax_refinement(model, start, samples, params, &free, opts)?;
        warnings.push(
            "R_inf residual: standard deviations are the least-squares approximation at the \
             minimax solution"
                .into(),
        );
    }

    let errors = crate::accuracy::position_errors_mm(model, &params, samples);
    let r2 = errors.iter().map(|e| e * e).sum::<f64>().sqrt();
    let rinf = errors.iter().cloned().fold(0.0, f64::max);
    let enc = opts
        .encoder_noise_rad
        .clone()
        .unwrap_or_else(|| model.encoder_noise());
    let free_names: Vec<String> = free.iter().map(|&i| names[i].clone()).collect();
    let stats = if opts.uncertainty {
        let u = uncertainty(model, start, &params, samples, replicates, &free, &enc);
        for (a, b, r) in u.strong_correlations() {
            warnings.push(format!(
                "parameters {} and {} are strongly correlated ({:.4}); their values are \
                 uncertain individually",
                free_names[a], free_names[b], r
            ));
        }
        u
    } else {
        Uncertainty::skipped(start.len(), free.len())
    };

    let mut out = start.clone();
    out.set_si(&params);
    for i in 0..out.len() {
        out.free[i] = free.contains(&i);
    }
    Ok(Identification {
        params: out,
        std: stats.std,
        free_names,
        correlation: stats.correlation,
        redundant,
        singular_values: stats.singular_values,
        r2_mm: r2,
        rinf_mm: rinf,
        sigma_mm: stats.sigma2.sqrt() * 1e3,
        encoder_noise_deg: enc.iter().map(|s| s.to_degrees()).collect(),
        solver,
        warnings,
    })
}

/// Levenberg-Marquardt from the given start (the nominal model unless told otherwise), and
/// from random starts around it while the fit stays poor (unconverged, or an RMS above
/// `opts.poor_fit_rms_mm`): the best outcome and the number of starts.
fn fit_with_restarts(
    model: &dyn Model,
    start: &ParameterSet,
    samples: &[Sample],
    x0: &DMatrix<f64>,
    requested: &[usize],
    free: &[usize],
    opts: &IdentifyOptions,
) -> Result<(LmOutcome, usize), IdentifyError> {
    let p0 = start.si();
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let mut starts = 1;
    // The rank analysis' Jacobian, restricted to the kept columns, is LM's first one.
    let kept_columns: Vec<usize> = free
        .iter()
        .filter_map(|c| requested.iter().position(|r| r == c))
        .collect();
    let first = (x0.iter().all(|v| v.is_finite())).then(|| x0.select_columns(&kept_columns));
    let mut best = run_lm(model, samples, &p0, free, opts.tolerance, first);
    let poor = |o: &Option<LmOutcome>| match o {
        None => true,
        Some(o) => !o.converged || o.rms_mm > opts.poor_fit_rms_mm,
    };
    if poor(&best) {
        // Multi-start: random deviations of a few times the typical magnitudes.
        for _ in 0..opts.multistart {
            let mut s = p0.clone();
            for &i in free {
                let spec = &start.specs[i];
                let span = 3.0 * spec.typical * spec.unit.to_si();
                s[i] += rng.random_range(-span..=span);
            }
            starts += 1;
            let o = run_lm(model, samples, &s, free, opts.tolerance, None);
            let better = match (&o, &best) {
                (Some(a), Some(b)) => a.rms_mm < b.rms_mm,
                (Some(_), None) => true,
                _ => false,
            };
            if better {
                best = o;
            }
            if !poor(&best) {
                break;
            }
        }
    }
    match best {
        Some(lm) => Ok((lm, starts)),
        None => Err(IdentifyError::Failed(format!(
            "no finite solution from {starts} starts; the data may not belong to this model"
        ))),
    }
}

/// The R_inf (minimax) residual: Nelder-Mead (argmin) from the least-squares solution.
fn minimax_refinement(
    model: &dyn Model,
    start: &ParameterSet,
    samples: &[Sample],
    params: Vec<f64>,
    free: &[usize],
    opts: &IdentifyOptions,
) -> Result<(Vec<f64>, SolverReport), IdentifyError> {
    let steps: Vec<f64> = free
        .iter()
        .map(|&i| 0.2 * start.specs[i].typical * start.specs[i].unit.to_si())
        .collect();
    let (p, _cost, iters, restarts) = run_nelder_mead(
        model,
        samples,
        &params,
        free,
        &steps,
        opts.max_nelder_mead_iterations,
    )
    .map_err(|e| IdentifyError::Failed(format!("nelder-mead: {e}")))?;
    let converged = iters < opts.max_nelder_mead_iterations as usize;
    Ok((
        p,
        SolverReport {
            method: "nelder-mead (argmin), started from the levenberg-marquardt solution".into(),
            converged,
            iterations: iters,
            evaluations: iters,
            starts: restarts,
            termination: if converged {
                "simplex converged".into()
            } else {
                "iteration limit reached".into()
            },
        },
    ))
}

/// Parameter uncertainty at a least-squares solution: the SVD (eq. 4.56) of the
/// column-normalised error propagation matrix X (eq. 4.54) gives the normal matrix's inverse,
/// and the covariance is the least-squares sandwich with the encoder noise carried through
/// the joint Jacobian.
struct Uncertainty {
    /// Standard deviation per parameter of the set (interface units), `None` for fixed ones.
    std: Vec<Option<f64>>,
    /// Correlation of the free parameters (their order).
    correlation: DMatrix<f64>,
    /// Singular values of the column-normalised error propagation matrix, descending.
    singular_values: Vec<f64>,
    /// CMM noise variance per coordinate (m^2).
    sigma2: f64,
}

impl Uncertainty {
    /// No uncertainty computed (`IdentifyOptions::uncertainty` off: the diagnosis' many
    /// trial fits need only the parameters).
    fn skipped(parameters: usize, free: usize) -> Uncertainty {
        Uncertainty {
            std: vec![None; parameters],
            correlation: DMatrix::zeros(free, free),
            singular_values: Vec::new(),
            sigma2: 0.0,
        }
    }

    /// Pairs of free parameters (indices into the free list) correlated above 0.995.
    fn strong_correlations(&self) -> Vec<(usize, usize, f64)> {
        let k = self.correlation.nrows();
        let mut out = Vec::new();
        for a in 0..k {
            for b in (a + 1)..k {
                let r = self.correlation[(a, b)];
                if r.abs() > 0.995 {
                    out.push((a, b, r));
                }
            }
        }
        out
    }
}

/// The column-normalised error propagation matrix X (eq. 4.54) and the pseudo-inverse of its
/// normal matrix from the SVD (eq. 4.56), A^-1 = V S^-2 V^T over the directions the data
/// determine (singular values above 1e-12 of the largest). The identification's uncertainty
/// and the diagnosis' reference test (`diagnose/reference.rs`) both start from it.
pub(crate) struct NormalInverse {
    /// X with each column scaled to unit norm.
    pub xn: DMatrix<f64>,
    /// The norms the columns were divided by.
    pub norms: Vec<f64>,
    pub a_inv: DMatrix<f64>,
    /// Singular values of `xn`, in the SVD's order.
    pub singular_values: DVector<f64>,
}

impl NormalInverse {
    pub fn new(x: DMatrix<f64>) -> NormalInverse {
        let norms: Vec<f64> = x.column_iter().map(|c| c.norm().max(1e-300)).collect();
        let mut xn = x;
        for (k, n) in norms.iter().enumerate() {
            xn.column_mut(k).scale_mut(1.0 / n);
        }
        let svd = xn.clone().svd(false, true);
        let k = norms.len();
        let mut a_inv = DMatrix::zeros(k, k);
        if let Some(vt) = &svd.v_t {
            let smax = svd.singular_values.max();
            for (idx, &s) in svd.singular_values.iter().enumerate() {
                if s <= smax * 1e-12 {
                    continue;
                }
                let v = vt.row(idx).transpose();
                a_inv += (&v * v.transpose()) / (s * s);
            }
        }
        NormalInverse {
            xn,
            norms,
            a_inv,
            singular_values: svd.singular_values,
        }
    }

    /// The encoder noise of each sample carried into position noise, S_i = Jq diag(sq^2)
    /// Jq^T, and into the normal equations: B = sum X_i^T S_i X_i (normalised) and sum tr S_i.
    pub fn encoder_term(
        &self,
        model: &dyn Model,
        params: &[f64],
        samples: &[Sample],
        enc: &[f64],
    ) -> (DMatrix<f64>, f64) {
        let k = self.norms.len();
        let mut b = DMatrix::zeros(k, k);
        let mut tr_s = 0.0;
        if enc.iter().any(|s| *s > 0.0) {
            for (i, smp) in samples.iter().enumerate() {
                let s_i = encoder_covariance(model, params, &smp.obs, enc);
                tr_s += s_i.trace();
                let xi = self.xn.rows(3 * i, 3);
                b += xi.transpose() * s_i * xi;
            }
        }
        (b, tr_s)
    }

    /// The parameter covariance in SI units, with positions of covariance s_c^2 I + S_i:
    /// the sandwich A^-1 (s_c^2 A + B) A^-1 = s_c^2 A^-1 + A^-1 B A^-1, columns unscaled.
    pub fn covariance(&self, sigma2: f64, b: &DMatrix<f64>) -> DMatrix<f64> {
        let mut cov = &self.a_inv * sigma2 + &self.a_inv * b * &self.a_inv;
        let k = self.norms.len();
        for a in 0..k {
            for bb in 0..k {
                cov[(a, bb)] /= self.norms[a] * self.norms[bb];
            }
        }
        cov
    }
}

fn uncertainty(
    model: &dyn Model,
    start: &ParameterSet,
    params: &[f64],
    samples: &[Sample],
    replicates: &[Sample],
    free: &[usize],
    enc: &[f64],
) -> Uncertainty {
    let dof = (3 * samples.len()).saturating_sub(free.len());
    let rss_m2: f64 = samples
        .iter()
        .map(|s| (model.position(params, &s.obs) - s.measured).norm_squared())
        .sum();
    let ni = NormalInverse::new(stacked_jacobian(model, params, samples, free));
    let singular_values: Vec<f64> = {
        let mut s: Vec<f64> = ni.singular_values.iter().cloned().collect();
        s.sort_by(|a, b| b.total_cmp(a));
        s
    };
    let k = free.len();
    // s_c^2 is the part of the residual the encoders do not explain:
    // E[RSS] = s_c^2 (m - k) + tr((I-H) S).
    let (b, tr_s) = ni.encoder_term(model, params, samples, enc);
    let tr_hs = (&ni.a_inv * &b).trace();
    let resid_ss = (rss_m2 - (tr_s - tr_hs)).max(0.0);
    let (rep_ss, rep_dof) = replicate_noise(model, params, replicates, enc);
    let sigma2_resid = if dof > 0 { resid_ss / dof as f64 } else { 0.0 };
    let sigma2 = if dof + rep_dof > 0 {
        let pooled = (resid_ss + rep_ss.max(0.0)) / (dof + rep_dof) as f64;
        sigma2_resid.max(pooled)
    } else {
        0.0
    };
    let cov = ni.covariance(sigma2, &b);
    let mut std = vec![None; start.len()];
    for (a, &i) in free.iter().enumerate() {
        std[i] = Some(cov[(a, a)].max(0.0).sqrt() / start.specs[i].unit.to_si());
    }
    let mut correlation = DMatrix::zeros(k, k);
    for a in 0..k {
        for b in 0..k {
            let d = (cov[(a, a)] * cov[(b, b)]).sqrt();
            correlation[(a, b)] = if d > 0.0 { cov[(a, b)] / d } else { 0.0 };
        }
    }
    Uncertainty {
        std,
        correlation,
        singular_values,
        sigma2,
    }
}
