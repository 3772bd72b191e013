//! Levenberg-Marquardt on the normal equations, for the identification's many fits.
//!
//! The identification problems are tall and thin: thousands of poses (three residuals each)
//! against 10 to 40 parameters, fitted hundreds of times by the diagnosis. A QR factorisation
//! of the stacked Jacobian per iteration (MINPACK's `lmder`, the `levenberg-marquardt` crate)
//! costs `2 m n^2` flops; forming `J^T J` costs half of `m n^2` and the damped step is then a
//! Cholesky solve of an `n x n` system. The squared condition number is harmless here: the
//! columns are scaled to unit length (Marquardt's scaling) and the rank analysis of
//! [`crate::identify::rank_analysis`] has already fixed the parameters the poses cannot
//! separate, so the scaled normal matrix stays far from singular.
//!
//! The damping follows K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least
//! squares problems", 2nd ed., IMM DTU 2004, Algorithm 3.16 (Nielsen's update of mu from the
//! gain ratio); the stopping tests are MINPACK's (J. J. More et al., "User guide for
//! MINPACK-1", ANL-80-74, 1980, section 2.3: relative reduction, relative step, and the
//! cosine between the residual and the Jacobian's columns).
//!
//! A trial point where the model has no value (non-finite residuals: an open four-bar
//! closure) is a failed step: the damping grows and the step shrinks back into the domain.

use nalgebra::{DMatrix, DVector};

/// A least-squares problem `min |r(x)|^2`.
pub trait Problem {
    /// Residuals at `x`, `None` (or non-finite entries) where the model has no value.
    fn residuals(&mut self, x: &DVector<f64>) -> Option<DVector<f64>>;
    /// Jacobian of the residuals at `x` (rows: residuals, columns: parameters).
    fn jacobian(&mut self, x: &DVector<f64>) -> Option<DMatrix<f64>>;
}

/// Stopping tolerances (MINPACK's meaning) and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Stop when both the actual and the predicted relative reduction of the sum of squares
    /// are at most this.
    pub ftol: f64,
    /// Stop when the scaled step is at most this relative to the scaled parameters.
    pub xtol: f64,
    /// Stop when the largest cosine between the residual and a Jacobian column is at most
    /// this (the residual is orthogonal to what the parameters can do).
    pub gtol: f64,
    /// Limit on the Jacobian evaluations.
    pub max_iterations: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            ftol: 1e-15,
            xtol: 1e-15,
            gtol: 1e-15,
            max_iterations: 200,
        }
    }
}

/// Why the iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The residual is zero.
    ExactFit,
    /// Actual and predicted relative reductions at most `ftol`.
    SmallReduction,
    /// Relative step at most `xtol`.
    SmallStep,
    /// Residual orthogonal to the Jacobian's columns within `gtol`.
    SmallGradient,
    /// The damping grew until no step reduced the sum of squares: at a minimum to the
    /// precision of the arithmetic.
    NoImprovementPossible,
    /// `max_iterations` reached.
    IterationLimit,
}

impl Termination {
    /// Whether the point reached is a minimum (every reason but the iteration limit).
    pub fn converged(self) -> bool {
        self != Termination::IterationLimit
    }
}

/// The result of [`minimize`].
#[derive(Debug, Clone)]
pub struct Outcome {
    pub x: DVector<f64>,
    /// Sum of squared residuals at `x`.
    pub sum_of_squares: f64,
    /// Jacobian evaluations.
    pub iterations: usize,
    /// Residual evaluations.
    pub evaluations: usize,
    pub termination: Termination,
}

fn finite(r: &DVector<f64>) -> bool {
    r.iter().all(|v| v.is_finite())
}

/// Minimises `|r(x)|^2` from `x0`. `None` when the residuals or the Jacobian at `x0` are not
/// finite.
pub fn minimize(
    problem: &mut dyn Problem,
    x0: DVector<f64>,
    settings: &Settings,
) -> Option<Outcome> {
    let n = x0.len();
    let mut x = x0;
    let mut r = problem.residuals(&x).filter(finite)?;
    let mut evaluations = 1;
    let mut f = r.norm_squared();
    let mut iterations = 0;
    let done = |x: DVector<f64>, f: f64, iterations, evaluations, termination| {
        Some(Outcome {
            x,
            sum_of_squares: f,
            iterations,
            evaluations,
            termination,
        })
    };
    if f == 0.0 || n == 0 {
        return done(x, f, iterations, evaluations, Termination::ExactFit);
    }
    // Column scales: the largest column norm seen so far (MINPACK's mode 1), never zero.
    let mut d = DVector::from_element(n, 0.0);
    let mut mu = 0.0;
    let mut nu = 2.0;
    'outer: loop {
        let j = problem.jacobian(&x)?;
        iterations += 1;
        if !j.iter().all(|v| v.is_finite()) {
            return None;
        }
        // Through the transpose: the matrix product then runs nalgebra's blocked kernel,
        // several times faster here than the column dot products of `tr_mul`.
        let jt = j.transpose();
        let a = &jt * &j;
        let g = &jt * &r;
        for i in 0..n {
            let c = a[(i, i)].max(0.0).sqrt();
            d[i] = if d[i] > c { d[i] } else { c };
            if d[i] == 0.0 {
                d[i] = 1.0;
            }
        }
        // Scaled normal matrix (unit diagonal for the current columns) and gradient.
        let mut a_s = a;
        for i in 0..n {
            for k in 0..n {
                a_s[(i, k)] /= d[i] * d[k];
            }
        }
        let g_s = g.component_div(&d);
        let r_norm = f.sqrt();
        let cosine = (0..n)
            .map(|i| {
                let c = a_s[(i, i)].sqrt();
                if c > 0.0 {
                    (g_s[i] / (c * r_norm)).abs()
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        if cosine <= settings.gtol {
            return done(x, f, iterations, evaluations, Termination::SmallGradient);
        }
        if iterations == 1 {
            mu = 1e-3 * (0..n).map(|i| a_s[(i, i)]).fold(0.0, f64::max);
        }
        // Inner loop: damped steps until one reduces the sum of squares.
        loop {
            let mut m = a_s.clone();
            for i in 0..n {
                m[(i, i)] += mu;
            }
            let Some(chol) = m.cholesky() else {
                if !raise_damping(&mut mu, &mut nu) {
                    return done(
                        x,
                        f,
                        iterations,
                        evaluations,
                        Termination::NoImprovementPossible,
                    );
                }
                continue;
            };
            let h_s = -chol.solve(&g_s);
            let x_s_norm = x.component_mul(&d).norm();
            if h_s.norm() <= settings.xtol * (x_s_norm + settings.xtol) {
                return done(x, f, iterations, evaluations, Termination::SmallStep);
            }
            // Predicted reduction of the linear model: h^T (mu h - g), scaled coordinates.
            let predicted = h_s.dot(&(&h_s * mu - &g_s));
            if predicted <= 4.0 * f64::EPSILON * f {
                // Below the rounding of the sum of squares itself: no step can show a gain
                // (MINPACK's info 6, "no further reduction is possible").
                return done(
                    x,
                    f,
                    iterations,
                    evaluations,
                    Termination::NoImprovementPossible,
                );
            }
            let h = h_s.component_div(&d);
            let x_new = &x + &h;
            let trial = problem.residuals(&x_new);
            evaluations += 1;
            let f_new = match &trial {
                Some(rn) if finite(rn) => rn.norm_squared(),
                _ => f64::INFINITY,
            };
            let actual = f - f_new;
            // `predicted` is positive here (checked above).
            if f_new.is_finite() && actual > 0.0 {
                let rho = actual / predicted;
                x = x_new;
                r = trial.expect("finite trial residuals");
                f = f_new;
                mu *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                if f == 0.0 {
                    return done(x, f, iterations, evaluations, Termination::ExactFit);
                }
                let old = f + actual;
                if actual / old <= settings.ftol && predicted / old <= settings.ftol {
                    return done(x, f, iterations, evaluations, Termination::SmallReduction);
                }
                if iterations >= settings.max_iterations {
                    return done(x, f, iterations, evaluations, Termination::IterationLimit);
                }
                continue 'outer;
            }
            if !raise_damping(&mut mu, &mut nu) {
                return done(
                    x,
                    f,
                    iterations,
                    evaluations,
                    Termination::NoImprovementPossible,
                );
            }
        }
    }
}

/// After a failed step: mu *= nu, nu *= 2 (Madsen et al., Algorithm 3.16). False when the
/// damping has grown past any useful step.
fn raise_damping(mu: &mut f64, nu: &mut f64) -> bool {
    *mu *= *nu;
    *nu *= 2.0;
    mu.is_finite() && *mu <= 1e30
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Rosenbrock as least squares: r = (10 (x2 - x1^2), 1 - x1), minimum (1, 1) with r = 0.
    struct Rosenbrock;

    impl Problem for Rosenbrock {
        fn residuals(&mut self, x: &DVector<f64>) -> Option<DVector<f64>> {
            Some(DVector::from_vec(vec![
                10.0 * (x[1] - x[0] * x[0]),
                1.0 - x[0],
            ]))
        }
        fn jacobian(&mut self, x: &DVector<f64>) -> Option<DMatrix<f64>> {
            Some(DMatrix::from_row_slice(
                2,
                2,
                &[-20.0 * x[0], 10.0, -1.0, 0.0],
            ))
        }
    }

    #[test]
    fn rosenbrock_from_the_classic_start_reaches_the_minimum() {
        let out = minimize(
            &mut Rosenbrock,
            DVector::from_vec(vec![-1.2, 1.0]),
            &Settings::default(),
        )
        .expect("finite");
        assert!(out.termination.converged(), "{:?}", out.termination);
        assert_relative_eq!(out.x[0], 1.0, epsilon = 1e-10);
        assert_relative_eq!(out.x[1], 1.0, epsilon = 1e-10);
        assert!(out.sum_of_squares < 1e-20);
    }

    /// Exponential decay y = a exp(-b t) + noise-free data: a nonzero-residual-free fit with
    /// badly scaled parameters (a ~ 1e3, b ~ 1e-2).
    struct Decay {
        t: Vec<f64>,
        y: Vec<f64>,
    }

    impl Problem for Decay {
        fn residuals(&mut self, x: &DVector<f64>) -> Option<DVector<f64>> {
            Some(DVector::from_iterator(
                self.t.len(),
                self.t
                    .iter()
                    .zip(&self.y)
                    .map(|(t, y)| x[0] * (-x[1] * t).exp() - y),
            ))
        }
        fn jacobian(&mut self, x: &DVector<f64>) -> Option<DMatrix<f64>> {
            let mut j = DMatrix::zeros(self.t.len(), 2);
            for (i, t) in self.t.iter().enumerate() {
                let e = (-x[1] * t).exp();
                j[(i, 0)] = e;
                j[(i, 1)] = -x[0] * t * e;
            }
            Some(j)
        }
    }

    #[test]
    fn badly_scaled_parameters_are_recovered() {
        let t: Vec<f64> = (0..50).map(|k| k as f64 * 4.0).collect();
        let y = t.iter().map(|t| 1500.0 * (-0.013 * t).exp()).collect();
        let out = minimize(
            &mut Decay { t, y },
            DVector::from_vec(vec![1000.0, 0.02]),
            &Settings::default(),
        )
        .expect("finite");
        assert_relative_eq!(out.x[0], 1500.0, max_relative = 1e-10);
        assert_relative_eq!(out.x[1], 0.013, max_relative = 1e-10);
    }

    /// A residual with no value beyond x = 1 (like an open four-bar): the step back into the
    /// domain must be found, and the minimum on the boundary side reached.
    struct Domain;

    impl Problem for Domain {
        fn residuals(&mut self, x: &DVector<f64>) -> Option<DVector<f64>> {
            if x[0] >= 1.0 {
                return None;
            }
            Some(DVector::from_vec(vec![(1.0 - x[0]).sqrt() - 0.5]))
        }
        fn jacobian(&mut self, x: &DVector<f64>) -> Option<DMatrix<f64>> {
            Some(DMatrix::from_element(1, 1, -0.5 / (1.0 - x[0]).sqrt()))
        }
    }

    #[test]
    fn steps_out_of_the_domain_are_refused() {
        let out = minimize(
            &mut Domain,
            DVector::from_vec(vec![-3.0]),
            &Settings::default(),
        )
        .expect("finite at the start");
        // sqrt(1 - x) = 0.5 at x = 0.75.
        assert_relative_eq!(out.x[0], 0.75, epsilon = 1e-10);
    }

    #[test]
    fn a_start_without_a_value_is_none() {
        assert!(minimize(
            &mut Domain,
            DVector::from_vec(vec![2.0]),
            &Settings::default()
        )
        .is_none());
    }
}
