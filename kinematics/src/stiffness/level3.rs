//! Level-3 calibration (thesis section 4.5, eq. 4.51): the kinematic model plus the gravity
//! sag of each pose from the stiffness model.
//!
//! The sag depends on the pose only; it is treated as independent of the geometric parameters
//! (their deviations change it by far less than the measurement noise), so the parameter
//! Jacobian is the base model's, and so is the joint Jacobian.

use std::collections::HashMap;
use std::sync::Mutex;

use nalgebra::{Matrix3xX, Vector3};

use super::arm::{gravity_sag, ArmStiffness};
use crate::model::{Model, Observation};
use crate::params::ParamSpec;

/// A model whose TCP position is the base model's plus the gravity sag of the pose.
pub struct WithGravity {
    base: Box<dyn Model>,
    arm: ArmStiffness,
    /// Sag by joint readings (bit patterns): the identification evaluates every pose many times.
    cache: Mutex<HashMap<[u64; 3], Vector3<f64>>>,
}

impl std::fmt::Debug for WithGravity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WithGravity")
            .field("base", &self.base.name())
            .field("arm", &self.arm)
            .finish()
    }
}

impl WithGravity {
    /// `base` (e.g. `paragrip::HybridModel`) plus the sag of `arm` (e.g.
    /// `ArmStiffness::default()`, the thesis' arm).
    pub fn new(base: Box<dyn Model>, arm: ArmStiffness) -> Self {
        WithGravity {
            base,
            arm,
            cache: Mutex::new(HashMap::new()),
        }
    }

    pub fn base(&self) -> &dyn Model {
        self.base.as_ref()
    }

    /// The gravity sag (m) at the joint readings (rad); NaN where the stiffness model has no
    /// trustworthy solution (an ill-conditioned pose), so callers see the pose as invalid.
    pub fn sag(&self, joints: &[f64]) -> Vector3<f64> {
        if joints.len() != 3 {
            return Vector3::repeat(f64::NAN);
        }
        let key = [
            joints[0].to_bits(),
            joints[1].to_bits(),
            joints[2].to_bits(),
        ];
        if let Ok(c) = self.cache.lock() {
            if let Some(v) = c.get(&key) {
                return *v;
            }
        }
        let v = gravity_sag(&self.arm, joints).unwrap_or_else(|_| Vector3::repeat(f64::NAN));
        if let Ok(mut c) = self.cache.lock() {
            if c.len() > 100_000 {
                c.clear();
            }
            c.insert(key, v);
        }
        v
    }
}

impl Model for WithGravity {
    fn name(&self) -> &str {
        self.base.name()
    }
    fn parameters(&self) -> &[ParamSpec] {
        self.base.parameters()
    }
    fn joint_names(&self) -> Vec<String> {
        self.base.joint_names()
    }
    fn position(&self, p: &[f64], obs: &Observation) -> Vector3<f64> {
        self.base.position(p, obs) + self.sag(&obs.joints)
    }
    fn position_jacobian(
        &self,
        p: &[f64],
        obs: &Observation,
        columns: &[usize],
    ) -> (Vector3<f64>, Matrix3xX<f64>) {
        let (v, j) = self.base.position_jacobian(p, obs, columns);
        (v + self.sag(&obs.joints), j)
    }
    fn joint_jacobian(&self, p: &[f64], obs: &Observation) -> Matrix3xX<f64> {
        self.base.joint_jacobian(p, obs)
    }
    fn encoder_noise(&self) -> Vec<f64> {
        self.base.encoder_noise()
    }
    fn nominal_inverse(&self, target: &Vector3<f64>) -> Option<Vec<f64>> {
        self.base.nominal_inverse(target)
    }
}
