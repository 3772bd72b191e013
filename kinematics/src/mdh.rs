//! Serial robots as modified Denavit-Hartenberg chains (Craig's convention, with Hayati's
//! beta for nearly parallel consecutive axes), a base frame and a tool point, identified
//! together: UR5, UR10 and Barrett WAM built in, any other arm from a small JSON description.
//!
//! # The chain
//! For joint k (1-based) the transform from frame k-1 to frame k is
//!
//! ```text
//! T_k = Rx(alpha_k) Tx(a_k) Ry(beta_k) Rz(theta_k + q_k) Tz(d_k)
//! ```
//!
//! so `jk.a` and `jk.alpha` place axis k relative to axis k-1 (Craig's a_{k-1}, alpha_{k-1}:
//! the common normal and the twist), `jk.beta` tilts axis k about the y axis at the foot of
//! that normal (Hayati: when axes k-1 and k are nominally parallel, the common normal is not
//! defined and a small tilt must not show up as a huge `d`), `jk.theta` is the joint offset
//! and `jk.d` the offset along axis k. The TCP is
//!
//! ```text
//! r = T_base T_1(q_1) ... T_n(q_n) [tool.x, tool.y, tool.z, 1]^T
//! T_base = Trans(base.x, base.y, base.z) Rx(base.rx) Ry(base.ry) Rz(base.rz)
//! ```
//!
//! # Parameters
//! Every parameter is a deviation from the nominal table (value 0 = nominal, as for the
//! PARAGRIP models), mm and deg at the interface: `base.x`, `base.y`, `base.z`, `base.rx`,
//! `base.ry`, `base.rz`, then per joint `jk.a`, `jk.alpha`, `jk.beta`, `jk.theta`, `jk.d`,
//! then `tool.x`, `tool.y`, `tool.z`. The base comes first so that the rank analysis of
//! `identify` (which keeps the earlier of two dependent columns) keeps the base frame and
//! drops joint parameters when a user frees more than the poses can tell apart.
//!
//! Free by default (position-only measurements: 4 R + 3 parameters for R revolute joints in
//! general):
//! - the base frame (6) and the tool point (3);
//! - joint 1: nothing, its five parameters are rigid motions of the base frame;
//! - joints 2..n: `a`, `alpha`, `theta`; `d` unless axis k is nominally parallel to axis
//!   k-1 (then `d` only slides the common normal, the same as the previous `d`), in which
//!   case `beta` is free instead (Hayati);
//! - the last joint: `theta` and `d` fixed, they move the TCP as `tool.x/y` and `tool.z` do;
//!   when the nominal TCP lies on the last axis (tool x = y = 0, an SMR or a T-Mac on the
//!   flange axis, as in all the public campaigns) its `a` and `alpha` too: they then move
//!   the TCP exactly as the previous joint's `theta` and `d` (so 4 R + 1 free parameters).
//!
//! The Jacobian is analytic (each parameter is a rotation about or a translation along a
//! known axis of the chain), one pass over the chain for all columns: the UR5 on 1000 poses
//! identifies in a few milliseconds rather than one dual-number pass per parameter.

use nalgebra::{Matrix3, Matrix3xX, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::{Model, Observation};
use crate::params::{ParamSpec, Unit};

/// One row of the modified DH table, nominal values at the interface (mm, deg).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdhJoint {
    /// Common normal from axis k-1 to axis k (Craig's a_{k-1}), mm.
    #[serde(default)]
    pub a_mm: f64,
    /// Twist from axis k-1 to axis k about the common normal (Craig's alpha_{k-1}), deg.
    #[serde(default)]
    pub alpha_deg: f64,
    /// Offset along axis k, mm.
    #[serde(default)]
    pub d_mm: f64,
    /// Joint angle offset: the angle of frame k when the joint reads 0, deg.
    #[serde(default)]
    pub theta_deg: f64,
    /// Whether Hayati's beta replaces d in the identification; `None`: yes exactly when
    /// axis k is nominally parallel to axis k-1.
    #[serde(default)]
    pub beta: Option<bool>,
}

/// A serial robot: its MDH table, nominal base frame and tool point, joint names and
/// encoder noise. Read from JSON with [`RobotDescription::from_json`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// Model name (`--model`, JSON reports, calibration files).
    pub name: String,
    /// Where the nominal values come from.
    #[serde(default)]
    pub source: String,
    pub joints: Vec<MdhJoint>,
    /// Nominal base frame in the measurement frame: x, y, z (mm), rx, ry, rz (deg),
    /// `T = Trans(x, y, z) Rx(rx) Ry(ry) Rz(rz)`.
    #[serde(default, deserialize_with = "exact::base")]
    pub base: [f64; 6],
    /// Nominal TCP in the last joint frame, mm.
    #[serde(default, deserialize_with = "exact::tool_mm")]
    pub tool_mm: [f64; 3],
    /// Joint names; default `q1` .. `qN` (the campaign columns are `q1_deg` ...).
    #[serde(default)]
    pub joint_names: Vec<String>,
    /// Standard deviation of each joint reading, deg; default zeros (unknown).
    #[serde(default)]
    pub encoder_noise_deg: Vec<f64>,
    /// Parameters to keep fixed beyond the defaults, e.g. `["j3.beta"]`.
    #[serde(default)]
    pub fixed: Vec<String>,
    /// Parameters fixed by default to identify anyway, e.g. `["j1.theta"]`.
    #[serde(default)]
    pub free: Vec<String>,
    /// Direction of gravity in the frame the positions are measured in (any length), for the
    /// gravity and payload effects; default `[0, 0, -1]`, a level measurement frame. A robot
    /// on a wall or a ceiling measured in its own base frame gives it here.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "exact::gravity"
    )]
    pub gravity: Option<[f64; 3]>,
    /// Centre of mass of the payload (`payload_kg`) in the last joint frame, mm, like
    /// `tool_mm`, for `joint_payload`; default the TCP. A gripper holding the load off the
    /// flange axis gives it here.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "exact::payload_com_mm"
    )]
    pub payload_com_mm: Option<[f64; 3]>,
}

/// The robot file's fixed-length lists, read as lists that must have exactly their length.
/// Serde's own reading of `[f64; 3]` says "trailing characters" for one number too many in
/// JSON, and a TOML file's extra numbers were dropped without a word.
mod exact {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer};

    fn exactly<E: Error, const N: usize>(
        v: Vec<f64>,
        field: &str,
        what: &str,
    ) -> Result<[f64; N], E> {
        let n = v.len();
        v.try_into().map_err(|_| {
            E::custom(format!(
                "{field}: {n} numbers where {N} ({what}) are expected"
            ))
        })
    }

    fn numbers<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
        field: &str,
        what: &str,
    ) -> Result<[f64; N], D::Error> {
        exactly(Vec::<f64>::deserialize(d)?, field, what)
    }

    /// An optional list: absent or `null` is `None`.
    fn optional<'de, D: Deserializer<'de>>(
        d: D,
        field: &str,
    ) -> Result<Option<[f64; 3]>, D::Error> {
        Option::<Vec<f64>>::deserialize(d)?
            .map(|v| exactly(v, field, "x, y, z"))
            .transpose()
    }

    pub fn base<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 6], D::Error> {
        numbers(d, "base", "x, y, z in mm, rx, ry, rz in deg")
    }

    pub fn tool_mm<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        numbers(d, "tool_mm", "x, y, z")
    }

    pub fn gravity<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
        optional(d, "gravity")
    }

    pub fn payload_com_mm<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
        optional(d, "payload_com_mm")
    }
}

/// Problem with a robot description.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotError(pub String);

impl std::fmt::Display for RobotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RobotError {}

/// No arm of practical interest has more; the cap keeps a broken file from allocating much.
const MAX_JOINTS: usize = 64;
/// Axes whose nominal twist is within this of 0 or 180 deg count as parallel (Hayati).
const PARALLEL_TOL_DEG: f64 = 1e-6;

impl RobotDescription {
    /// Parses a JSON robot description and checks it.
    pub fn from_json(text: &str) -> Result<Self, RobotError> {
        let d: RobotDescription = serde_json::from_str(text).map_err(|e| {
            RobotError(format!(
                "robot description, line {}, column {}: {e}",
                e.line(),
                e.column()
            ))
        })?;
        d.validate()?;
        Ok(d)
    }

    /// Checks sizes and values, so that a description that passes gives a finite model.
    pub fn validate(&self) -> Result<(), RobotError> {
        let n = self.joints.len();
        if self.name.trim().is_empty() {
            return Err(RobotError("robot description: empty name".into()));
        }
        if n == 0 || n > MAX_JOINTS {
            return Err(RobotError(format!(
                "robot {}: {n} joints; between 1 and {MAX_JOINTS}",
                self.name
            )));
        }
        for (k, j) in self.joints.iter().enumerate() {
            for (what, v) in [
                ("a_mm", j.a_mm),
                ("alpha_deg", j.alpha_deg),
                ("d_mm", j.d_mm),
                ("theta_deg", j.theta_deg),
            ] {
                if !v.is_finite() || v.abs() > 1e5 {
                    return Err(RobotError(format!(
                        "robot {}, joint {}: {what} = {v:e} is not a finite value of sensible size",
                        self.name,
                        k + 1
                    )));
                }
            }
        }
        if let Some(g) = self.gravity {
            let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !norm.is_finite() || norm < 1e-9 {
                return Err(RobotError(format!(
                    "robot {}: gravity {g:?} is not a direction (three finite numbers, not all \
                     zero, e.g. [0, 0, -1])",
                    self.name
                )));
            }
        }
        if self
            .payload_com_mm
            .is_some_and(|c| c.iter().any(|v| !v.is_finite() || v.abs() > 1e5))
        {
            return Err(RobotError(format!(
                "robot {}: payload_com_mm must be three finite values of sensible size (mm)",
                self.name
            )));
        }
        if self
            .base
            .iter()
            .chain(&self.tool_mm)
            .any(|v| !v.is_finite() || v.abs() > 1e5)
        {
            return Err(RobotError(format!(
                "robot {}: base and tool values must be finite",
                self.name
            )));
        }
        if !self.joint_names.is_empty() && self.joint_names.len() != n {
            return Err(RobotError(format!(
                "robot {}: {} joint names for {n} joints",
                self.name,
                self.joint_names.len()
            )));
        }
        if !self.encoder_noise_deg.is_empty() && self.encoder_noise_deg.len() != n {
            return Err(RobotError(format!(
                "robot {}: {} encoder noise values for {n} joints",
                self.name,
                self.encoder_noise_deg.len()
            )));
        }
        if self
            .encoder_noise_deg
            .iter()
            .any(|s| !s.is_finite() || *s < 0.0)
        {
            return Err(RobotError(format!(
                "robot {}: encoder noise must be finite and non-negative",
                self.name
            )));
        }
        Ok(())
    }
}

/// Whether axis k (0-based row) is nominally parallel to the axis before it.
fn parallel_to_previous(j: &MdhJoint, k: usize) -> bool {
    if k == 0 {
        return false;
    }
    let s = j.alpha_deg.to_radians().sin().abs();
    s < PARALLEL_TOL_DEG.to_radians()
}

/// A serial chain model built from a [`RobotDescription`].
#[derive(Debug, Clone)]
pub struct MdhModel {
    desc: RobotDescription,
    specs: Vec<ParamSpec>,
    /// Nominal values in SI: per joint [a, alpha, beta, theta, d].
    nominal_joints: Vec<[f64; 5]>,
    nominal_base: [f64; 6],
    nominal_tool: [f64; 3],
}

/// Index of a parameter in the model's vector.
pub const BASE: usize = 0;
pub const PER_JOINT: usize = 5;
/// Offsets within a joint's block.
pub const A: usize = 0;
pub const ALPHA: usize = 1;
pub const BETA: usize = 2;
pub const THETA: usize = 3;
pub const D: usize = 4;

impl MdhModel {
    /// Builds the model; the description is checked first.
    pub fn new(desc: RobotDescription) -> Result<Self, RobotError> {
        desc.validate()?;
        let n = desc.joints.len();
        let tool_on_axis = desc.tool_mm[0].hypot(desc.tool_mm[1]) < 1e-6;
        let mut specs = vec![
            mm("base.x", 1.0, "base frame origin, x"),
            mm("base.y", 1.0, "base frame origin, y"),
            mm("base.z", 1.0, "base frame origin, z"),
            deg("base.rx", 0.05, "base frame rotation about x"),
            deg("base.ry", 0.05, "base frame rotation about y"),
            deg("base.rz", 0.05, "base frame rotation about z"),
        ];
        for (k, j) in desc.joints.iter().enumerate() {
            let p = format!("j{}", k + 1);
            let parallel = parallel_to_previous(j, k);
            let beta = j.beta.unwrap_or(parallel);
            let first = k == 0;
            let last = k + 1 == n;
            let mut a = mm(
                &format!("{p}.a"),
                0.3,
                "common normal from the previous axis",
            );
            let mut alpha = deg(&format!("{p}.alpha"), 0.05, "twist from the previous axis");
            let mut b = deg(
                &format!("{p}.beta"),
                0.05,
                "Hayati tilt about y, for an axis parallel to the previous one",
            );
            let mut theta = deg(&format!("{p}.theta"), 0.05, "joint angle offset");
            let mut d = mm(&format!("{p}.d"), 0.3, "offset along the joint axis");
            if first {
                // A rigid motion before the first joint: the base frame has it already.
                a = a.fixed_by_default();
                alpha = alpha.fixed_by_default();
                b = b.fixed_by_default();
                theta = theta.fixed_by_default();
                d = d.fixed_by_default();
            } else {
                if !beta {
                    b = b.fixed_by_default();
                }
                if beta || last {
                    // Parallel axes: d only slides the common normal (same as the previous
                    // d). Last joint: d moves the TCP as tool.z does.
                    d = d.fixed_by_default();
                }
                if last {
                    // Rotating the tool point about the last axis is tool.x / tool.y.
                    theta = theta.fixed_by_default();
                    if tool_on_axis {
                        // A TCP on the last axis (an SMR or T-Mac on the flange axis): moving
                        // that axis along the common normal or tilting it about the normal
                        // moves the TCP exactly as the previous joint's theta and d do.
                        a = a.fixed_by_default();
                        alpha = alpha.fixed_by_default();
                    }
                }
            }
            specs.extend([a, alpha, b, theta, d]);
        }
        specs.extend([
            mm("tool.x", 1.0, "TCP in the last joint frame, x"),
            mm("tool.y", 1.0, "TCP in the last joint frame, y"),
            mm("tool.z", 1.0, "TCP in the last joint frame, z"),
        ]);
        let mut model = MdhModel {
            nominal_joints: desc
                .joints
                .iter()
                .map(|j| {
                    [
                        j.a_mm * 1e-3,
                        j.alpha_deg.to_radians(),
                        0.0,
                        j.theta_deg.to_radians(),
                        j.d_mm * 1e-3,
                    ]
                })
                .collect(),
            nominal_base: [
                desc.base[0] * 1e-3,
                desc.base[1] * 1e-3,
                desc.base[2] * 1e-3,
                desc.base[3].to_radians(),
                desc.base[4].to_radians(),
                desc.base[5].to_radians(),
            ],
            nominal_tool: [
                desc.tool_mm[0] * 1e-3,
                desc.tool_mm[1] * 1e-3,
                desc.tool_mm[2] * 1e-3,
            ],
            specs,
            desc,
        };
        for (names, free) in [
            (model.desc.free.clone(), true),
            (model.desc.fixed.clone(), false),
        ] {
            for name in names {
                let Some(s) = model.specs.iter_mut().find(|s| s.name == name) else {
                    return Err(RobotError(format!(
                        "robot {}: unknown parameter '{name}' in {}",
                        model.desc.name,
                        if free { "free" } else { "fixed" }
                    )));
                };
                s.free_by_default = free;
            }
        }
        Ok(model)
    }

    /// Parses a JSON robot description into a model.
    pub fn from_json(text: &str) -> Result<Self, RobotError> {
        MdhModel::new(RobotDescription::from_json(text)?)
    }

    pub fn description(&self) -> &RobotDescription {
        &self.desc
    }

    pub fn joint_count(&self) -> usize {
        self.desc.joints.len()
    }

    /// Index of the first tool parameter.
    pub fn tool_index(&self) -> usize {
        6 + PER_JOINT * self.joint_count()
    }

    /// Walks the chain once: the TCP and, when `record` is given, for every parameter the
    /// world axis of its elementary motion and the point the axis passes through.
    fn walk(
        &self,
        p: &[f64],
        q: &[f64],
        mut record: Option<&mut Vec<Axis>>,
        mut joint_axes: Option<&mut Vec<Axis>>,
    ) -> Vector3<f64> {
        let n = self.joint_count();
        let b = &self.nominal_base;
        let mut rot = Matrix3::identity();
        let mut org = Vector3::new(b[0] + p[0], b[1] + p[1], b[2] + p[2]);
        if let Some(r) = record.as_deref_mut() {
            r.clear();
            r.push(Axis::trans(Vector3::x()));
            r.push(Axis::trans(Vector3::y()));
            r.push(Axis::trans(Vector3::z()));
        }
        FIXED_TRIG.with_borrow_mut(|trig| {
            trig.resize(3 + 3 * n, (f64::NAN, 0.0, 1.0));
            for (axis, k) in [(0usize, 3usize), (1, 4), (2, 5)] {
                let (sn, cs) = memo_sin_cos(&mut trig[axis], b[axis + 3] + p[k]);
                if let Some(r) = record.as_deref_mut() {
                    r.push(Axis::rot(rot.column(axis).into_owned(), org));
                }
                turn_sc(&mut rot, axis, sn, cs);
            }
            for k in 0..n {
                let nom = &self.nominal_joints[k];
                let i = 6 + PER_JOINT * k;
                let a = nom[A] + p[i + A];
                let d = nom[D] + p[i + D];
                let (sa, ca) = memo_sin_cos(&mut trig[3 + 3 * k], nom[ALPHA] + p[i + ALPHA]);
                let (sb, cb) = memo_sin_cos(&mut trig[4 + 3 * k], nom[BETA] + p[i + BETA]);
                let (st, ct) = memo_sin_cos(&mut trig[5 + 3 * k], nom[THETA] + p[i + THETA]);
                // theta + q by the addition theorem: only the joint reading's sine is new.
                let qk = q.get(k).copied().unwrap_or(0.0);
                let (sth, cth) = if qk == 0.0 {
                    (st, ct)
                } else {
                    let (sq, cq) = qk.sin_cos();
                    (st * cq + ct * sq, ct * cq - st * sq)
                };
                // Rx(alpha)
                let rec_alpha = Axis::rot(rot.column(0).into_owned(), org);
                turn_sc(&mut rot, 0, sa, ca);
                // Tx(a)
                let rec_a = Axis::trans(rot.column(0).into_owned());
                org += rot.column(0) * a;
                // Ry(beta)
                let rec_beta = Axis::rot(rot.column(1).into_owned(), org);
                turn_sc(&mut rot, 1, sb, cb);
                // Rz(theta + q)
                let rec_theta = Axis::rot(rot.column(2).into_owned(), org);
                turn_sc(&mut rot, 2, sth, cth);
                // Tz(d)
                let rec_d = Axis::trans(rot.column(2).into_owned());
                org += rot.column(2) * d;
                if let Some(r) = record.as_deref_mut() {
                    r.extend([rec_a, rec_alpha, rec_beta, rec_theta, rec_d]);
                }
                if let Some(j) = joint_axes.as_deref_mut() {
                    j.push(rec_theta);
                }
            }
        });
        let t = self.tool_index();
        let tool = Vector3::new(
            self.nominal_tool[0] + p[t],
            self.nominal_tool[1] + p[t + 1],
            self.nominal_tool[2] + p[t + 2],
        );
        if let Some(r) = record {
            for c in 0..3 {
                r.push(Axis::trans(rot.column(c).into_owned()));
            }
        }
        org + rot * tool
    }

    /// The chain's fixed frames for parameters `p` (SI, model order), for exports: the base
    /// frame in the measurement frame, then per joint k the transform from frame k-1 to
    /// frame k at q_k = 0, `Rx(alpha) Tx(a) Ry(beta) Rz(theta) Tz(d)` (Tz(d) commutes with
    /// the joint's own Rz(q), so the joint turns about the z axis of this frame), each as
    /// (rotation, translation in m); and the TCP in the last frame (m).
    ///
    /// `T_base (prod_k F_k Rz(q_k)) [tool; 1]` is [`MdhModel::tcp`].
    pub fn frames(&self, p: &[f64]) -> Option<ChainFrames> {
        if p.len() != self.specs.len() {
            return None;
        }
        let b = &self.nominal_base;
        let mut base_rot = Matrix3::identity();
        for (axis, k) in [(0usize, 3usize), (1, 4), (2, 5)] {
            base_rot *= elementary(axis, b[axis + 3] + p[k]);
        }
        let base = (
            base_rot,
            Vector3::new(b[0] + p[0], b[1] + p[1], b[2] + p[2]),
        );
        let joints = (0..self.joint_count())
            .map(|k| {
                let nom = &self.nominal_joints[k];
                let i = 6 + PER_JOINT * k;
                let v = |o: usize| nom[o] + p[i + o];
                let rx = elementary(0, v(ALPHA));
                let rot = rx * elementary(1, v(BETA)) * elementary(2, v(THETA));
                let origin = rx * Vector3::new(v(A), 0.0, 0.0) + rot * Vector3::new(0.0, 0.0, v(D));
                (rot, origin)
            })
            .collect();
        let t = self.tool_index();
        let tool = Vector3::new(
            self.nominal_tool[0] + p[t],
            self.nominal_tool[1] + p[t + 1],
            self.nominal_tool[2] + p[t + 2],
        );
        Some(ChainFrames { base, joints, tool })
    }

    /// The TCP (m) for the full parameter vector `p` (SI, model order) and joints `q` (rad);
    /// [`Model::position`] with a plain joint slice.
    pub fn tcp(&self, p: &[f64], q: &[f64]) -> Vector3<f64> {
        if p.len() != self.specs.len() {
            return Vector3::repeat(f64::NAN);
        }
        self.walk(p, q, None, None)
    }
}

/// A rigid transform as (rotation, translation in m).
pub type Frame = (Matrix3<f64>, Vector3<f64>);

/// The fixed frames of a calibrated chain ([`MdhModel::frames`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainFrames {
    /// The robot's base frame in the measurement frame.
    pub base: Frame,
    /// Per joint, frame k in frame k-1 at joint reading 0; the joint turns about its z axis.
    pub joints: Vec<Frame>,
    /// The TCP in the last joint frame, m.
    pub tool: Vector3<f64>,
}

/// An elementary motion of the chain in world coordinates: rotation about `axis` through
/// `origin`, or translation along `axis`.
#[derive(Debug, Clone, Copy)]
struct Axis {
    axis: Vector3<f64>,
    origin: Option<Vector3<f64>>,
}

impl Axis {
    fn trans(axis: Vector3<f64>) -> Self {
        Axis { axis, origin: None }
    }
    fn rot(axis: Vector3<f64>, origin: Vector3<f64>) -> Self {
        Axis {
            axis,
            origin: Some(origin),
        }
    }
    /// Velocity of the point `r` for a unit rate of this motion.
    fn effect(&self, r: &Vector3<f64>) -> Vector3<f64> {
        match self.origin {
            None => self.axis,
            Some(o) => self.axis.cross(&(r - o)),
        }
    }
}

std::thread_local! {
    /// Per thread, (angle, sine, cosine) of each fixed angle of the last chain walked: base
    /// rx, ry, rz, then per joint alpha, beta, theta. A fit walks the chain at every pose with
    /// the same parameters, so only the joint readings' sines are new from pose to pose.
    /// Keyed by the angle itself, so any model and any parameters are served correctly.
    static FIXED_TRIG: std::cell::RefCell<Vec<(f64, f64, f64)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// (sin, cos) of `angle`, reusing `slot` when it holds the same angle.
fn memo_sin_cos(slot: &mut (f64, f64, f64), angle: f64) -> (f64, f64) {
    if slot.0.to_bits() != angle.to_bits() {
        let (s, c) = angle.sin_cos();
        *slot = (angle, s, c);
    }
    (slot.1, slot.2)
}

/// `rot *= elementary(axis, angle)`, by [`turn_sc`].
#[cfg(test)]
fn turn(rot: &mut Matrix3<f64>, axis: usize, angle: f64) {
    let (s, c) = angle.sin_cos();
    turn_sc(rot, axis, s, c);
}

/// `rot *= elementary(axis, angle)` for the angle whose sine and cosine are `s`, `c`, on the
/// two columns it changes (the chain walk is the identification's inner loop); a zero angle
/// (a nominal beta left fixed) costs nothing.
fn turn_sc(rot: &mut Matrix3<f64>, axis: usize, s: f64, c: f64) {
    if s == 0.0 && c == 1.0 {
        return;
    }
    // Columns (i, j) mixed as (c_i c + c_j s, c_j c - c_i s), i.e. rot * R about the third.
    let (i, j) = match axis {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    };
    for r in 0..3 {
        let a = rot[(r, i)];
        let b = rot[(r, j)];
        rot[(r, i)] = a * c + b * s;
        rot[(r, j)] = b * c - a * s;
    }
}

/// Rotation about the x (0), y (1) or z (2) axis.
fn elementary(axis: usize, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    match axis {
        0 => Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
        1 => Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
        _ => Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
    }
}

fn deg(name: &str, typical: f64, description: &str) -> ParamSpec {
    ParamSpec::new(name, Unit::Deg, typical, description)
}

fn mm(name: &str, typical: f64, description: &str) -> ParamSpec {
    ParamSpec::new(name, Unit::Mm, typical, description)
}

impl Model for MdhModel {
    fn name(&self) -> &str {
        &self.desc.name
    }

    fn parameters(&self) -> &[ParamSpec] {
        &self.specs
    }

    fn joint_names(&self) -> Vec<String> {
        if self.desc.joint_names.is_empty() {
            (1..=self.joint_count()).map(|k| format!("q{k}")).collect()
        } else {
            self.desc.joint_names.clone()
        }
    }

    fn boxed_clone(&self) -> Option<Box<dyn Model>> {
        Some(Box::new(self.clone()))
    }

    fn robot_description(&self) -> Option<&RobotDescription> {
        Some(&self.desc)
    }

    fn joint_axes(&self, p: &[f64], q: &[f64]) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        if p.len() != self.specs.len() || q.len() != self.joint_count() {
            return Vec::new();
        }
        let mut axes = Vec::with_capacity(self.joint_count());
        self.walk(p, q, None, Some(&mut axes));
        axes.iter()
            .filter_map(|a| a.origin.map(|o| (a.axis, o)))
            .collect()
    }

    /// The base, each joint's origin (on its rotation axis) and the TCP.
    fn linkage(&self, p: &[f64], q: &[f64]) -> Vec<Vector3<f64>> {
        if p.len() != self.specs.len() || q.len() != self.joint_count() {
            return Vec::new();
        }
        let mut axes = Vec::with_capacity(self.joint_count());
        let tcp = self.walk(p, q, None, Some(&mut axes));
        let b = &self.nominal_base;
        let mut points = vec![Vector3::new(b[0] + p[0], b[1] + p[1], b[2] + p[2])];
        points.extend(axes.iter().filter_map(|a| a.origin));
        points.push(tcp);
        points
    }

    fn position(&self, p: &[f64], obs: &Observation) -> Vector3<f64> {
        if p.len() != self.specs.len() {
            return Vector3::repeat(f64::NAN);
        }
        self.walk(p, &obs.joints, None, None)
    }

    fn position_jacobian(
        &self,
        p: &[f64],
        obs: &Observation,
        columns: &[usize],
    ) -> (Vector3<f64>, Matrix3xX<f64>) {
        let mut jac = Matrix3xX::zeros(columns.len());
        if p.len() != self.specs.len() {
            jac.fill(f64::NAN);
            return (Vector3::repeat(f64::NAN), jac);
        }
        let mut axes = Vec::with_capacity(self.specs.len());
        let r = self.walk(p, &obs.joints, Some(&mut axes), None);
        for (k, &c) in columns.iter().enumerate() {
            let v = axes
                .get(c)
                .map(|a| a.effect(&r))
                .unwrap_or_else(|| Vector3::repeat(f64::NAN));
            jac.set_column(k, &v);
        }
        (r, jac)
    }

    fn joint_jacobian(&self, p: &[f64], obs: &Observation) -> Matrix3xX<f64> {
        let n = self.joint_count();
        let mut jac = Matrix3xX::zeros(n);
        if p.len() != self.specs.len() {
            jac.fill(f64::NAN);
            return jac;
        }
        let mut axes = Vec::with_capacity(n);
        let r = self.walk(p, &obs.joints, None, Some(&mut axes));
        for (k, a) in axes.iter().enumerate() {
            jac.set_column(k, &a.effect(&r));
        }
        jac
    }

    fn encoder_noise(&self) -> Vec<f64> {
        let n = self.joint_count();
        if self.desc.encoder_noise_deg.len() == n {
            self.desc
                .encoder_noise_deg
                .iter()
                .map(|d| d.to_radians())
                .collect()
        } else {
            vec![0.0; n]
        }
    }
}

fn table(rows: &[[f64; 4]]) -> Vec<MdhJoint> {
    rows.iter()
        .map(|r| MdhJoint {
            a_mm: r[0],
            alpha_deg: r[1],
            d_mm: r[2],
            theta_deg: r[3],
            beta: None,
        })
        .collect()
}

/// Universal Robots UR5 (CB series). Nominal values: Universal Robots, "DH parameters for
/// calculations of kinematics and dynamics" (support article; standard DH d1 = 89.159,
/// a2 = -425, a3 = -392.25, d4 = 109.15, d5 = 94.65, d6 = 82.3 mm, alpha1 = alpha4 = 90,
/// alpha5 = -90 deg), rewritten in Craig's modified form (row k takes a_{k-1}, alpha_{k-1}).
///
/// The tool point is the 1.5 inch SMR of the public Jacobi campaign (`shared/data/ur5-jacobi`):
/// 31.0 mm along the flange axis, found by registering the published target positions
/// against this table's forward kinematics of the commanded joints (residual 0.01 mm RMS over
/// 1000 poses). Another tool: a robot file, or let `tool.*` (free) absorb it.
pub fn ur5_description() -> RobotDescription {
    RobotDescription {
        name: "ur5".into(),
        source: "Universal Robots DH parameters (UR5, CB3), in modified DH; tool: SMR of the \
                 Jacobi 2025 UR5 campaign"
            .into(),
        joints: table(&[
            [0.0, 0.0, 89.159, 0.0],
            [0.0, 90.0, 0.0, 0.0],
            [-425.0, 0.0, 0.0, 0.0],
            [-392.25, 0.0, 109.15, 0.0],
            [0.0, 90.0, 94.65, 0.0],
            [0.0, -90.0, 82.3, 0.0],
        ]),
        base: [0.0; 6],
        tool_mm: [0.0, 0.0, 31.0],
        joint_names: vec![],
        encoder_noise_deg: vec![],
        fixed: vec![],
        free: vec![],
        gravity: None,
        payload_com_mm: None,
    }
}

/// Universal Robots UR10 (CB series). Nominal values: Universal Robots, "DH parameters for
/// calculations of kinematics and dynamics" (standard DH d1 = 127.3, a2 = -612,
/// a3 = -572.3, d4 = 163.941, d5 = 115.7, d6 = 92.2 mm), in modified DH.
///
/// The tool point is the Leica T-Mac of the public Landgraf campaign
/// (`shared/data/ur10-landgraf`), see [`UR10_LANDGRAF_TOOL_MM`].
pub fn ur10_description() -> RobotDescription {
    RobotDescription {
        name: "ur10".into(),
        source: "Universal Robots DH parameters (UR10, CB3), in modified DH; tool: T-Mac of the \
                 Landgraf 2021 UR10 campaign"
            .into(),
        joints: table(&[
            [0.0, 0.0, 127.3, 0.0],
            [0.0, 90.0, 0.0, 0.0],
            [-612.0, 0.0, 0.0, 0.0],
            [-572.3, 0.0, 163.941, 0.0],
            [0.0, 90.0, 115.7, 0.0],
            [0.0, -90.0, 92.2, 0.0],
        ]),
        base: [0.0; 6],
        tool_mm: UR10_LANDGRAF_TOOL_MM,
        joint_names: vec![],
        encoder_noise_deg: vec![],
        fixed: vec![],
        free: vec![],
        gravity: None,
        payload_com_mm: None,
    }
}

/// The measured point of the Landgraf campaign in the UR10 flange frame, mm: the T-Mac's
/// origin as found by the joint least-squares registration (tracker frame to base frame and
/// tool point) against the nominal UR10: (-0.14, 0.30, 92.82) mm on series C, (-0.05, 0.55,
/// 93.18) on series A. (The `Trafo_TM_F` files say 109 mm for the T-Mac frame, which
/// the `Goal` columns use; the tracked point itself sits nearer the flange.)
pub const UR10_LANDGRAF_TOOL_MM: [f64; 3] = [0.0, 0.0, 93.0];

/// Barrett WAM, 7 joints. Nominal values: Barrett Technology, "WAM Arm Kinematics"
/// (standard DH, a3 = 45, a4 = -45 mm, d3 = 550, d5 = 300, d7 = 60 mm, alternating twists
/// of -90 / +90 deg), in modified DH.
///
/// The tool point is the SMR of the public Jacobi WAM campaign (`shared/data/wam-jacobi`):
/// 44.0 mm along the last axis, found by registering the published targets against this
/// table (residual 0.0005 mm RMS over 216 poses).
pub fn wam_description() -> RobotDescription {
    RobotDescription {
        name: "wam".into(),
        source: "Barrett WAM kinematics (standard DH), in modified DH; tool: SMR of the Jacobi \
                 2025 WAM campaign"
            .into(),
        joints: table(&[
            [0.0, 0.0, 0.0, 0.0],
            [0.0, -90.0, 0.0, 0.0],
            [0.0, 90.0, 550.0, 0.0],
            [45.0, -90.0, 0.0, 0.0],
            [-45.0, 90.0, 300.0, 0.0],
            [0.0, -90.0, 0.0, 0.0],
            [0.0, 90.0, 60.0, 0.0],
        ]),
        base: [0.0; 6],
        tool_mm: [0.0, 0.0, 44.0],
        joint_names: vec![],
        encoder_noise_deg: vec![],
        fixed: vec![],
        free: vec![],
        gravity: None,
        payload_com_mm: None,
    }
}

/// The built-in robot of that name (`ur5`, `ur10`, `wam`).
pub fn builtin(name: &str) -> Option<MdhModel> {
    let desc = match name {
        "ur5" => ur5_description(),
        "ur10" => ur10_description(),
        "wam" => wam_description(),
        _ => return None,
    };
    // The built-in tables are valid by construction; a failure would be a bug caught by the
    // tests, so it maps to "unknown" rather than a panic.
    MdhModel::new(desc).ok()
}

/// Names accepted by [`builtin`].
pub const BUILTIN_ROBOTS: &[&str] = &["ur5", "ur10", "wam"];

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn turning_in_place_equals_multiplying_by_the_elementary_rotation() {
        let start = elementary(0, 0.3) * elementary(1, -1.1) * elementary(2, 2.0);
        for axis in 0..3 {
            for angle in [0.0, 0.7, -2.9, 1e-9] {
                let mut turned = start;
                turn(&mut turned, axis, angle);
                assert_relative_eq!(turned, start * elementary(axis, angle), epsilon = 1e-15);
            }
        }
    }
}
