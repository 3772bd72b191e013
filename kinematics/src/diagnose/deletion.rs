//! The per-pose test of what remains: is one pose's residual larger than the noise allows,
//! once its own pull on the fit is taken into account?
//!
//! The statistic is the deletion (leave-one-pose-out) statistic of regression diagnostics
//! (D. A. Belsley, E. Kuh, R. E. Welsch, "Regression Diagnostics", Wiley 1980, ch. 2;
//! R. D. Cook, S. Weisberg, "Residuals and Influence in Regression", 1982, section 2.2),
//! linearised at the fit: with the free columns' Jacobian J, the projection H = Q Q^T onto
//! its column space and the noise covariance Sigma (CMM plus encoder noise per sample), the
//! residual is e = (I - H) eps, so the residual of pose P has covariance
//!
//! C_PP = [(I - H) Sigma (I - H)]_PP = Sigma_PP - H_P. Sigma_.P - Sigma_P. H_.P + (H Sigma H)_PP,
//!
//! and t_P = e_P^T C_PP^+ e_P follows chi-square with rank(C_PP) degrees of freedom when the
//! model is right. For a homoscedastic linear model this is exactly the statistic of the
//! pose's leave-one-out prediction error against its own prediction variance.
//!
//! Why not the cross-validated residual against the noise alone: a pose far from the others
//! (the edge of the workspace) is predicted from the other folds with the uncertainty of an
//! extrapolation, so its held-out error is large with nothing wrong in the model. In the
//! matrix of docs/diagnosis-matrix.md that flagged single poses at 0.09-0.17 mm on a
//! 0.02 mm CMM with the true effects found and the reference AP equal to the declared fit's.

use nalgebra::{DMatrix, Matrix3, SymmetricEigen, Vector3};

use super::{CandidateFit, Data, PoseResidual};
use crate::accuracy::Sample;
use crate::model::Model;
use crate::stats::{chi2_sf, f_sf};

/// What remains after the fit, against the noise.
pub(super) struct StructureLeft {
    /// Of the whole residual.
    pub p_value: f64,
    /// The poses whose own test rejects (Bonferroni), most significant first.
    pub poses: Vec<PoseResidual>,
}

/// The final residual against the noise floor, overall and per pose. A noise estimated from
/// the cycles is uncertain itself: the residual against pure error is then the lack-of-fit
/// F test (N. R. Draper, H. Smith, Applied Regression Analysis, 3rd ed., section 2.1) with
/// the pure error's degrees of freedom (`noise_dof`); a noise stated by the user is taken as
/// known (chi-square). `cov` is each sample's noise covariance, `cv_resid` its held-out
/// residual (reported for the poses flagged).
#[allow(clippy::too_many_arguments)]
pub(super) fn structure_left(
    fitted: &CandidateFit,
    p: &[f64],
    samples: &[Sample],
    data: &Data,
    cv_resid: &[Vector3<f64>],
    cov: &dyn Fn(&Sample) -> Matrix3<f64>,
    noise_dof: Option<usize>,
    unexplained_p: f64,
) -> StructureLeft {
    let poses = data.poses.len();
    let mut t_all = 0.0;
    let mut n_pose = vec![0usize; poses];
    let mut r_pose = vec![0.0; poses];
    for (i, s) in samples.iter().enumerate() {
        let inv = cov(s).try_inverse().unwrap_or_else(Matrix3::zeros);
        let e = s.measured - fitted.model.position(p, &s.obs);
        t_all += (e.transpose() * inv * e)[(0, 0)];
        let k = data.pose_of[i];
        n_pose[k] += 1;
        r_pose[k] += cv_resid[i].norm_squared();
    }
    let pose_stats = pose_statistics(
        &fitted.model,
        p,
        &fitted.params.free_indices(),
        samples,
        &data.pose_of,
        poses,
        cov,
    );
    let tail = |t: f64, d: f64| match noise_dof {
        Some(pe) => f_sf(t / d, d, pe as f64),
        None => chi2_sf(t, d),
    };
    let dof = (3 * samples.len()).saturating_sub(fitted.k).max(1) as f64;
    let p_value = tail(t_all, dof);
    let bonferroni = unexplained_p / poses.max(1) as f64;
    let mut flagged: Vec<PoseResidual> = (0..poses)
        .filter_map(|k| {
            let (t, d) = pose_stats[k];
            if d == 0 {
                return None;
            }
            let p = tail(t, d as f64);
            (p < bonferroni).then(|| PoseResidual {
                pose: data.poses[k].clone(),
                residual_mm: (r_pose[k] / n_pose[k].max(1) as f64).sqrt() * 1e3,
                p_value: p,
            })
        })
        .collect();
    flagged.sort_by(|a, b| a.p_value.total_cmp(&b.p_value));
    StructureLeft {
        p_value,
        poses: flagged,
    }
}

/// Relative size below which an eigenvalue counts as zero (rank decisions).
const RANK_TOL: f64 = 1e-10;

/// The deletion statistic of each pose and its degrees of freedom ([module docs](self)).
/// `free` are the parameter indices fitted, `cov` each sample's noise covariance (m^2),
/// `pose_of` each sample's pose index among `poses`.
pub(super) fn pose_statistics(
    model: &dyn Model,
    p: &[f64],
    free: &[usize],
    samples: &[Sample],
    pose_of: &[usize],
    poses: usize,
    cov: &dyn Fn(&Sample) -> Matrix3<f64>,
) -> Vec<(f64, usize)> {
    let k = free.len();
    let mut rows: Vec<nalgebra::Matrix3xX<f64>> = Vec::with_capacity(samples.len());
    let mut resid: Vec<Vector3<f64>> = Vec::with_capacity(samples.len());
    for s in samples {
        let (pos, j) = model.position_jacobian(p, &s.obs, free);
        rows.push(j);
        resid.push(s.measured - pos);
    }
    // Q: an orthonormal basis of J's column space, from the eigen-decomposition of the
    // column-scaled normal matrix (angles and lengths differ by orders of magnitude).
    let mut scale = vec![0.0f64; k];
    for j in &rows {
        for (c, sc) in scale.iter_mut().enumerate() {
            *sc += j.column(c).norm_squared();
        }
    }
    let scale: Vec<f64> = scale
        .iter()
        .map(|s| if *s > 0.0 { 1.0 / s.sqrt() } else { 0.0 })
        .collect();
    let mut g = DMatrix::<f64>::zeros(k, k);
    let scaled: Vec<nalgebra::Matrix3xX<f64>> = rows
        .iter()
        .map(|j| {
            let mut js = j.clone();
            for (c, sc) in scale.iter().enumerate() {
                js.column_mut(c).scale_mut(*sc);
            }
            js
        })
        .collect();
    for js in &scaled {
        g += js.transpose() * js;
    }
    let eig = SymmetricEigen::new(g);
    let lmax = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let kept: Vec<usize> = (0..k)
        .filter(|&i| eig.eigenvalues[i] > RANK_TOL * lmax)
        .collect();
    let mut w = DMatrix::<f64>::zeros(k, kept.len());
    for (c, &i) in kept.iter().enumerate() {
        let col = eig.eigenvectors.column(i) / eig.eigenvalues[i].sqrt();
        w.set_column(c, &col);
    }
    let q: Vec<DMatrix<f64>> = scaled
        .iter()
        .map(|js| {
            let js = DMatrix::from_iterator(3, k, js.iter().cloned());
            js * &w
        })
        .collect();
    let sigma: Vec<DMatrix<f64>> = samples
        .iter()
        .map(|s| DMatrix::from_iterator(3, 3, cov(s).iter().cloned()))
        .collect();
    // Sigma_i Q_i once per sample, and B = Q^T Sigma Q.
    let sq: Vec<DMatrix<f64>> = sigma.iter().zip(&q).map(|(si, qi)| si * qi).collect();
    let r = kept.len();
    let mut b = DMatrix::<f64>::zeros(r, r);
    for (qi, sqi) in q.iter().zip(&sq) {
        b += qi.transpose() * sqi;
    }
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); poses];
    for (i, &k) in pose_of.iter().enumerate() {
        if k < poses {
            members[k].push(i);
        }
    }
    members
        .iter()
        .map(|idx| {
            let n = 3 * idx.len();
            if n == 0 {
                return (0.0, 0);
            }
            let mut c = DMatrix::<f64>::zeros(n, n);
            let mut e = nalgebra::DVector::<f64>::zeros(n);
            for (a, &i) in idx.iter().enumerate() {
                e.rows_mut(3 * a, 3).copy_from(&resid[i]);
                let qb = &q[i] * &b;
                for (bb, &j) in idx.iter().enumerate() {
                    let mut block = &qb * q[j].transpose()
                        - &q[i] * sq[j].transpose()
                        - &sq[i] * q[j].transpose();
                    if a == bb {
                        block += &sigma[i];
                    }
                    c.view_mut((3 * a, 3 * bb), (3, 3)).copy_from(&block);
                }
            }
            let c = (&c + c.transpose()) * 0.5;
            let eig = SymmetricEigen::new(c);
            let top = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
            let mut t = 0.0;
            let mut dof = 0;
            for (l, v) in eig.eigenvalues.iter().zip(eig.eigenvectors.column_iter()) {
                if *l > 1e-6 * top && *l > 0.0 {
                    let proj = v.dot(&e);
                    t += proj * proj / l;
                    dof += 1;
                }
            }
            (t, dof)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Observation;
    use crate::params::{ParamSpec, Unit};
    use nalgebra::Matrix3xX;

    /// A straight line in x: position (a + b u, 0, 0) at reading u. Linear, so the statistic
    /// has closed forms.
    struct Line {
        specs: Vec<ParamSpec>,
    }

    impl Model for Line {
        fn name(&self) -> &str {
            "line"
        }
        fn parameters(&self) -> &[ParamSpec] {
            &self.specs
        }
        fn joint_names(&self) -> Vec<String> {
            vec!["u".into()]
        }
        fn position(&self, p: &[f64], obs: &Observation) -> Vector3<f64> {
            Vector3::new(p[0] + p[1] * obs.joints[0], 0.0, 0.0)
        }
        fn position_jacobian(
            &self,
            p: &[f64],
            obs: &Observation,
            columns: &[usize],
        ) -> (Vector3<f64>, Matrix3xX<f64>) {
            let mut j = Matrix3xX::zeros(columns.len());
            for (c, &i) in columns.iter().enumerate() {
                j[(0, c)] = if i == 0 { 1.0 } else { obs.joints[0] };
            }
            (self.position(p, obs), j)
        }
        fn joint_jacobian(&self, p: &[f64], _obs: &Observation) -> Matrix3xX<f64> {
            let mut j = Matrix3xX::zeros(1);
            j[(0, 0)] = p[1];
            j
        }
    }

    fn sample(u: f64, x: f64, pose: &str) -> Sample {
        Sample {
            pose: pose.into(),
            cycle: 1,
            obs: Observation::from_joints(vec![u]),
            measured: Vector3::new(x, 0.0, 0.0),
            std_m: None,
        }
    }

    /// With only x measured (y and z exact, zero variance in the test's covariance), the
    /// statistic of pose i is e_i^2 / (sigma^2 (1 - h_ii)): the studentised residual squared,
    /// with h_ii = 1/n + (u_i - mean)^2 / Sxx for a straight line.
    #[test]
    fn a_line_gives_the_studentised_residual() {
        let us = [0.0, 1.0, 2.0, 3.0, 10.0];
        let xs = [0.1, 0.9, 2.2, 2.9, 10.3];
        let samples: Vec<Sample> = us
            .iter()
            .zip(&xs)
            .enumerate()
            .map(|(i, (u, x))| sample(*u, *x, &format!("P{i}")))
            .collect();
        // Least squares line.
        let n = us.len() as f64;
        let mu = us.iter().sum::<f64>() / n;
        let mx = xs.iter().sum::<f64>() / n;
        let sxx: f64 = us.iter().map(|u| (u - mu).powi(2)).sum();
        let sxy: f64 = us.iter().zip(&xs).map(|(u, x)| (u - mu) * (x - mx)).sum();
        let b = sxy / sxx;
        let a = mx - b * mu;
        let model = Line {
            specs: vec![
                ParamSpec::new("a", Unit::One, 1.0, "offset"),
                ParamSpec::new("b", Unit::One, 1.0, "slope"),
            ],
        };
        let sigma2 = 0.04;
        let cov = |_: &Sample| {
            let mut c = Matrix3::zeros();
            c[(0, 0)] = sigma2;
            c
        };
        let pose_of: Vec<usize> = (0..us.len()).collect();
        let stats = pose_statistics(&model, &[a, b], &[0, 1], &samples, &pose_of, us.len(), &cov);
        for (i, (t, dof)) in stats.iter().enumerate() {
            let h = 1.0 / n + (us[i] - mu).powi(2) / sxx;
            let e = xs[i] - (a + b * us[i]);
            let want = e * e / (sigma2 * (1.0 - h));
            assert_eq!(*dof, 1, "pose {i}");
            approx::assert_relative_eq!(*t, want, max_relative = 1e-9);
        }
    }
}
