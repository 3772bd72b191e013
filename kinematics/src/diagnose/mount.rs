//! The direction of gravity, checked when something is left unexplained on a serial robot
//! whose file gives none. The joint gravity effects take gravity along -z of the
//! measurement frame unless the robot file's `gravity` says otherwise; a robot on a wall,
//! or a measurement frame that is not level, then gets no gravity effect that fits, and the
//! report said only "unexplained" (an outside check: a wall-mounted arm kept nothing and
//! left 0.035 to 0.044 mm of true error). So `joint_gravity` alone (with `joint_payload`
//! where the payload varies) is fitted with gravity along each axis of the measurement
//! frame, and when x or y fits the identification poses clearly better than z (by
//! [`BIC_MARGIN`]) and predicts the held-out poses better, the report says which and how
//! much, and points to the robot file's field. Only the axes are tried: they are the
//! mounts a robot is built for, and a frame tilted in between still shows as the nearest
//! axis fitting better than z. A robot hanging from a ceiling fits as well along -z, with
//! compliances below zero, which the report's warning on negative compliances points out.

use super::*;

/// BIC units by which the other direction must beat -z: "very strong" evidence on Kass and
/// Raftery's scale (as [`orders::MARGIN`] cites), since the warning names a cause.
const BIC_MARGIN: f64 = 10.0;

/// The axes tried, -z (the default) first. Each is tried one way: the compliances take the
/// sign, so gravity along +x and along -x fit alike, and the one named is the one whose
/// compliances come out positive ([`direction`]).
const AXES: [([f64; 3], [&str; 2]); 3] = [
    ([0.0, 0.0, -1.0], ["-z", "+z"]),
    ([1.0, 0.0, 0.0], ["+x", "-x"]),
    ([0.0, 1.0, 0.0], ["+y", "-y"]),
];

/// The direction of an axis' fit: as tried when its compliances (the effects' parameters)
/// come out positive, else the opposite. A joint bends along the torque of its load, so a
/// fit with compliances below zero says that gravity acts the other way. Each compliance
/// counts by its significance (value over standard deviation, [`parameter_std`]): a plain
/// sum was decided by an insignificant self-weight compliance of the wrist (0.2 +- 0.23
/// deg/kN m against the payload's -0.058 +- 0.002 of the elbow), and named +x for a wall
/// whose gravity is along -x (an outside check's simulator, 2 of 3 seeds).
fn direction(ctx: &Context, f: &CandidateFit, axis: usize) -> &'static str {
    let base = f.model.base_parameter_count();
    let std = parameter_std(ctx, f).unwrap_or_default();
    let evidence: f64 = (base..f.params.values.len())
        .filter_map(|i| {
            let s = std.get(i).copied().flatten().filter(|s| *s > 0.0)?;
            Some(f.params.values[i] / s)
        })
        .sum();
    AXES[axis].1[usize::from(evidence < 0.0)]
}

/// The warning, when gravity along x or y of the measurement frame explains what the
/// gravity effects along z do not; `None` when the robot file gives `gravity`, the model has
/// no joint gravity effect (the PARAGRIP arm), or z fits as well.
pub(super) fn gravity_elsewhere(ctx: &Context, current: &CandidateFit) -> Option<String> {
    let desc = ctx.declared.robot_description()?;
    if desc.gravity.is_some() {
        return None;
    }
    // The self-weight effect, and the payload's where the payload varies.
    let effects: Vec<Effect> = [Effect::JointGravity, Effect::JointPayload]
        .into_iter()
        .filter(|e| {
            e.applicable(ctx.declared.name(), ctx.identification)
                .is_ok()
        })
        .collect();
    if effects.is_empty() {
        return None;
    }
    let names: Vec<String> = effects.iter().map(|e| e.name(&ctx.joints)).collect();
    let warm_specs = current.model.parameters().to_vec();
    let warm_vals = current.params.values.clone();
    let evaluate = |i: usize| -> Option<CandidateFit> {
        let model = Augmented::new_on(ctx.declared, effects.clone())
            .ok()?
            .with_gravity(Vector3::from(AXES[i].0))
            .ok()?;
        fit(
            model,
            (&warm_specs, &warm_vals),
            &ctx.base_free,
            ctx.identification,
        )
    };
    let fits = run_fits(ctx.runner, AXES.len(), &evaluate);
    let bics: Vec<Option<f64>> = fits
        .iter()
        .map(|f| f.as_ref().map(|f| bic(f.rss, ctx.m, f.k)))
        .collect();
    let down = bics[0]?;
    let (best, best_bic) = bics
        .iter()
        .enumerate()
        .skip(1)
        .filter_map(|(i, b)| b.map(|b| (i, b)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    if best_bic > down - BIC_MARGIN {
        return None;
    }
    let heldout = |i: usize| {
        let f = fits[i].as_ref()?;
        let (per_pose, _) = cross_validate(f, &ctx.base_free, &ctx.data)?;
        Some(cv_rms_mm(per_pose.iter().sum(), ctx.data.samples.len()))
    };
    let (there, here) = (heldout(best)?, heldout(0)?);
    if there >= here {
        return None;
    }
    let kept = current
        .cv_pose_sq
        .as_ref()
        .map(|cv| cv_rms_mm(cv.iter().sum(), ctx.data.samples.len()));
    Some(format!(
        "gravity may not be along -z of the measurement frame, as the robot file leaves it: \
         {} with gravity along {} fit the identification poses better by {:.0} BIC \
         units than along z and predict the held-out poses with {there:.4} mm against \
         {here:.4} mm{}; if the robot stands on a wall or was measured in a frame that is not \
         level, give the direction as `gravity` in the robot file and \
         diagnose again",
        names.join(" and "),
        direction(ctx, fits[best].as_ref()?, best),
        down - best_bic,
        kept.map_or(String::new(), |k| format!(" (the model kept: {k:.4} mm)"))
    ))
}
