//! From raw CMM data to TCP positions (thesis section 4.3): sphere fit of the adapter LEDs,
//! rigid registration camera -> robot frame from reference marks, burst reduction into a
//! campaign, and the drift of a fixed reference LED.
//!
//! The thesis' measurement chain: an optical CMM (Nikon K600) sees infrared LEDs on an
//! adapter at the wrist; the TCP is the centre of the spheres the LEDs trace while the
//! adapter turns about the three wrist axes (4.3, Figure 4-9); positions are expressed in
//! the camera frame and moved to the frame/robot coordinate system through reference marks
//! probed with the SpaceProbe; every reading is a 1 s burst at 50 Hz that is averaged; a
//! fixed reference LED shows the drift over a campaign (Table 4-3).
//!
//! Pure functions on text and data (no I/O, builds for wasm32), so the CLI, the server's
//! jobs and the browser compute the same numbers. Every input error is a
//! [`CsvError`](crate::campaign::CsvError) with line and column; a file that reads but
//! cannot give an answer (collinear path, collinear or mirrored marks) is
//! [`MeasureError::Degenerate`]. File columns: `docs/measurement.md`.

use std::fmt;

use nalgebra::{DMatrix, DVector, Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use crate::campaign::CsvError;

pub mod drift;
pub mod reduce;
pub mod register;
pub mod sphere;
pub(crate) mod table;

pub use drift::{
    drift, drift_csv, parse_drift, DriftOptions, DriftPoint, DriftReport, DriftSample,
};
pub use reduce::{
    parse_bursts, reduce, reduce_csv, BurstSummary, RawBursts, RawSample, ReduceOptions,
    ReduceReport, Reduced,
};
pub use register::{
    parse_marks, register, register_csv, MarkResidual, MeasuredMark, NominalFrame, NominalMark,
    RegisterReport, RigidTransform,
};
pub use sphere::{
    parse_led_paths, sphere_fit, sphere_fit_csv, LedPath, LedSphere, SphereFitOptions,
    SphereFitReport,
};

/// Positions in the camera frame are accepted up to this distance from its origin: beyond
/// the range of any optical CMM or laser tracker, so a larger value is a unit mistake.
pub const CAMERA_RANGE_MM: f64 = 20_000.0;

/// Why a measurement step gave no result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum MeasureError {
    /// The file has problems, each with its line and column; nothing of it was used.
    Input { errors: Vec<CsvError> },
    /// The data reads, but its geometry cannot determine the answer.
    Degenerate { message: String },
}

impl MeasureError {
    pub(crate) fn degenerate(message: impl Into<String>) -> Self {
        MeasureError::Degenerate {
            message: message.into(),
        }
    }
}

impl fmt::Display for MeasureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeasureError::Input { errors } => {
                write!(f, "{} error(s)", errors.len())?;
                for e in errors {
                    write!(f, "\n  {e}")?;
                }
                Ok(())
            }
            MeasureError::Degenerate { message } => f.write_str(message),
        }
    }
}

impl std::error::Error for MeasureError {}

impl From<Vec<CsvError>> for MeasureError {
    fn from(errors: Vec<CsvError>) -> Self {
        MeasureError::Input { errors }
    }
}

// ---------------------------------------------------------------------------------------
// Shared numerics
// ---------------------------------------------------------------------------------------

/// Principal rms extents of a point cloud about its centroid, largest first, and the
/// centroid. The extents tell a line (one large) and a plane (two large) from a 3-D cloud.
pub(crate) fn principal_extents(points: &[Vector3<f64>]) -> ([f64; 3], Vector3<f64>) {
    let n = points.len().max(1) as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    cov /= n;
    let eig = SymmetricEigen::new(cov);
    let mut ev: Vec<f64> = eig.eigenvalues.iter().map(|v| v.max(0.0).sqrt()).collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    ([ev[0], ev[1], ev[2]], mean)
}

/// Result of [`least_squares`].
pub(crate) struct LsqFit {
    pub x: DVector<f64>,
    pub residuals: DVector<f64>,
    pub jacobian: DMatrix<f64>,
    pub converged: bool,
}

/// A small Levenberg-Marquardt (Gauss-Newton with Marquardt's diagonal damping) for the
/// few-parameter geometric fits here; `f` returns the residuals and their Jacobian. The
/// fits start from a closed-form solution, so a plain damped Gauss-Newton converges in a
/// handful of steps; a dedicated loop keeps the fits free of solver configuration.
pub(crate) fn least_squares<F>(x0: DVector<f64>, max_iter: usize, f: F) -> Option<LsqFit>
where
    F: Fn(&DVector<f64>) -> (DVector<f64>, DMatrix<f64>),
{
    let mut x = x0;
    let (mut r, mut j) = f(&x);
    let mut cost = r.norm_squared();
    if !cost.is_finite() {
        return None;
    }
    let mut lambda = 1e-3;
    let mut converged = false;
    for _ in 0..max_iter {
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut step_taken = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for k in 0..a.nrows() {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = -chol.solve(&g);
            let trial = &x + &delta;
            let (rt, jt) = f(&trial);
            let ct = rt.norm_squared();
            if ct.is_finite() && ct <= cost {
                let small_step = delta.norm() <= 1e-12 * (1.0 + x.norm());
                let small_gain = cost - ct <= 1e-14 * cost.max(1e-300);
                x = trial;
                r = rt;
                j = jt;
                cost = ct;
                lambda = (lambda / 3.0).max(1e-12);
                step_taken = true;
                if small_step || small_gain {
                    converged = true;
                }
                break;
            }
            lambda *= 4.0;
        }
        if !step_taken {
            // No damping gives a decrease: at a minimum to working precision.
            converged = true;
        }
        if converged {
            break;
        }
    }
    Some(LsqFit {
        x,
        residuals: r,
        jacobian: j,
        converged,
    })
}

/// Covariance sigma^2 (J^T J)^-1 of a least-squares fit, sigma^2 from the residuals with
/// n - p degrees of freedom. None when J^T J is singular or there is no redundancy.
pub(crate) fn covariance(fit: &LsqFit) -> Option<DMatrix<f64>> {
    let n = fit.residuals.len();
    let p = fit.x.len();
    if n <= p {
        return None;
    }
    let s2 = fit.residuals.norm_squared() / (n - p) as f64;
    let jtj = fit.jacobian.transpose() * &fit.jacobian;
    let inv = jtj.cholesky()?.inverse();
    Some(inv * s2)
}

/// Mean and sample standard deviation (n - 1); std is 0 for a single value.
pub(crate) fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let ss: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
    (mean, (ss / (n - 1) as f64).sqrt())
}

/// Median of a non-empty slice (copied, NaN-free by construction of the callers).
pub(crate) fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Rounds for the JSON reports (micrometre-level numbers stay readable).
pub(crate) fn round(v: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (v * k).round() / k
}
