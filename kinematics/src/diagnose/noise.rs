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
pub(super) const MIN_DOF: usize = 6;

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
                    "repeated cycles in one condition{} ({:.0} effective degrees of freedom \
                     of {} counted)",
                    pe.trend_note(),
                    pe.dof,
                    pe.counted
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
            text: format!("unknown: {}", no_cycles(&all)),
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
            "{how}, residuals of the model with the effects added{} ({:.0} effective degrees \
             of freedom of {} counted)",
            pe.trend_note(),
            pe.dof,
            pe.counted
        );
        self.source = NoiseFloorSource::Residual;
    }
}

/// Why the cycles give no pure error: none repeat, or a pose's cycles all differ in a
/// covariate (approach direction, payload, setup) so that none agree in every one.
pub(super) fn no_cycles(samples: &[Sample]) -> &'static str {
    let repeated = crate::accuracy::group_by_pose(samples)
        .iter()
        .any(|(_, g)| g.len() > 1);
    if repeated {
        "no pose was measured twice in one condition (its cycles differ in approach \
         direction, payload or setup)"
    } else {
        "no repeated cycles"
    }
}

/// Lack-of-fit significance at or above which the residual of the model kept is pooled
/// with the pure error (Draper and Smith, Applied Regression Analysis, 3rd ed., section
/// 2.1: when the lack of fit is not significant, both mean squares estimate the noise).
pub(super) const POOL_LACK_OF_FIT_P: f64 = 0.05;

impl NoiseFloor {
    /// The pure error pooled with the lack of fit of the model kept, when the lack-of-fit
    /// test (`p_lof`, against this floor) does not reject at [`POOL_LACK_OF_FIT_P`]: the
    /// residual of the identification poses then estimates the same noise, and a design
    /// whose repeated cycles are few (or dominated by the encoders' share: 17 effective
    /// degrees of freedom of 174 counted in the matrix' shuffled design) gains the
    /// identification poses' degrees of freedom. The two estimates are combined by their
    /// effective degrees of freedom (inverse-variance weights at a common variance). The
    /// tests of the remaining structure were made against the pure error alone; only the
    /// reported floor changes.
    pub(super) fn pool_lack_of_fit(&mut self, lof: &PureError, p_lof: f64) {
        let (Some(sigma), Some(dof)) = (self.sigma_m, self.dof) else {
            return;
        };
        if p_lof < POOL_LACK_OF_FIT_P
            || !matches!(
                self.source,
                NoiseFloorSource::Cycles | NoiseFloorSource::Residual
            )
        {
            return;
        }
        let (d_pe, d_lof) = (dof as f64, lof.dof);
        let var = (d_pe * sigma * sigma + d_lof * lof.var_m2) / (d_pe + d_lof);
        self.sigma_m = Some(var.sqrt());
        self.dof = Some((d_pe + d_lof).round() as usize);
        self.text = format!(
            "{}; pooled with the lack of fit of the model kept (p = {:.2} >= {}): {:.4} mm \
             from the cycles, {:.4} mm from the lack of fit ({:.0} effective degrees of \
             freedom of {} counted), {:.4} mm together",
            self.text,
            p_lof,
            POOL_LACK_OF_FIT_P,
            sigma * 1e3,
            lof.var_m2.sqrt() * 1e3,
            lof.dof,
            lof.counted,
            var.sqrt() * 1e3,
        );
        self.source = NoiseFloorSource::Residual;
    }
}

/// The noise seen in the lack of fit of the model at `p`: the mean residual of each pose
/// (`pose_of` among `poses`), n times its outer product, against the CMM noise plus the
/// pose's mean encoder covariance. With `k` parameters fitted, the 3 poses - k degrees of
/// freedom of the lack of fit are shared evenly among the poses (the average leverage; exact
/// in expectation for a linear model with one noise level). The within-pose scatter is the
/// pure error's and is not counted again: for a linear model the poses' means are
/// orthogonal to it. None when the fit leaves no degrees of freedom.
pub(super) fn lack_of_fit(
    model: &dyn Model,
    p: &[f64],
    samples: &[Sample],
    pose_of: &[usize],
    poses: usize,
    k: usize,
    enc: &[f64],
) -> Option<PureError> {
    let d = (3 * poses).checked_sub(k).filter(|d| *d > 0)?;
    let share = d as f64 / (3 * poses) as f64;
    let mut sum = vec![Vector3::zeros(); poses];
    let mut enc_sum = vec![Matrix3::zeros(); poses];
    let mut n = vec![0usize; poses];
    for (s, &pose) in samples.iter().zip(pose_of) {
        let r = s.measured - model.position(p, &s.obs);
        if !r.iter().all(|v| v.is_finite()) {
            return None;
        }
        sum[pose] += r;
        enc_sum[pose] += encoder_covariance(model, p, &s.obs, enc);
        n[pose] += 1;
    }
    let groups: Vec<Group> = (0..poses)
        .filter(|&pose| n[pose] > 0)
        .map(|pose| {
            let c = n[pose] as f64;
            let mean = sum[pose] / c;
            group_of(&(mean * mean.transpose() * c), share, &(enc_sum[pose] / c))
        })
        .collect();
    maximise(&groups)
}

/// A pure-error estimate: the CMM variance per axis (m^2) and its effective degrees of
/// freedom, 2 v^2 I(v) with I the Fisher information (a chi-square of that many degrees of
/// freedom has the same relative variance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct PureError {
    pub var_m2: f64,
    pub dof: f64,
    /// Degrees of freedom counted, 3 (n - 1) per group (3 (n - 2) when detrended).
    pub counted: usize,
    /// Whether a straight line in time was taken out of the cycles of some group.
    pub detrended: bool,
}

impl PureError {
    /// What the report adds to its noise text when the cycles were detrended.
    fn trend_note(&self) -> &'static str {
        if self.detrended {
            ", a straight line in time taken out of each pose's cycles"
        } else {
            ""
        }
    }
}

/// One group's sufficient statistics in the encoder noise's eigenbasis: per direction,
/// (degrees of freedom, encoder variance, scatter along it).
pub(super) struct Group {
    pub dirs: [(f64, f64, f64); 3],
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

pub(super) fn log_likelihood(groups: &[Group], v: f64) -> f64 {
    -0.5 * groups
        .iter()
        .flat_map(|g| g.dirs.iter())
        .filter(|(n, _, _)| *n > 0.0)
        .map(|(n, e, c)| n * (v + e).ln() + c / (v + e))
        .sum::<f64>()
}

/// The maximum-likelihood v >= 0 and its effective degrees of freedom.
pub(super) fn maximise(groups: &[Group]) -> Option<PureError> {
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
        counted: counted.round() as usize,
        detrended: false,
    })
}

/// Scatter statistics of the cycles of each pose: per condition group (within) and between
/// the condition groups' means (between), each with the pose's encoder covariance.
pub(super) struct PoseScatter {
    pub within: Vec<Group>,
    between: Vec<Group>,
    /// Whether a straight line in time was taken out of some group ([`time_trend`]).
    detrended: bool,
}

/// Fewest cycles of a group whose straight line in time is taken out: two degrees of
/// freedom per axis are left for the scatter.
const MIN_TREND_CYCLES: usize = 4;

/// A straight line in time through one group's residuals: its slope (m/s), the spread of
/// the cycles' times S_tt (s^2) and the scatter of the residuals about the line (m^2).
struct TimeLine {
    slope: Vector3<f64>,
    stt: f64,
    about_line: Matrix3<f64>,
}

/// The straight line in time of the residuals `res` (mean `mean`) of one condition group's
/// cycles, when the group has [`MIN_TREND_CYCLES`] cycles measured at two or more times:
/// pure error comes from cycles that agree in every covariate, and the time of a cycle is
/// one. Cycles of a pose spread over hours take up whatever creeps (a tracker's drift, the
/// arm warming): in the effect matrix at other sizes (docs/diagnosis-matrix.md, tenth
/// session) a drift of 0.114 mm/h over the 100 minutes of the ISO cycles doubled the
/// estimate of a 0.02 mm CMM noise (0.040 mm) and hid what the model missed. The straight
/// line costs one degree of freedom per axis and leaves the estimate unbiased when nothing
/// creeps.
fn time_trend(group: &[&Sample], res: &[Vector3<f64>], mean: &Vector3<f64>) -> Option<TimeLine> {
    if group.len() < MIN_TREND_CYCLES {
        return None;
    }
    let times: Vec<f64> = group.iter().map(|s| s.obs.t_s).collect::<Option<_>>()?;
    let t_mean = times.iter().sum::<f64>() / times.len() as f64;
    let stt: f64 = times.iter().map(|t| (t - t_mean).powi(2)).sum();
    // Times that do not differ (a file whose clock stood still) give no line.
    if stt.is_nan() || stt <= 0.0 {
        return None;
    }
    let sty: Vector3<f64> = times
        .iter()
        .zip(res)
        .map(|(t, r)| (r - mean) * (t - t_mean))
        .sum();
    let slope = sty / stt;
    let mut about_line = Matrix3::zeros();
    for (t, r) in times.iter().zip(res) {
        let e = r - mean - slope * (t - t_mean);
        about_line += e * e.transpose();
    }
    Some(TimeLine {
        slope,
        stt,
        about_line,
    })
}

pub(super) fn scatter(
    model: &dyn Model,
    p: &[f64],
    samples: &[Sample],
    enc: &[f64],
) -> PoseScatter {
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
        detrended: false,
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
            let (sc, dof) = match time_trend(g, res, &mean) {
                Some(line) => {
                    out.detrended = true;
                    (line.about_line, g.len() - 2)
                }
                None => {
                    let mut sc = Matrix3::zeros();
                    for r in res {
                        sc += (r - mean) * (r - mean).transpose();
                    }
                    (sc, g.len().saturating_sub(1))
                }
            };
            let e = g.iter().map(|s| enc_cov(s)).sum::<Matrix3<f64>>() / g.len() as f64;
            enc_sum += e * g.len() as f64;
            if dof >= 1 {
                out.within.push(group_of(&sc, dof as f64, &e));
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

/// Whether the cycles of the poses measured repeatedly still creep with time under the model
/// at `p`. Each group's straight line in time ([`time_trend`]) is tested against the
/// scatter about that line in the same group: Hotelling's T^2 = S_tt b^T S^-1 b of the slope
/// b, with S the covariance of the residuals about the line (n - 2 degrees of freedom), and
/// (n - 4) / (3 (n - 2)) T^2 an F(3, n - 4) with no creep (T. W. Anderson, "An Introduction
/// to Multivariate Statistical Analysis", 3rd ed., section 5.2). Judged against each
/// group's own scatter, the test needs no model of the noise: against the noise floor's
/// isotropic CMM noise and the encoders' share, the arm's unmodelled repeatability made it
/// reject cycles that did not creep (p = 1e-4 in the matrix). The groups' p values are
/// combined by Fisher's method, -2 sum ln p ~ chi-square(2 G) (R. A. Fisher, "Statistical
/// Methods for Research Workers", section 21.1). The selection fits the identification
/// poses, so a creep that shows over the hours of the reference cycles and hardly within
/// the identification poses (a base frame takes up a slow drift's mean there) is seen only
/// here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct CycleTrend {
    pub p_value: f64,
    /// Groups of cycles tested.
    pub groups: usize,
    /// RMS over the groups of the creep's rate, mm per hour.
    pub rate_mm_per_h: f64,
    /// The groups' slopes pooled (weighted by S_tt), mm per hour, base frame: what a drift
    /// of the instrument alone would have moved, the same at every pose.
    pub pooled_mm_per_h: Vector3<f64>,
}

/// Fewest cycles of a group whose creep is tested: the F test's second degrees of freedom,
/// n - 4, then at least 4.
const MIN_CREEP_CYCLES: usize = 8;

/// Significance below which the cycles' creep makes the structure unexplained. Stricter
/// than the residual test's 1e-3, so that this second test adds little to the false
/// alarms: on 300 noise-only campaigns of the ISO design the smallest p was 1.1e-3 (34
/// below 0.1, 3 below 0.01: the test is calibrated), and at 1e-3 it flagged two right
/// cases of the 795 of the matrix by chance (p 8.4e-4 and 1.5e-4). A creep that moves
/// the reference AP is far below it: 0.114 mm/h over the 100 minutes of the ISO cycles
/// gives p = 6e-40 (docs/diagnosis-matrix.md, tenth session).
pub(super) const CREEP_P: f64 = 1e-5;

pub(super) fn cycle_trend(model: &dyn Model, p: &[f64], samples: &[Sample]) -> Option<CycleTrend> {
    let mut fisher = 0.0;
    let mut groups = 0usize;
    let mut rate_sq = 0.0;
    let (mut pooled, mut stt_sum) = (Vector3::zeros(), 0.0);
    for g in crate::identify::replicate_groups(samples) {
        if g.len() < MIN_CREEP_CYCLES {
            continue;
        }
        let res: Vec<Vector3<f64>> = g
            .iter()
            .map(|s| s.measured - model.position(p, &s.obs))
            .collect();
        if !res.iter().all(|r| r.iter().all(|x| x.is_finite())) {
            continue;
        }
        let mean = res.iter().sum::<Vector3<f64>>() / res.len() as f64;
        let Some(TimeLine {
            slope,
            stt,
            about_line,
        }) = time_trend(&g, &res, &mean)
        else {
            continue;
        };
        let n = g.len() as f64;
        let Some(inv) = (about_line / (n - 2.0)).try_inverse() else {
            continue;
        };
        let t2 = stt * (slope.transpose() * inv * slope)[(0, 0)];
        let f = (n - 4.0) / (3.0 * (n - 2.0)) * t2;
        let p_g = crate::stats::f_sf(f, 3.0, n - 4.0).max(f64::MIN_POSITIVE);
        fisher += -2.0 * p_g.ln();
        groups += 1;
        rate_sq += (slope.norm() * 1e3 * 3600.0).powi(2);
        pooled += slope * stt;
        stt_sum += stt;
    }
    (groups > 0).then(|| CycleTrend {
        p_value: crate::stats::chi2_sf(fisher, 2.0 * groups as f64),
        groups,
        rate_mm_per_h: (rate_sq / groups as f64).sqrt(),
        pooled_mm_per_h: pooled / stt_sum * 1e3 * 3600.0,
    })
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
    let mark = |mut pe: PureError| {
        pe.detrended = s.detrended;
        pe
    };
    let within = mark(maximise(&s.within)?);
    let Some(pool_p) = pool_p else {
        return Some((within, false));
    };
    let Some(between) = maximise(&s.between) else {
        return Some((within, false));
    };
    let mut all = s.within;
    all.extend(s.between.iter().map(|g| Group { dirs: g.dirs }));
    let Some(pooled) = maximise(&all).map(mark) else {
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

    /// The direction the instrument creeps in, in [`creeping_cycles`].
    fn creep_direction() -> Vector3<f64> {
        Vector3::new(0.8, -0.4, 0.45).normalize()
    }

    /// Five poses measured in 30 cycles each, 40 s apart over 100 minutes (the ISO design of
    /// the matrix), 0.02 mm CMM noise per axis, exact encoders, and the instrument creeping
    /// at `rate` (m/s) along `dir`. `timed: false` leaves `t_s` out.
    fn creeping_cycles(
        rate: f64,
        timed: bool,
        seed: u64,
    ) -> (Box<dyn Model>, Vec<f64>, Vec<Sample>) {
        let model = crate::model_by_name("hybrid").unwrap();
        let p = crate::params::ParameterSet::nominal(model.parameters()).si();
        let poses = [
            [0.0, 90.0, 10.0],
            [20.0, 80.0, 0.0],
            [-20.0, 100.0, 20.0],
            [40.0, 95.0, 5.0],
            [-40.0, 85.0, 15.0],
        ];
        let dir = creep_direction();
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let cmm = Normal::new(0.0, 0.02e-3).unwrap();
        let mut samples = Vec::new();
        for c in 0..30u32 {
            for (k, q) in poses.iter().enumerate() {
                let t = 40.0 * (samples.len() as f64);
                let mut obs = crate::model::Observation::from_joints(
                    q.iter().map(|d: &f64| d.to_radians()).collect(),
                );
                obs.t_s = timed.then_some(t);
                let noise = Vector3::from_fn(|_, _| cmm.sample(&mut rng));
                let measured = model.position(&p, &obs) + noise + dir * rate * t;
                samples.push(Sample {
                    pose: format!("R{}", k + 1),
                    cycle: c + 1,
                    obs,
                    measured,
                    std_m: None,
                });
            }
        }
        (model, p, samples)
    }

    /// Pure error takes a straight line in time out of each pose's cycles: a creep of
    /// 0.085 mm/h (slower than the 0.114 mm/h that doubled the estimate in the varied
    /// matrix) leaves the 0.02 mm noise recovered within 15 % (a chi-square of about 140
    /// degrees of freedom scatters by 6 % in its square root; 15 % is over two of those),
    /// and the creep test rejects below [`CREEP_P`]. Without the times, the same cycles
    /// give more than 1.3 times the noise (what the estimate was before: 0.030 mm; the ramp's 0.14 mm over the cycles
    /// adds its 1/sqrt(12) per direction), and without a creep the test does not reject at
    /// the diagnosis' 1e-3.
    #[test]
    fn a_creep_between_the_cycles_is_taken_out_of_the_pure_error_and_tested() {
        let rate = 0.085e-3 / 3600.0;
        let enc = [0.0; 3];
        let (m, p, timed) = creeping_cycles(rate, true, 11);
        let (pe, _) = pure_error(m.as_ref(), &p, &timed, &enc, None).unwrap();
        assert!(pe.detrended);
        assert!(
            (pe.var_m2.sqrt() / 0.02e-3 - 1.0).abs() < 0.15,
            "{:e}",
            pe.var_m2.sqrt()
        );
        let trend = cycle_trend(m.as_ref(), &p, &timed).unwrap();
        assert_eq!(trend.groups, 5);
        assert!(trend.p_value < CREEP_P, "{trend:?}");
        let truth = creep_direction() * 0.085;
        assert!(
            (trend.pooled_mm_per_h - truth).norm() < 0.15 * 0.085,
            "{trend:?} against {truth:?}"
        );
        assert!(
            (trend.rate_mm_per_h / 0.085 - 1.0).abs() < 0.15,
            "{trend:?}"
        );

        let (m, p, untimed) = creeping_cycles(rate, false, 11);
        let (plain, _) = pure_error(m.as_ref(), &p, &untimed, &enc, None).unwrap();
        assert!(!plain.detrended);
        assert!(
            plain.var_m2.sqrt() > 1.3 * 0.02e-3,
            "{:e}",
            plain.var_m2.sqrt()
        );
        assert!(cycle_trend(m.as_ref(), &p, &untimed).is_none());

        let (m, p, still) = creeping_cycles(0.0, true, 11);
        let (pe, _) = pure_error(m.as_ref(), &p, &still, &enc, None).unwrap();
        assert!(
            (pe.var_m2.sqrt() / 0.02e-3 - 1.0).abs() < 0.15,
            "{:e}",
            pe.var_m2.sqrt()
        );
        let trend = cycle_trend(m.as_ref(), &p, &still).unwrap();
        assert!(trend.p_value > 1e-3, "{trend:?}");
    }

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

    /// The lack of fit of a model that is right estimates the noise: 400 poses measured
    /// once, 0.02 mm CMM noise per axis and the hybrid model's encoder noise in the readings,
    /// the model at the truth (no parameter fitted). The estimate is within three of its own
    /// standard errors, sqrt(1 / (2 dof)) in the square root, of the 0.02 mm.
    #[test]
    fn the_lack_of_fit_of_a_right_model_recovers_the_noise() {
        let model = crate::model_by_name("hybrid").unwrap();
        let p = crate::params::ParameterSet::nominal(model.parameters()).si();
        let enc = model.encoder_noise();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let cmm = Normal::new(0.0, 0.02e-3).unwrap();
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut samples = Vec::new();
        for k in 0..400 {
            let q = [
                -40.0 + 80.0 * (k % 10) as f64 / 9.0,
                70.0 + 5.0 * (k % 15) as f64,
                -10.0 + 2.0 * (k % 20) as f64,
            ];
            let truth = crate::model::Observation::from_joints(
                q.iter().map(|d: &f64| d.to_radians()).collect(),
            );
            let reading = crate::model::Observation::from_joints(
                truth
                    .joints
                    .iter()
                    .zip(&enc)
                    .map(|(j, e)| j + e * unit.sample(&mut rng))
                    .collect(),
            );
            samples.push(Sample {
                pose: format!("P{k}"),
                cycle: 1,
                measured: model.position(&p, &truth)
                    + Vector3::from_fn(|_, _| cmm.sample(&mut rng)),
                obs: reading,
                std_m: None,
            });
        }
        let pose_of: Vec<usize> = (0..400).collect();
        let lof = lack_of_fit(model.as_ref(), &p, &samples, &pose_of, 400, 0, &enc).unwrap();
        assert_eq!(lof.counted, 1200);
        let tol = 3.0 / (2.0 * lof.dof).sqrt();
        assert!(
            (lof.var_m2.sqrt() / 0.02e-3 - 1.0).abs() < tol,
            "{:e} with {} effective degrees of freedom",
            lof.var_m2.sqrt(),
            lof.dof
        );
        // Every parameter fitted leaves no degrees of freedom: no estimate.
        assert!(lack_of_fit(model.as_ref(), &p, &samples, &pose_of, 400, 1200, &enc).is_none());
    }

    /// Pooling weighs the two estimates by their effective degrees of freedom, and only when
    /// the lack of fit is not significant and the floor was estimated.
    #[test]
    fn the_pure_error_is_pooled_with_an_insignificant_lack_of_fit_only() {
        let floor = |source| NoiseFloor {
            sigma_m: Some(0.011e-3),
            text: "repeated cycles in one condition".into(),
            source,
            dof: Some(17),
        };
        let lof = PureError {
            var_m2: 0.0197e-3f64.powi(2),
            dof: 52.0,
            counted: 162,
            detrended: false,
        };
        let mut pooled = floor(NoiseFloorSource::Cycles);
        pooled.pool_lack_of_fit(&lof, 0.09);
        let want = ((17.0 * 0.011f64.powi(2) + 52.0 * 0.0197f64.powi(2)) / 69.0).sqrt();
        assert!((pooled.sigma_m.unwrap() * 1e3 - want).abs() < 1e-12);
        assert_eq!(pooled.dof, Some(69));
        assert_eq!(pooled.source, NoiseFloorSource::Residual);
        assert!(
            pooled.text.contains("pooled with the lack of fit"),
            "{}",
            pooled.text
        );

        let mut kept = floor(NoiseFloorSource::Residual);
        kept.pool_lack_of_fit(&lof, 0.01);
        assert_eq!(kept, floor(NoiseFloorSource::Residual));
        let mut stated = floor(NoiseFloorSource::Option);
        stated.pool_lack_of_fit(&lof, 0.9);
        assert_eq!(stated, floor(NoiseFloorSource::Option));
    }
}
