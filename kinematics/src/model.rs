//! The model trait every kinematic model implements (PARAGRIP serial and hybrid models, serial
//! chains of industrial robots, models extended by effects), and forward-mode automatic
//! differentiation that gives every model its Jacobians.
//!
//! The solver, the accuracy report and the observability analysis only see `dyn Model`, so a
//! new model plugs in without touching them.

use nalgebra::{Const, Matrix3xX, Vector3, U1};
use num_dual::{Dual64, DualNum, DualSVec64};

use crate::params::ParamSpec;

/// One measured pose as the model sees it: the encoder readings and the context columns a
/// campaign may carry (time, payload, approach direction, temperature).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// Joint readings in radians, in the model's joint order.
    pub joints: Vec<f64>,
    pub t_s: Option<f64>,
    pub payload_kg: Option<f64>,
    /// Sign of each joint's last motion (+1/-1), when recorded.
    pub dir: Vec<Option<i8>>,
    pub temp_c: Option<f64>,
    /// Index of the instrument setup the row was measured from (`setup` column, in order of
    /// first appearance; 0 for the first or only one), [`crate::setups`].
    pub setup: usize,
}

impl Observation {
    pub fn from_joints(joints: Vec<f64>) -> Self {
        let n = joints.len();
        Observation {
            joints,
            dir: vec![None; n],
            ..Default::default()
        }
    }
}

/// A kinematic model: TCP position (metres, arm base frame) as a function of the parameter
/// vector (SI units, order of [`Model::parameters`]) and an observation.
pub trait Model: Send + Sync {
    /// Short name used on the command line and in JSON (`serial`, `hybrid`, `ur5`, ...).
    fn name(&self) -> &str;

    /// The parameter registry in the model's order.
    fn parameters(&self) -> &[ParamSpec];

    /// Joint names in order, e.g. `phi0`, `phi1`, `phi4`; CSV columns are `<name>_deg`.
    fn joint_names(&self) -> Vec<String>;

    /// TCP position in metres. May be non-finite where the model has no solution (an open
    /// four-bar closure); callers check.
    fn position(&self, p: &[f64], obs: &Observation) -> Vector3<f64>;

    /// TCP position and its derivatives with respect to the parameters listed in `columns`
    /// (SI units: m per rad, m per m).
    fn position_jacobian(
        &self,
        p: &[f64],
        obs: &Observation,
        columns: &[usize],
    ) -> (Vector3<f64>, Matrix3xX<f64>);

    /// Derivatives of the TCP position with respect to the joint readings (m per rad); used to
    /// carry encoder noise into position noise.
    fn joint_jacobian(&self, p: &[f64], obs: &Observation) -> Matrix3xX<f64>;

    /// Standard deviation of each joint reading (rad): the encoder noise that the
    /// identification carries through the joint Jacobian into the position noise.
    fn encoder_noise(&self) -> Vec<f64> {
        vec![0.0; self.joint_names().len()]
    }

    /// Nominal inverse kinematics: joint angles (rad) that reach `target` (m) with all
    /// deviations zero, when the model has one.
    fn nominal_inverse(&self, _target: &Vector3<f64>) -> Option<Vec<f64>> {
        None
    }

    /// Points of the arm's stick figure (m, arm base frame) at parameters `p` and joints `q`
    /// (rad), for drawing: the dashboard joins them in the order the model documents. Empty
    /// when the model has no picture.
    fn linkage(&self, _p: &[f64], _q: &[f64]) -> Vec<Vector3<f64>> {
        Vec::new()
    }

    /// A copy of the model, for the places that build models around a user's base model
    /// (the diagnosis adds effects to it). `None`: rebuild it by name with
    /// [`crate::model_by_name`].
    fn boxed_clone(&self) -> Option<Box<dyn Model>> {
        None
    }

    /// Each joint's rotation axis (unit vector) and a point on it, base frame, m, at
    /// parameters `p` and joints `q`; empty when the model does not expose them. The joint
    /// gravity effect computes its torque shapes from them.
    fn joint_axes(&self, _p: &[f64], _q: &[f64]) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        Vec::new()
    }

    /// The robot description of a serial chain read from a file (`--model-file`), so that a
    /// calibration file can carry it and be evaluated without the original file.
    fn robot_description(&self) -> Option<&crate::mdh::RobotDescription> {
        None
    }
}

/// A model written once, generically over the scalar type, so that forward-mode dual numbers
/// give exact derivatives. `p` and `q` are parameters (SI) and joints (rad).
pub trait Differentiable: Send + Sync {
    fn eval<D: DualNum<f64> + Copy>(&self, p: &[D], q: &[D], obs: &Observation) -> [D; 3];
}

/// Position of a differentiable model with plain floats.
pub fn ad_position<M: Differentiable + ?Sized>(
    m: &M,
    p: &[f64],
    obs: &Observation,
) -> Vector3<f64> {
    let r = m.eval::<f64>(p, &obs.joints, obs);
    Vector3::new(r[0], r[1], r[2])
}

/// Position and parameter Jacobian by forward-mode AD: vector duals carry up to 16
/// derivatives through one pass, so the trigonometry of the model is evaluated once per
/// chunk of columns rather than once per column (the identification's inner loop).
pub fn ad_position_jacobian<M: Differentiable + ?Sized>(
    m: &M,
    p: &[f64],
    obs: &Observation,
    columns: &[usize],
) -> (Vector3<f64>, Matrix3xX<f64>) {
    let mut jac = Matrix3xX::zeros(columns.len());
    if columns.is_empty() {
        return (ad_position(m, p, obs), jac);
    }
    let mut value = Vector3::zeros();
    let mut offset = 0;
    for chunk in columns.chunks(16) {
        value = if chunk.len() <= 4 {
            ad_columns::<4, M>(m, p, obs, chunk, &mut jac, offset)
        } else if chunk.len() <= 8 {
            ad_columns::<8, M>(m, p, obs, chunk, &mut jac, offset)
        } else {
            ad_columns::<16, M>(m, p, obs, chunk, &mut jac, offset)
        };
        offset += chunk.len();
    }
    (value, jac)
}

/// One pass of [`ad_position_jacobian`] with `N`-vector duals: the derivatives with respect
/// to the parameters `chunk` (at most `N`) into `jac`'s columns from `offset`.
fn ad_columns<const N: usize, M: Differentiable + ?Sized>(
    m: &M,
    p: &[f64],
    obs: &Observation,
    chunk: &[usize],
    jac: &mut Matrix3xX<f64>,
    offset: usize,
) -> Vector3<f64> {
    let q: Vec<DualSVec64<N>> = obs.joints.iter().map(|&x| DualSVec64::from_re(x)).collect();
    let mut pd: Vec<DualSVec64<N>> = p.iter().map(|&x| DualSVec64::from_re(x)).collect();
    for (k, &c) in chunk.iter().enumerate() {
        pd[c] = pd[c].derivative(k);
    }
    let r = m.eval(&pd, &q, obs);
    for (i, ri) in r.iter().enumerate() {
        let eps = ri.eps.unwrap_generic(Const::<N>, U1);
        for k in 0..chunk.len() {
            jac[(i, offset + k)] = eps[k];
        }
    }
    Vector3::new(r[0].re, r[1].re, r[2].re)
}

/// Joint Jacobian by forward-mode AD.
pub fn ad_joint_jacobian<M: Differentiable + ?Sized>(
    m: &M,
    p: &[f64],
    obs: &Observation,
) -> Matrix3xX<f64> {
    let n = obs.joints.len();
    if n <= 4 {
        return ad_joint_columns::<4, M>(m, p, obs);
    }
    let pd: Vec<Dual64> = p.iter().map(|&x| Dual64::from_re(x)).collect();
    let mut q: Vec<Dual64> = obs.joints.iter().map(|&x| Dual64::from_re(x)).collect();
    let mut jac = Matrix3xX::zeros(n);
    for k in 0..n {
        q[k] = q[k].derivative();
        let r = m.eval(&pd, &q, obs);
        q[k] = Dual64::from_re(obs.joints[k]);
        for i in 0..3 {
            jac[(i, k)] = r[i].eps;
        }
    }
    jac
}

/// [`ad_joint_jacobian`] in one pass of `N`-vector duals (at most `N` joints: the PARAGRIP
/// arm has three).
fn ad_joint_columns<const N: usize, M: Differentiable + ?Sized>(
    m: &M,
    p: &[f64],
    obs: &Observation,
) -> Matrix3xX<f64> {
    let n = obs.joints.len();
    let pd: Vec<DualSVec64<N>> = p.iter().map(|&x| DualSVec64::from_re(x)).collect();
    let q: Vec<DualSVec64<N>> = obs
        .joints
        .iter()
        .enumerate()
        .map(|(k, &x)| DualSVec64::from_re(x).derivative(k))
        .collect();
    let r = m.eval(&pd, &q, obs);
    let mut jac = Matrix3xX::zeros(n);
    for (i, ri) in r.iter().enumerate() {
        let eps = ri.eps.unwrap_generic(Const::<N>, U1);
        for k in 0..n {
            jac[(i, k)] = eps[k];
        }
    }
    jac
}

/// Central finite differences of the position with respect to parameter `c`, step `h` (SI).
/// Used by the tests to check the AD Jacobians.
pub fn fd_column(m: &dyn Model, p: &[f64], obs: &Observation, c: usize, h: f64) -> Vector3<f64> {
    let mut pp = p.to_vec();
    pp[c] = p[c] + h;
    let a = m.position(&pp, obs);
    pp[c] = p[c] - h;
    let b = m.position(&pp, obs);
    (a - b) / (2.0 * h)
}

/// Implements [`Model`]'s differentiation methods for a type that implements [`Differentiable`].
#[macro_export]
macro_rules! differentiable_model_methods {
    () => {
        fn position(&self, p: &[f64], obs: &$crate::model::Observation) -> nalgebra::Vector3<f64> {
            $crate::model::ad_position(self, p, obs)
        }
        fn position_jacobian(
            &self,
            p: &[f64],
            obs: &$crate::model::Observation,
            columns: &[usize],
        ) -> (nalgebra::Vector3<f64>, nalgebra::Matrix3xX<f64>) {
            $crate::model::ad_position_jacobian(self, p, obs, columns)
        }
        fn joint_jacobian(
            &self,
            p: &[f64],
            obs: &$crate::model::Observation,
        ) -> nalgebra::Matrix3xX<f64> {
            $crate::model::ad_joint_jacobian(self, p, obs)
        }
    };
}
