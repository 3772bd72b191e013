//! The evidence series of the report (`evidence`): for each candidate, the residual of
//! every identification sample along the direction the effect moves the TCP, before and
//! after the effects kept, against the regressor the effect follows (the gravity torque's
//! shape, a joint angle, the time, the temperature). The dashboard plots them: an effect
//! the model lacks shows as a trend in `before_mm` that `after_mm` no longer has.

use super::*;

fn regressor(e: &Effect, joints: &[String], s: &Sample) -> (String, f64) {
    let q = &s.obs.joints;
    match e {
        Effect::Gravity => (
            "cos(phi1) (gravity torque shape)".into(),
            q.get(1).map(|x| x.cos()).unwrap_or(0.0),
        ),
        Effect::Payload | Effect::JointPayload => {
            ("payload_kg".into(), s.obs.payload_kg.unwrap_or(0.0))
        }
        Effect::Parallelogram => ("phi1 - phi4 (deg)".into(), (q[1] - q[2]).to_degrees()),
        Effect::Transmission { joint, .. } | Effect::Scale { joint } => {
            (format!("{}_deg", joints[*joint]), q[*joint].to_degrees())
        }
        Effect::Backlash { joint } => (
            format!("dir_{}", joints[*joint]),
            s.obs.dir.get(*joint).cloned().flatten().unwrap_or(0) as f64,
        ),
        Effect::Drift => ("t_s".into(), s.obs.t_s.unwrap_or(0.0)),
        Effect::Thermal { .. } => ("temp_c".into(), s.obs.temp_c.unwrap_or(0.0)),
        // The shoulder's share of the gravity torque, the largest for an upright arm.
        Effect::JointGravity | Effect::JointGravityMasses => (
            format!(
                "cos({}) (shoulder gravity torque shape)",
                joints.get(1).map(String::as_str).unwrap_or("q2")
            ),
            q.get(1).map(|x| x.cos()).unwrap_or(0.0),
        ),
    }
}

#[allow(clippy::too_many_arguments)]
pub(super) fn evidence_series(
    candidates: &[Effect],
    joints: &[String],
    before: &Augmented,
    pb: &[f64],
    after: &dyn Model,
    pa: &[f64],
    samples: &[Sample],
) -> Vec<EvidenceSeries> {
    let mut out: Vec<EvidenceSeries> = Vec::new();
    for e in candidates {
        let name = e.name(joints);
        if out.iter().any(|s| s.effect == name) {
            continue;
        }
        // Direction in which the effect moves the TCP: its Jacobian column(s) on a unit
        // parameter, from a model that has just this effect.
        let Ok(probe) = before.rebuild(vec![e.clone()]) else {
            continue;
        };
        let nb = probe.base_parameter_count();
        let pp: Vec<f64> = {
            let mut v = map_by_name(before.parameters(), pb, probe.parameters());
            v.truncate(probe.parameters().len());
            v
        };
        let cols: Vec<usize> = (nb..probe.parameters().len()).collect();
        let mut points = Vec::new();
        for s in samples {
            let (_, j) = probe.position_jacobian(&pp, &s.obs, &cols);
            let dir = if j.ncols() > 0 {
                let c = j.column(0).into_owned();
                let n = c.norm();
                if n > 0.0 {
                    c / n
                } else {
                    Vector3::z()
                }
            } else {
                Vector3::z()
            };
            let rb = s.measured - before.position(pb, &s.obs);
            let ra = s.measured - after.position(pa, &s.obs);
            let (_, x) = regressor(e, joints, s);
            points.push(EvidencePoint {
                pose: s.pose.clone(),
                x,
                before_mm: rb.dot(&dir) * 1e3,
                after_mm: ra.dot(&dir) * 1e3,
            });
        }
        let label = samples
            .first()
            .map(|s| regressor(e, joints, s).0)
            .unwrap_or_default();
        out.push(EvidenceSeries {
            effect: name,
            regressor: label,
            points,
        });
    }
    out
}
