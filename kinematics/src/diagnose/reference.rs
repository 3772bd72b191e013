//! Do the reference poses agree with the model kept as well as its uncertainty and the
//! noise allow?
//!
//! The reference poses (EN ISO 9283, thesis 4.4) are not used to choose the model. But their
//! AP says whether the model holds where it was not fitted, and the AP alone cannot be read
//! without knowing what a right model would give: a few hundredths of a millimetre can be
//! the noise and the parameters' uncertainty, or an effect the identification poses could
//! not show (their fit took it up in the geometry, and the reference poses lie elsewhere).
//!
//! For a model that is right, each reference pose's deviation d_g = mean measured - mean of
//! the per-cycle model points (the AP's vector, KINEMATICS.md) is the sum of two independent
//! parts:
//! - the noise of the mean over its n_g cycles, with covariance (s_c^2 I + E_g) / n_g (CMM
//!   noise s_c per axis, the diagnosis' noise floor, and E_g the encoders' share carried
//!   through the joint Jacobian, averaged over the cycles);
//! - the error of the identified parameters carried to the pose, J_g Sigma J_h^T between
//!   poses g and h, J_g the mean over the cycles of the position Jacobian in the free
//!   parameters and Sigma the least-squares sandwich of the identification poses' noise,
//!   (X^T X)^-1 X^T W X (X^T X)^-1 (Draper and Smith 2.6; thesis eq. 4.54-4.56 for X).
//!
//! So d^T C^-1 d over the stacked deviations, C the covariance of both parts, is chi-square
//! with 3 G degrees of freedom (G reference poses). A small p value says the reference poses
//! see an error the model does not have, and `expected_ap_mm` says what AP the right model
//! would give, on average.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::accuracy::{group_by_pose, Sample};
use crate::identify::{stacked_jacobian, NormalInverse};
use crate::model::Model;
use crate::params::ParameterSet;
use crate::stats::chi2_sf;

use super::noise::encoder_covariance;

/// More reference poses than this are not tested (the covariance is 3 G x 3 G).
const MAX_REFERENCE_POSES: usize = 500;

/// Below this p value the reference poses make the structure `unexplained`. As the cycles'
/// creep test ([`super::noise::CREEP_P`]): one test per diagnosis, and a false alarm would
/// call a right model wrong. On the 767 right cases of the effect matrix the smallest p was
/// 2.7e-4 (17 below 1e-2, 44 below 5e-2: the test is calibrated to within its scatter), on
/// the 26 with an AP over 1.3 times the declared fit's 2 fell below 1e-5 and 8 below 1e-3
/// (docs/diagnosis-matrix.md, fourteenth session).
pub(super) const REFERENCE_P: f64 = 1e-5;

/// The reference poses' deviations against what the model's uncertainty and the noise allow.
#[derive(Debug, Clone, Copy)]
pub(super) struct ReferenceTest {
    pub p_value: f64,
    /// Reference poses compared.
    pub poses: usize,
    /// Their AP mean (mm): the mean norm of the deviations tested.
    pub ap_mm: f64,
    /// Mean over the poses of the expected norm of the deviation for a right model (mm):
    /// sqrt(trace) of each pose's 3 x 3 block of C, averaged.
    pub expected_ap_mm: f64,
}

/// The test, or `None` without reference poses, without a noise floor (`sc`), or when the
/// covariance cannot be formed (no free parameter, a singular C). Each measured position
/// has the noise the diagnosis' other tests give it (`left_against_noise`): `sc` per axis
/// plus the encoders' share.
pub(super) fn reference_test(
    model: &dyn Model,
    params: &ParameterSet,
    identification: &[Sample],
    reference: &[Sample],
    sc: f64,
    enc: &[f64],
) -> Option<ReferenceTest> {
    let groups = group_by_pose(reference);
    let g = groups.len();
    if g == 0 || g > MAX_REFERENCE_POSES || identification.is_empty() || sc <= 0.0 {
        return None;
    }
    let p = params.si();
    let free: Vec<usize> = (0..params.len()).filter(|&i| params.free[i]).collect();
    let k = free.len();
    if k == 0 {
        return None;
    }
    // Sigma: the identification's sandwich (`identify::NormalInverse`, as its uncertainty).
    let ni = NormalInverse::new(stacked_jacobian(model, &p, identification, &free));
    let (b, _) = ni.encoder_term(model, &p, identification, enc);
    let sigma = ni.covariance(sc * sc, &b);
    let noise =
        |s: &Sample| Matrix3::identity() * (sc * sc) + encoder_covariance(model, &p, &s.obs, enc);

    // The deviations, their Jacobians and their noise, pose by pose.
    let mut d = DVector::<f64>::zeros(3 * g);
    let mut j = DMatrix::<f64>::zeros(3 * g, k);
    let mut c = DMatrix::<f64>::zeros(3 * g, 3 * g);
    for (gi, (_, cycles)) in groups.iter().enumerate() {
        let n = cycles.len() as f64;
        let mut mean_meas = Vector3::zeros();
        let mut mean_model = Vector3::zeros();
        let mut noise_sum = Matrix3::zeros();
        for s in cycles {
            let (pos, jac) = model.position_jacobian(&p, &s.obs, &free);
            mean_meas += s.measured;
            mean_model += pos;
            for (col, v) in jac.column_iter().enumerate() {
                for row in 0..3 {
                    j[(3 * gi + row, col)] += v[row] / n;
                }
            }
            noise_sum += noise(s);
        }
        let dev = (mean_meas - mean_model) / n;
        if !dev.iter().all(|v| v.is_finite()) {
            return None;
        }
        d.rows_mut(3 * gi, 3).copy_from(&dev);
        // The mean of n independent cycles: the mean covariance over n.
        c.view_mut((3 * gi, 3 * gi), (3, 3))
            .copy_from(&(noise_sum / (n * n)));
    }
    c += &j * sigma * j.transpose();
    let expected_ap_mm = (0..g)
        .map(|gi| {
            (c[(3 * gi, 3 * gi)] + c[(3 * gi + 1, 3 * gi + 1)] + c[(3 * gi + 2, 3 * gi + 2)])
                .max(0.0)
                .sqrt()
        })
        .sum::<f64>()
        / g as f64
        * 1e3;
    let ap_mm = (0..g).map(|gi| d.rows(3 * gi, 3).norm()).sum::<f64>() / g as f64 * 1e3;
    let chol = c.cholesky()?;
    let statistic = d.dot(&chol.solve(&d));
    Some(ReferenceTest {
        p_value: chi2_sf(statistic, (3 * g) as f64),
        poses: g,
        ap_mm,
        expected_ap_mm,
    })
}
