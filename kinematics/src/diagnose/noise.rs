//! The CMM noise from repeated cycles (pure error), estimated by maximum likelihood with the
//! encoder noise known.
//!
//! The cycles of a group (one pose in one condition, [`crate::identify::replicate_groups`])
//! scatter about their mean with covariance Sigma_g = s_c^2 I + E_g, E_g the encoder noise
//! carried through the joint Jacobian (the same for every cycle of a pose). The scatter
//! matrix S_g of n cycles then has E[S_g] = (n - 1) Sigma_g, and the log-likelihood of s_c^2
//! = v is, up to constants (T. W. Anderson, "An Introduction to Multivariate Statistical
//! Analysis", 3rd ed., section 3.2),
//!
//! L(v) = -1/2 sum_g [ (n_g - 1) ln det(v I + E_g) + tr((v I + E_g)^-1 S_g) ].
//!
//! Why not the moment estimate (the scatter's trace less the encoder's share): where the
//! encoder noise is larger than the CMM's, as on the PARAGRIP arm (phi0's 0.003 deg is
//! 0.04 mm at the TCP against a 0.02 mm CMM), the difference of two large numbers scatters
//! widely: 13 % in s_c on 190 degrees of freedom in the matrix' shuffled design
//! (docs/diagnosis-matrix.md). The likelihood weights the directions the encoders disturb
//! least; its Fisher information gives the effective degrees of freedom that the lack-of-fit
//! F test then uses, fewer than the count 3 (n - 1) when the encoders dominate.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::NoiseFloorSource;
use crate::accuracy::Sample;
pub(super) use crate::identify::encoder_covariance;
use crate::model::Model;

/// Significance above which the between-condition scatter of a pose's cycles counts as
/// noise and is pooled with the pure error ([`NoiseFloor::re_estimate`]).
const POOL_P: f64 = 0.25;

/// Fewest degrees of freedom counted for a pure-error estimate.
const MIN_DOF: usize = 6;

/// The CMM noise a diagnosis judges against, where it came from, and the degrees of
/// freedom of an estimated one (None: stated, taken as known).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct NoiseFloor {
    /// Per axis, m.
    pub sigma_m: Option<f64>,
    /// `noise_source` of the report.
    pub text: String,
    pub source: NoiseFloorSource,
    /// Effective degrees of freedom of an estimate from the cycles.
    pub dof: Option<usize>,
}

impl NoiseFloor {
    /// Before any effect: the stated noise, else the pure error of cycles in one condition
    /// (the geometric model cannot say what changes between conditions, so they are not
    /// pooled), else the rows' stated uncertainty, else unknown.
    pub(super) fn initial(
        model: &dyn Model,
        p: &[f64],
        identification: &[Sample],
        reference: &[Sample],
        enc: &[f64],
        stated_mm: Option<f64>,
    ) -> NoiseFloor {
        if let Some(s) = stated_mm {
            return NoiseFloor {
                sigma_m: Some(s * 1e-3),
                text: "given".into(),
                source: NoiseFloorSource::Option,
                dof: None,
            };
        }
        let mut all: Vec<Sample> = identification.to_vec();
        all.extend_from_slice(reference);
        if let Some((pe, _)) =
            pure_error(model, p, &all, enc, None).filter(|(pe, _)| pe.counted >= MIN_DOF)
        {
            return NoiseFloor {
                sigma_m: Some(pe.var_m2.sqrt()),
                text: format!(
                    "repeated cycles in one condition ({:.0} effective degrees of freedom of \
                     {} counted)",
                    pe.dof, pe.counted
                ),
                source: NoiseFloorSource::Cycles,
                dof: Some(pe.dof.round() as usize),
            };
        }
        // The file's per-row uncertainty: the RMS over rows and axes of the stated std.
        if !identification.is_empty() && identification.iter().all(|s| s.std_m.is_some()) {
            let ms: f64 = identification
                .iter()
                .filter_map(|s| s.std_m)
                .map(|v| v.norm_squared() / 3.0)
                .sum::<f64>()
                / identification.len() as f64;
            return NoiseFloor {
                sigma_m: Some(ms.sqrt()),
                text: format!(
                    "the rows' stated uncertainty (sx_mm..sz_mm of {} rows)",
                    identification.len()
                ),
                source: NoiseFloorSource::FileStd,
                dof: None,
            };
        }
        NoiseFloor {
            sigma_m: None,
            text: "unknown: no pose was measured in several cycles".into(),
            source: NoiseFloorSource::Unknown,
            dof: None,
        }
    }

    /// Pure error again, from the residuals of the model with the effects added (`model`
    /// at `p`, fitted to `all` samples): what drift or heat moved between the cycles of a
    /// group is no longer counted as noise, and the cycles of a pose in other conditions
    /// join when the model explains what changes between them (a design whose cycles change
    /// direction and payload has few cycles in one condition).
    pub(super) fn re_estimate(
        &mut self,
        model: &dyn Model,
        p: &[f64],
        all: &[Sample],
        enc: &[f64],
    ) {
        let Some((pe, pooled)) =
            pure_error(model, p, all, enc, Some(POOL_P)).filter(|(pe, _)| pe.counted >= MIN_DOF)
        else {
            return;
        };
        let how = if pooled {
            "repeated cycles of a pose in any condition"
        } else {
            "repeated cycles in one condition"
        };
        self.sigma_m = Some(pe.var_m2.sqrt());
        self.dof = Some(pe.dof.round() as usize);
        self.text = format!(
            "{how}, residuals of the model with the effects added ({:.0} effective degrees of \
             freedom of {} counted)",
            pe.dof, pe.counted
        );
        self.source = NoiseFloorSource::Residual;
    }
}

/// A pure-error estimate: the CMM variance per axis (m^2) and its effective degrees of
/// freedom, 2 v^2 I(v) with I the Fisher information (a chi-square of that many degrees of
/// freedom has the same relative variance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct PureError {
    pub var_m2: f64,
    pub dof: f64,
    /// Degrees of freedom counted, 3 (n - 1) per group.
    pub counted: usize,
}

/// One group's sufficient statistics in the encoder noise's eigenbasis: per direction,
/// (degrees of freedom, encoder variance, scatter along it).
struct Group {
    dirs: [(f64, f64, f64); 3],
}

fn group_of(scatter: &Matrix3<f64>, dof: f64, enc: &Matrix3<f64>) -> Group {
    let eig = SymmetricEigen::new(*enc);
    let dirs = std::array::from_fn(|k| {
        let u: Vector3<f64> = eig.eigenvectors.column(k).into();
        (
            dof,
            eig.eigenvalues[k].max(0.0),
            (u.transpose() * scatter * u)[(0, 0)],
        )
    });
    Group { dirs }
}

fn score(groups: &[Group], v: f64) -> f64 {
    groups
        .iter()
        .flat_map(|g| g.dirs.iter())
        .map(|(n, e, c)| c / (v + e).powi(2) - n / (v + e))
        .sum()
}

fn log_likelihood(groups: &[Group], v: f64) -> f64 {
    -0.5 * groups
        .iter()
        .flat_map(|g| g.dirs.iter())
        .filter(|(n, _, _)| *n > 0.0)
        .map(|(n, e, c)| n * (v + e).ln() + c / (v + e))
        .sum::<f64>()
}

/// The maximum-likelihood v >= 0 and its effective degrees of freedom.
fn maximise(groups: &[Group]) -> Option<PureError> {
    let counted: f64 = groups.iter().map(|g| 3.0 * g.dirs[0].0).sum();
    if counted < 1.0 {
        return None;
    }
    // The score falls from a positive value at v = 0 (when any noise is seen beyond the
    // encoders') to negative for v above the largest scatter per degree of freedom; it is
    // bracketed and halved.
    let mut hi: f64 = groups
        .iter()
        .flat_map(|g| g.dirs.iter())
        .filter(|(n, _, _)| *n > 0.0)
        .map(|(n, _, c)| c / n)
        .fold(0.0, f64::max)
        * 2.0
        + 1e-300;
    let v = if score(groups, 0.0) <= 0.0 {
        0.0
    } else {
        while score(groups, hi) > 0.0 {
            hi *= 2.0;
        }
        let mut lo = 0.0;
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if score(groups, mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let info: f64 = 0.5
        * groups
            .iter()
            .flat_map(|g| g.dirs.iter())
            .map(|(n, e, _)| n / (v + e).powi(2))
            .sum::<f64>();
    Some(PureError {
        var_m2: v,
        dof: (2.0 * v * v * info).max(1.0),
        counted: counted as usize,
    })
}

/// Scatter statistics of the cycles of each pose: per condition group (within) and between
/// the condition groups' means (between), each with the pose's encoder covariance.
struct PoseScatter {
    within: Vec<Group>,
    between: Vec<Group>,
}

fn scatter(model: &dyn Model, p: &[f64], samples: &[Sample], enc: &[f64]) -> PoseScatter {
    let enc_cov = |s: &Sample| encoder_covariance(model, p, &s.obs, enc);
    // Condition groups, then gathered by pose.
    let groups = crate::identify::replicate_groups(samples);
    let mut by_pose: Vec<(&str, Vec<Vec<&Sample>>)> = Vec::new();
    for g in groups {
        let pose = g[0].pose.as_str();
        match by_pose.iter_mut().find(|(p, _)| *p == pose) {
            Some((_, v)) => v.push(g),
            None => by_pose.push((pose, vec![g])),
        }
    }
    let mut out = PoseScatter {
        within: Vec::new(),
        between: Vec::new(),
    };
    for (_, conditions) in by_pose {
        let n_all: usize = conditions.iter().map(Vec::len).sum();
        if n_all < 2 {
            continue;
        }
        let residuals: Vec<Vec<Vector3<f64>>> = conditions
            .iter()
            .map(|g| {
                g.iter()
                    .map(|s| s.measured - model.position(p, &s.obs))
                    .collect()
            })
            .collect();
        // A pose the model cannot place (a four-bar that does not close) adds nothing.
        if !residuals
            .iter()
            .flatten()
            .all(|r| r.iter().all(|v| v.is_finite()))
        {
            continue;
        }
        let mut means = Vec::new();
        let mut enc_sum = Matrix3::zeros();
        for (g, res) in conditions.iter().zip(&residuals) {
            let mean = res.iter().sum::<Vector3<f64>>() / res.len() as f64;
            let mut sc = Matrix3::zeros();
            for r in res {
                sc += (r - mean) * (r - mean).transpose();
            }
            let e = g.iter().map(|s| enc_cov(s)).sum::<Matrix3<f64>>() / g.len() as f64;
            enc_sum += e * g.len() as f64;
            if g.len() >= 2 {
                out.within.push(group_of(&sc, (g.len() - 1) as f64, &e));
            }
            means.push((mean, g.len()));
        }
        if means.len() >= 2 {
            let e = enc_sum / n_all as f64;
            let grand = means
                .iter()
                .map(|(m, n)| m * *n as f64)
                .sum::<Vector3<f64>>()
                / n_all as f64;
            let mut sb = Matrix3::zeros();
            for (m, n) in &means {
                sb += (m - grand) * (m - grand).transpose() * *n as f64;
            }
            out.between
                .push(group_of(&sb, (means.len() - 1) as f64, &e));
        }
    }
    out
}

/// Pure error of cycles in one condition; and, when the model explains what changes between
/// the conditions of a pose (the between-condition scatter is no larger than the noise: the
/// likelihood-ratio test of one variance against two does not reject at `pool_p`, after
/// T. A. Bancroft, "On biases in estimation due to the use of preliminary tests of
/// significance", Ann. Math. Statist. 15, 1944), the cycles of every condition pooled. The
/// flag says which it is.
pub(super) fn pure_error(
    model: &dyn Model,
    p: &[f64],
    samples: &[Sample],
    enc: &[f64],
    pool_p: Option<f64>,
) -> Option<(PureError, bool)> {
    let s = scatter(model, p, samples, enc);
    let within = maximise(&s.within)?;
    let Some(pool_p) = pool_p else {
        return Some((within, false));
    };
    let Some(between) = maximise(&s.between) else {
        return Some((within, false));
    };
    let mut all = s.within;
    all.extend(s.between.iter().map(|g| Group { dirs: g.dirs }));
    let Some(pooled) = maximise(&all) else {
        return Some((within, false));
    };
    let separate = log_likelihood(&all[..all.len() - s.between.len()], within.var_m2)
        + log_likelihood(&s.between, between.var_m2);
    let lr = 2.0 * (separate - log_likelihood(&all, pooled.var_m2)).max(0.0);
    let p_value = crate::stats::chi2_sf(lr, 1.0);
    // Only a between-condition scatter larger than the noise speaks against pooling.
    if between.var_m2 <= within.var_m2 || p_value > pool_p {
        Some((pooled, true))
    } else {
        Some((within, false))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Groups with a known noise and strong anisotropic encoder noise: the estimate is
    /// unbiased within its own standard error, and scatters less than the moment estimate
    /// over many draws (the reason for the module).
    #[test]
    fn the_likelihood_estimate_recovers_the_noise_and_scatters_less_than_the_moments() {
        let sc: f64 = 0.02e-3;
        let enc = Matrix3::from_diagonal(&Vector3::new(
            (0.05e-3f64).powi(2),
            (0.02e-3f64).powi(2),
            (0.004e-3f64).powi(2),
        ));
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut ml = Vec::new();
        let mut mom = Vec::new();
        for _ in 0..200 {
            let mut groups = Vec::new();
            let mut ss = 0.0;
            let mut dof = 0.0;
            for _ in 0..60 {
                let n = 3;
                let draws: Vec<Vector3<f64>> = (0..n)
                    .map(|_| {
                        Vector3::from_fn(|i, _| {
                            unit.sample(&mut rng) * (sc * sc + enc[(i, i)]).sqrt()
                        })
                    })
                    .collect();
                let mean = draws.iter().sum::<Vector3<f64>>() / n as f64;
                let mut s = Matrix3::zeros();
                for d in &draws {
                    s += (d - mean) * (d - mean).transpose();
                }
                ss += s.trace() - (n - 1) as f64 * enc.trace();
                dof += 3.0 * (n - 1) as f64;
                groups.push(group_of(&s, (n - 1) as f64, &enc));
            }
            ml.push(maximise(&groups).unwrap().var_m2.sqrt());
            mom.push((ss / dof).max(0.0).sqrt());
        }
        let stats = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
            (m, sd)
        };
        let (m_ml, sd_ml) = stats(&ml);
        let (_, sd_mom) = stats(&mom);
        // Mean within 3 standard errors of the truth (sd / sqrt(200)), with room for the
        // small bias of a square root.
        assert!(
            (m_ml - sc).abs() < 3.0 * sd_ml / 200f64.sqrt() + 0.01 * sc,
            "mean {m_ml:e} against {sc:e}"
        );
        assert!(
            sd_ml < 0.8 * sd_mom,
            "likelihood sd {sd_ml:e}, moments {sd_mom:e}"
        );
    }
}
