//! The encoder noise the diagnosis assumes, tested on the repeated cycles.
//!
//! Every noise test carries the encoder noise through the joint Jacobian (noise.rs). The
//! model gives it: the PARAGRIP arm's is thesis Table 6-1's, a serial robot's its robot
//! file's `encoder_noise_deg`. A lab's readings may be better: its cycles then scatter
//! less than the assumption allows, the CMM noise comes out as 0 with one effective degree
//! of freedom, and the tests of what is left lose their power. So once the model is chosen
//! the cycles' residuals under it test the assumption (the model explains what changes
//! between cycles there: under the geometric model alone the heat of the matrix' shuffled
//! design made the cycles scatter unlike encoder noise, and the test refused the right
//! assumption in 12 of its 460 cases), and a refuted encoder noise is scaled down to what
//! they support. The selection itself judges with the assumption, as before.

use super::noise::{log_likelihood, maximise, scatter, Group, NoiseFloor, MIN_DOF};
use super::*;

/// Significance below which the cycles refute the encoder noise the model assumes
/// ([`check_encoder_noise`]). Strict, so that where the assumption holds it is kept but in
/// one campaign in a thousand (the matrix' simulator draws Table 6-1's noise, and every
/// one of its 795 cases gave the same result with the test as without).
pub(super) const ENCODER_P: f64 = 1e-3;

/// What the repeated cycles say of the encoder noise assumed: the factor on its standard
/// deviations that they support best, and the likelihood-ratio p value of the factor 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct EncoderCheck {
    pub scale: f64,
    pub p_value: f64,
}

/// The encoder noise `enc` tested on the cycles of one condition (residuals of the model
/// at `p`): the scatter's covariance is s_c^2 I + k E_g (module docs) with the encoders'
/// share scaled by k in [0, 1], and the profile likelihood of k (s_c^2 at its maximum for
/// each k, or the stated CMM variance `stated_v`) is maximised over k. The likelihood ratio
/// of k = 1 against the best k is a chi-square with one degree of freedom (conservative
/// when the best k is 0, on the boundary). Only a smaller encoder noise is taken from the
/// cycles: what the model lacks (a drift, the heat, a backlash between the conditions of a
/// shuffled design) only adds to their scatter, and taken for encoder noise it would raise
/// the floor that is to show it. None without an encoder noise or enough cycles.
pub(super) fn check_encoder_noise(
    model: &dyn Model,
    p: &[f64],
    samples: &[Sample],
    enc: &[f64],
    stated_v: Option<f64>,
) -> Option<EncoderCheck> {
    if enc.iter().all(|e| *e <= 0.0) {
        return None;
    }
    let groups = scatter(model, p, samples, enc).within;
    let counted: f64 = groups.iter().map(|g| 3.0 * g.dirs[0].0).sum();
    if counted < MIN_DOF as f64 {
        return None;
    }
    let profile = |k: f64| -> f64 {
        let g: Vec<Group> = groups
            .iter()
            .map(|g| Group {
                dirs: g.dirs.map(|(n, e, c)| (n, k * e, c)),
            })
            .collect();
        let v = match stated_v {
            Some(v) => Some(v),
            None => maximise(&g).map(|pe| pe.var_m2),
        };
        v.map(|v| log_likelihood(&g, v))
            .filter(|l| l.is_finite())
            .unwrap_or(f64::NEG_INFINITY)
    };
    // The factor on the variance over 0 and 1e-4 to 1, then the best bracket refined by
    // golden sections in log k.
    let grid: Vec<f64> = std::iter::once(0.0)
        .chain((0..=80).map(|i| 10f64.powf(-4.0 + 0.05 * i as f64)))
        .collect();
    let values: Vec<f64> = grid.iter().map(|&k| profile(k)).collect();
    let (best, _) = values
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    let mut k_best = grid[best];
    let mut l_best = values[best];
    if best >= 1 && best + 1 < grid.len() {
        let (mut a, mut b) = (grid[best - 1].max(1e-4).ln(), grid[best + 1].ln());
        let r = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            let (x1, x2) = (b - r * (b - a), a + r * (b - a));
            if profile(x1.exp()) >= profile(x2.exp()) {
                b = x2;
            } else {
                a = x1;
            }
        }
        let k = (0.5 * (a + b)).exp();
        let l = profile(k);
        if l > l_best {
            (k_best, l_best) = (k, l);
        }
    }
    let at_one = profile(1.0);
    if !l_best.is_finite() {
        return None;
    }
    let lr = 2.0 * (l_best - at_one).max(0.0);
    Some(EncoderCheck {
        scale: k_best.sqrt(),
        p_value: crate::stats::chi2_sf(lr, 1.0),
    })
}

/// The encoder noise the diagnosis judges with: a stated one as given; the model's unless
/// the cycles' residuals of the model chosen (`model` at `p`) refute it
/// ([`check_encoder_noise`]), then scaled to what they support, and the noise floor
/// estimated again with it. Returns the warning that says so.
pub(super) fn settle(
    ctx: &mut Context,
    model: &dyn Model,
    p: &[f64],
    noise: &mut NoiseFloor,
) -> Option<String> {
    if ctx.enc_source != EncoderNoiseSource::Model {
        return None;
    }
    let stated_v = ctx.opts.cmm_noise_mm.map(|s| (s * 1e-3).powi(2));
    let check = check_encoder_noise(model, p, &ctx.every_sample(), &ctx.enc, stated_v)?;
    if check.p_value >= ENCODER_P {
        return None;
    }
    let deg = |v: &[f64]| {
        v.iter()
            .map(|e| format!("{:.4}", e.to_degrees()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let assumed = deg(&ctx.enc);
    for e in ctx.enc.iter_mut() {
        *e *= check.scale;
    }
    ctx.enc_source = EncoderNoiseSource::Cycles;
    *noise = NoiseFloor::initial(
        model,
        p,
        ctx.identification,
        ctx.reference,
        &ctx.enc,
        ctx.opts.cmm_noise_mm,
    );
    Some(format!(
        "the repeated cycles scatter less than the model's encoder noise ({assumed} deg per \
         joint) allows (likelihood ratio p = {:.1e}): the noise tests take {} deg, {:.2} \
         times it (state it with --encoder-noise-deg)",
        check.p_value,
        deg(&ctx.enc),
        check.scale
    ))
}
