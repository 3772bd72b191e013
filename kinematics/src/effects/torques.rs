//! The shapes the gravity and payload effects follow: the stiffness model's self-weight sag
//! of the PARAGRIP arm (thesis 5.5) and, for serial chains, the gravity torque about each
//! joint axis of unit masses downstream of it.

use nalgebra::Vector3;

use super::G;
use crate::model::{Model, Observation};

/// The stiffness model's self-weight sag (m) of the PARAGRIP arm at the joint readings (rad),
/// memoised: the diagnosis evaluates every pose many times, and the sag of a pose costs a
/// structure solve. NaN where the stiffness model has no trustworthy solution.
pub fn msa_sag(joints: &[f64]) -> Vector3<f64> {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<HashMap<Vec<u64>, Vector3<f64>>>> = OnceLock::new();
    static ARM: OnceLock<crate::stiffness::arm::ArmStiffness> = OnceLock::new();
    if joints.len() != 3 {
        return Vector3::repeat(f64::NAN);
    }
    let key: Vec<u64> = joints.iter().map(|q| q.to_bits()).collect();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(v) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
        return v;
    }
    let arm = ARM.get_or_init(crate::stiffness::arm::ArmStiffness::default);
    let v = crate::stiffness::arm::gravity_sag(arm, joints)
        .unwrap_or_else(|_| Vector3::repeat(f64::NAN));
    if let Ok(mut c) = cache.lock() {
        // Bounded: a long-running server sees many poses.
        if c.len() > 200_000 {
            c.clear();
        }
        c.insert(key, v);
    }
    v
}

/// Gravity torque about each joint axis (N m) of unit masses (1 kg) at every joint origin
/// downstream of it and at the TCP, nominal geometry, gravity along [`gravity_of`]: the shape of
/// [`Effect::JointGravity`]. Empty when the model exposes no joint axes.
pub fn gravity_torque_shapes(base: &dyn Model, q: &[f64]) -> Vec<f64> {
    gravity_torque_terms(base, q)
        .iter()
        .map(|terms| terms.iter().sum())
        .collect()
}

/// Gravity torque about each joint axis (N m) of a 1 kg mass at each point downstream of
/// it (every later joint origin, then the TCP), nominal geometry, gravity along [`gravity_of`]: the
/// terms of [`Effect::JointGravityMasses`], joint by joint. Empty when the model exposes no
/// joint axes.
pub fn gravity_torque_terms(base: &dyn Model, q: &[f64]) -> Vec<Vec<f64>> {
    gravity_shapes(base, q, gravity_of(base)).terms
}

/// The unit vector along `v`, when `v` is a direction (non-zero and finite).
pub fn unit_direction(v: Vector3<f64>) -> Option<Vector3<f64>> {
    let u = v.normalize();
    u.iter().all(|x| x.is_finite()).then_some(u)
}

/// The unit direction of gravity in the measurement frame: the robot description's
/// `gravity` when it gives one, else -z.
pub fn gravity_of(base: &dyn Model) -> Vector3<f64> {
    base.robot_description()
        .and_then(|d| d.gravity)
        .and_then(|g| unit_direction(Vector3::from(g)))
        .unwrap_or(-Vector3::z())
}

/// The torque shapes of the serial gravity effects at one pose: [`gravity_torque_terms`],
/// and the torque about each joint axis of 1 kg at the payload's centre of mass
/// ([`payload_point`]) for `joint_payload`.
#[derive(Debug, Clone, PartialEq)]
pub struct GravityShapes {
    pub terms: Vec<Vec<f64>>,
    pub payload: Vec<f64>,
}

/// How near a joint's axis the TCP must lie for that joint not to move it (1 mm): a TCP on
/// the flange axis, as nominal tools are, is exactly on it.
const AXIS_THROUGH_TCP_M: f64 = 1e-3;

/// [`GravityShapes`] of `base` at joints `q` (nominal geometry), gravity along the unit
/// vector `down` ([`gravity_of`] for the robot description's). One walk of the chain for
/// both: the joint axes and the TCP serve the self-weight terms and the payload's torques.
pub fn gravity_shapes(base: &dyn Model, q: &[f64], down: Vector3<f64>) -> GravityShapes {
    let p0 = vec![0.0; base.parameters().len()];
    let axes = base.joint_axes(&p0, q);
    if axes.is_empty() {
        return GravityShapes {
            terms: Vec::new(),
            payload: Vec::new(),
        };
    }
    let tcp = base.position(&p0, &Observation::from_joints(q.to_vec()));
    let weight = down * G;
    let torque = |axis: &Vector3<f64>, origin: &Vector3<f64>, at: &Vector3<f64>| {
        axis.dot(&(at - origin).cross(&weight))
    };
    let terms: Vec<Vec<f64>> = (0..axes.len())
        .map(|k| {
            let (axis, origin) = axes[k];
            axes[k + 1..]
                .iter()
                .map(|(_, o)| *o)
                .chain(std::iter::once(tcp))
                .map(|r| torque(&axis, &origin, &r))
                .collect()
        })
        .collect();
    let payload = match payload_point(base, q) {
        // At the TCP: each joint's last term.
        None => terms
            .iter()
            .map(|t| t.last().copied().unwrap_or(0.0))
            .collect(),
        Some(at) => axes
            .iter()
            .map(|(axis, origin)| {
                // A joint whose axis runs through the TCP turns under a load held off it,
                // but the TCP does not move: its compliance cannot be seen, and a tool point
                // a hair off the axis would give it a wild value.
                if axis.cross(&(tcp - origin)).norm() < AXIS_THROUGH_TCP_M {
                    0.0
                } else {
                    torque(axis, origin, &at)
                }
            })
            .collect(),
    };
    GravityShapes { terms, payload }
}

/// Where the payload's centre of mass is at joints `q` (nominal geometry, m), when the robot
/// description gives it (`payload_com_mm`, in the last joint frame like `tool_mm`); `None`:
/// at the TCP. The point is the chain's with the tool moved there.
pub fn payload_point(base: &dyn Model, q: &[f64]) -> Option<Vector3<f64>> {
    let desc = base.robot_description()?;
    let com = desc.payload_com_mm?;
    let specs = base.parameters();
    let mut p = vec![0.0; specs.len()];
    for (axis, name) in ["tool.x", "tool.y", "tool.z"].iter().enumerate() {
        let i = specs.iter().position(|s| s.name == *name)?;
        p[i] = (com[axis] - desc.tool_mm[axis]) * 1e-3;
    }
    Some(base.position(&p, &Observation::from_joints(q.to_vec())))
}
