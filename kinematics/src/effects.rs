//! The library of effects a kinematic model may lack, and the model that adds them.
//!
//! Each effect is a model extension with its own parameters and the campaign columns it
//! needs. They act in two places:
//! - on the joints before the kinematic chain (`q_eff = q + G(q, obs) p_e`, linear in the
//!   effect parameters): gravity and payload compliance, transmission error, encoder gain
//!   error, backlash;
//! - on the position after it: drift of the measurement frame (`+ v t`) and thermal expansion
//!   (`+ alpha (T - T0) r`);
//! - `parallelogram` replaces the serial model of the PARAGRIP arm by the hybrid one
//!   (the four-bar closure) and adds `dl2`, `dl3`, `dxaxis`.
//!
//! The Jacobians follow by the chain rule from the base model's parameter and joint
//! Jacobians, so any base model (PARAGRIP, serial chains) can carry any effect whose columns
//! exist.

use nalgebra::{Matrix3xX, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::{Model, Observation};
use crate::params::{ParamSpec, Unit};

mod torques;
pub use torques::{
    gravity_of, gravity_shapes, gravity_torque_shapes, gravity_torque_terms, msa_sag,
    unit_direction, GravityShapes,
};

/// Standard gravity, m/s^2.
const G: f64 = 9.80665;

/// One effect with its configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Sag under self-weight: the stiffness model's TCP sag of the pose (thesis 5.5) times an
    /// identified scale, plus identified drive compliances. For the parallelogram with rigid
    /// links the potential energy is a sin(q1) + b sin(q4), so the drive torques are
    /// proportional to cos(q1) and cos(q4); those parameters are the deflections of drives 1
    /// and 4 at a horizontal link.
    Gravity,
    /// Joint deflection under a payload m at the TCP: torques m g l1 cos(q1) and
    /// m g lk cos(q4), times the drive compliances (the parameters).
    Payload,
    /// The four-bar closure (serial model -> hybrid model).
    Parallelogram,
    /// Periodic transmission error of one joint: sum over the orders h of
    /// a_h cos(h q) + b_h sin(h q).
    Transmission { joint: usize, orders: Vec<u32> },
    /// Encoder gain error: s q.
    Scale { joint: usize },
    /// Backlash: the link stops b/2 short of the reading on the side it came from, i.e.
    /// -b/2 times the sign of the last motion (`dir_*`); b > 0 for the play of a gear.
    Backlash { joint: usize },
    /// The measurement frame moving linearly with time: v t.
    Drift,
    /// Lengths changing with temperature: alpha (T - T0) r.
    Thermal { t0_c: f64 },
    /// Joint compliance times gravity torque, for serial chains: joint k deflects by
    /// c_k tau_k(q), with tau_k the gravity torque about axis k of unit masses (1 kg) at the
    /// downstream joints and the TCP, gravity along the robot file's `gravity` (default -z). The link masses are
    /// unknown, so c_k absorbs them: it is the deflection per N m of that lumped torque.
    JointGravity,
    /// Joint compliance under the chain's own gravity torques with the masses unknown: joint
    /// k deflects by sum_j a_kj tau_kj(q), where tau_kj is the gravity torque about axis k of
    /// a 1 kg mass at point j downstream (each later joint origin and the TCP) and a_kj =
    /// c_k m_j the product of the joint's compliance and that point's mass, identified. A
    /// vertical axis feels no torque and points on one spot give one column: the
    /// identification's rank analysis fixes those parameters.
    JointGravityMasses,
    /// Joint deflection under a payload m at the TCP, for serial chains: joint k deflects by
    /// c_k m tau_k(q), with tau_k the gravity torque about axis k of 1 kg at the TCP (nominal
    /// geometry, gravity as in [`Effect::JointGravity`]) and c_k the joint's compliance, the
    /// parameter. Unlike `joint_gravity`, whose c_k carries the unknown link masses, the mass
    /// here is the campaign's `payload_kg`, so c_k is the joint's own compliance, as far as
    /// the payload's centre of mass is at the TCP: one 100 mm out along the tool still fits to
    /// the noise but biases the wrist's c_k (docs/real-robots.md).
    JointPayload,
}

/// How an effect is written in files and JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectSpec {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orders: Option<Vec<u32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t0_c: Option<f64>,
}

impl Effect {
    /// The effect's name in the library (`transmission_phi1`, `drift`, ...).
    pub fn name(&self, joints: &[String]) -> String {
        let j = |k: &usize| {
            joints
                .get(*k)
                .cloned()
                .unwrap_or_else(|| format!("q{}", k + 1))
        };
        match self {
            Effect::Gravity => "gravity".into(),
            Effect::Payload => "payload".into(),
            Effect::Parallelogram => "parallelogram".into(),
            Effect::Transmission { joint, .. } => format!("transmission_{}", j(joint)),
            Effect::Scale { joint } => format!("scale_{}", j(joint)),
            Effect::Backlash { joint } => format!("backlash_{}", j(joint)),
            Effect::Drift => "drift".into(),
            Effect::Thermal { .. } => "thermal".into(),
            Effect::JointGravity => "joint_gravity".into(),
            Effect::JointGravityMasses => "joint_gravity_masses".into(),
            Effect::JointPayload => "joint_payload".into(),
        }
    }

    pub fn spec(&self, joints: &[String]) -> EffectSpec {
        EffectSpec {
            name: self.name(joints),
            orders: match self {
                Effect::Transmission { orders, .. } => Some(orders.clone()),
                _ => None,
            },
            t0_c: match self {
                Effect::Thermal { t0_c } => Some(*t0_c),
                _ => None,
            },
        }
    }

    /// Parses a spec against the base model's joint names.
    pub fn from_spec(spec: &EffectSpec, joints: &[String]) -> Result<Effect, String> {
        let joint_of = |prefix: &str| -> Result<usize, String> {
            let j = &spec.name[prefix.len()..];
            joints.iter().position(|x| x == j).ok_or_else(|| {
                format!(
                    "effect {}: no joint '{j}' in this model (joints: {})",
                    spec.name,
                    joints.join(", ")
                )
            })
        };
        let n = spec.name.as_str();
        Ok(match n {
            "gravity" => Effect::Gravity,
            "payload" => Effect::Payload,
            "parallelogram" => Effect::Parallelogram,
            "drift" => Effect::Drift,
            "joint_gravity" => Effect::JointGravity,
            "joint_gravity_masses" => Effect::JointGravityMasses,
            "joint_payload" => Effect::JointPayload,
            "thermal" => Effect::Thermal {
                t0_c: spec.t0_c.unwrap_or(20.0),
            },
            _ if n.starts_with("transmission_") => {
                let joint = joint_of("transmission_")?;
                let orders = spec.orders.clone().unwrap_or_else(|| vec![1]);
                if orders.is_empty() || orders.iter().any(|h| !(1..=8).contains(h)) {
                    return Err(format!("effect {n}: harmonic orders must be 1 to 8"));
                }
                Effect::Transmission { joint, orders }
            }
            _ if n.starts_with("scale_") => Effect::Scale {
                joint: joint_of("scale_")?,
            },
            _ if n.starts_with("backlash_") => Effect::Backlash {
                joint: joint_of("backlash_")?,
            },
            _ => return Err(format!("unknown effect '{n}'")),
        })
    }

    /// Parameters of the effect (names prefixed by the effect name).
    pub fn parameters(&self, joints: &[String]) -> Vec<ParamSpec> {
        let name = self.name(joints);
        let p = |suffix: &str, unit: Unit, typical: f64, d: &str| {
            ParamSpec::new(&format!("{name}.{suffix}"), unit, typical, d)
        };
        match self {
            Effect::Gravity => vec![
                p(
                    "scale",
                    Unit::One,
                    0.3,
                    "scale of the stiffness model's self-weight sag (1: as modelled)",
                ),
                p(
                    "k_phi1",
                    Unit::Deg,
                    0.05,
                    "drive-1 deflection under self-weight, link 1 horizontal",
                ),
                p(
                    "k_phi4",
                    Unit::Deg,
                    0.05,
                    "drive-4 deflection under self-weight, link 4 horizontal",
                ),
            ],
            Effect::Payload => vec![
                p("c_phi1", Unit::DegPerKnm, 5.0, "compliance of drive 1"),
                p("c_phi4", Unit::DegPerKnm, 5.0, "compliance of drive 4"),
            ],
            Effect::Parallelogram => vec![],
            Effect::Transmission { orders, .. } => orders
                .iter()
                .flat_map(|h| {
                    [
                        p(
                            &format!("a{h}"),
                            Unit::Deg,
                            0.02,
                            "cosine amplitude of the transmission error",
                        ),
                        p(
                            &format!("b{h}"),
                            Unit::Deg,
                            0.02,
                            "sine amplitude of the transmission error",
                        ),
                    ]
                })
                .collect(),
            Effect::Scale { .. } => vec![p("s", Unit::One, 1e-4, "encoder gain error")],
            Effect::Backlash { .. } => vec![p(
                "b",
                Unit::Deg,
                0.02,
                "backlash (full width; > 0: the link lags its motion)",
            )],
            Effect::Drift => vec![
                p(
                    "vx",
                    Unit::MmPerH,
                    0.02,
                    "drift of the measurement frame in x",
                ),
                p(
                    "vy",
                    Unit::MmPerH,
                    0.02,
                    "drift of the measurement frame in y",
                ),
                p(
                    "vz",
                    Unit::MmPerH,
                    0.02,
                    "drift of the measurement frame in z",
                ),
            ],
            Effect::Thermal { .. } => vec![p(
                "alpha",
                Unit::PpmPerK,
                12.0,
                "thermal expansion of the arm",
            )],
            Effect::JointGravity => joints
                .iter()
                .map(|j| {
                    p(
                        &format!("c_{j}"),
                        Unit::DegPerKnm,
                        2.0,
                        "deflection per N m of the unit-mass gravity torque about this joint",
                    )
                })
                .collect(),
            Effect::JointGravityMasses => {
                let point = |j: usize| {
                    joints
                        .get(j)
                        .map(|n| format!("at_{n}"))
                        .unwrap_or_else(|| "at_tcp".into())
                };
                let mut out = Vec::new();
                for (k, jk) in joints.iter().enumerate() {
                    for j in k + 1..=joints.len() {
                        out.push(p(
                            &format!("a_{jk}_{}", point(j)),
                            Unit::DegPerKnm,
                            2.0,
                            "deflection of this joint per N m of gravity torque of a 1 kg mass at that point, times the point's mass",
                        ));
                    }
                }
                out
            }
            Effect::JointPayload => joints
                .iter()
                .map(|j| {
                    p(
                        &format!("c_{j}"),
                        Unit::DegPerKnm,
                        0.5,
                        "compliance of this joint under the payload's gravity torque",
                    )
                })
                .collect(),
        }
    }

    /// Whether the model with `self` already holds `other`: each of `other`'s joint shifts
    /// is one of `self`'s (a transmission error of the same joint with fewer orders, the
    /// lumped self-weight in the per-point one), so adding it beside `self` changes nothing.
    pub fn contains(&self, other: &Effect) -> bool {
        match (self, other) {
            (Effect::JointGravityMasses, Effect::JointGravity) => true,
            (
                Effect::Transmission { joint, orders },
                Effect::Transmission {
                    joint: j,
                    orders: o,
                },
            ) => joint == j && o.iter().all(|h| orders.contains(h)),
            _ => self == other,
        }
    }

    /// Whether the effect is one for the base model named `base`; the reason when not. The
    /// torque models of `gravity` and `payload` are the PARAGRIP arm's, `joint_gravity*` a
    /// serial chain's, and `parallelogram` stands for the closure only the serial model of
    /// the arm lacks.
    pub fn fits_model(&self, base: &str) -> Result<(), String> {
        let paragrip = base == "serial" || base == "hybrid";
        match self {
            Effect::Gravity if !paragrip => {
                Err("PARAGRIP-specific torque model (serial chains: joint_gravity)".into())
            }
            Effect::JointGravity | Effect::JointGravityMasses if paragrip => {
                Err("for serial chains (the PARAGRIP arm has gravity)".into())
            }
            Effect::JointPayload if paragrip => {
                Err("for serial chains (the PARAGRIP arm has payload)".into())
            }
            Effect::Payload if !paragrip => {
                Err("PARAGRIP-specific torque model (serial chains: joint_payload)".into())
            }
            Effect::Parallelogram if base != "serial" => {
                Err("only for the serial model (the hybrid model has the closure)".into())
            }
            _ => Ok(()),
        }
    }

    /// The column the effect reads (`payload_kg`, `t_s`, `temp_c`, `dir_<joint>`) and that
    /// column's value in one observation; `None` for effects that read only the joints.
    fn column(&self, joints: &[String]) -> Option<(String, ColumnOf)> {
        match self {
            Effect::Payload | Effect::JointPayload => Some((
                "payload_kg".into(),
                Box::new(|o: &Observation| o.payload_kg),
            )),
            Effect::Drift => Some(("t_s".into(), Box::new(|o: &Observation| o.t_s))),
            Effect::Thermal { .. } => Some(("temp_c".into(), Box::new(|o: &Observation| o.temp_c))),
            Effect::Backlash { joint } => {
                let k = *joint;
                Some((
                    format!("dir_{}", joints.get(k).map_or("?", String::as_str)),
                    Box::new(move |o: &Observation| o.dir.get(k).cloned().flatten().map(f64::from)),
                ))
            }
            _ => None,
        }
    }

    /// The column the effect reads, when some of `samples` lack it, with how many and the
    /// first: a calibration with the effect then makes no correction for it there (no
    /// payload, no time since the start, the reference temperature, no backlash), which a
    /// user must be told of. E.g. `payload_kg (empty in 15 of 150 rows, the first pose P003
    /// cycle 1)`, or just `payload_kg` when no row has it.
    pub fn missing_column(
        &self,
        joints: &[String],
        samples: &[crate::accuracy::Sample],
    ) -> Option<String> {
        let (name, value) = self.column(joints)?;
        let blank: Vec<&crate::accuracy::Sample> =
            samples.iter().filter(|s| value(&s.obs).is_none()).collect();
        match blank.first() {
            None => None,
            Some(_) if blank.len() == samples.len() => Some(name),
            Some(first) => Some(format!(
                "{name} (empty in {} of {} rows, the first pose {} cycle {})",
                blank.len(),
                samples.len(),
                first.pose,
                first.cycle
            )),
        }
    }

    /// Whether the campaign has what the effect needs; the reason when not.
    pub fn applicable(
        &self,
        base: &str,
        samples: &[crate::accuracy::Sample],
    ) -> Result<(), String> {
        self.fits_model(base)?;
        // No joint names here: the backlash reason names the column generically.
        let joints: Vec<String> = Vec::new();
        let Some((name, value)) = self.column(&joints) else {
            return Ok(());
        };
        if let Some(missing) = self.missing_column(&joints, samples) {
            return Err(if missing == name {
                match self {
                    Effect::Backlash { .. } => "no dir column for this joint".into(),
                    _ => format!("no {name} column"),
                }
            } else {
                let what = match self {
                    Effect::Backlash { .. } => missing.replacen("dir_?", "the dir column", 1),
                    _ => missing,
                };
                format!("{what}: give every row a value")
            });
        }
        let v: Vec<f64> = samples.iter().filter_map(|s| value(&s.obs)).collect();
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        match self {
            Effect::Backlash { .. } if hi <= lo => {
                Err("the approach direction never changes".into())
            }
            Effect::Thermal { .. } if hi - lo < 0.1 => {
                Err("temp_c varies by less than 0.1 K".into())
            }
            _ if hi <= lo => Err(format!("{name} does not vary")),
            _ => Ok(()),
        }
    }

    /// The joints (indices) this effect shifts: its rows of G that can be nonzero.
    pub fn joints_moved(&self, nj: usize) -> Vec<usize> {
        match self {
            Effect::Gravity | Effect::Payload if nj >= 3 => vec![1, 2],
            Effect::Transmission { joint, .. }
            | Effect::Scale { joint }
            | Effect::Backlash { joint } => vec![*joint],
            Effect::JointGravity | Effect::JointGravityMasses | Effect::JointPayload => {
                (0..nj).collect()
            }
            _ => Vec::new(),
        }
    }

    /// Joint correction G(q, obs) p: the matrix G (a row per joint, a column per effect
    /// parameter), or `None` when the effect does not act on joints.
    ///
    /// `torques` are [`gravity_shapes`] at the observation's joints, needed by the joint
    /// gravity and payload effects only (computed once per pose by [`Augmented`]).
    fn joint_rows(
        &self,
        torques: Option<&GravityShapes>,
        obs: &Observation,
        nj: usize,
    ) -> Option<JointMap> {
        let q = &obs.joints;
        if let Effect::JointGravity = self {
            let tau = &torques?.terms;
            if tau.len() != nj {
                return None;
            }
            let mut g = JointMap::zeros(nj, nj);
            for (k, t) in tau.iter().enumerate() {
                *g.at(k, k) = t.iter().sum();
            }
            return Some(g);
        }
        if let Effect::JointPayload = self {
            let tau = &torques?.payload;
            if tau.len() != nj {
                return None;
            }
            let m = obs.payload_kg.unwrap_or(0.0);
            let mut g = JointMap::zeros(nj, nj);
            for (k, t) in tau.iter().enumerate() {
                *g.at(k, k) = m * t;
            }
            return Some(g);
        }
        if let Effect::JointGravityMasses = self {
            let tau = &torques?.terms;
            if tau.len() != nj {
                return None;
            }
            let np: usize = tau.iter().map(Vec::len).sum();
            let mut g = JointMap::zeros(nj, np);
            let mut c = 0;
            for (k, terms) in tau.iter().enumerate() {
                for t in terms {
                    *g.at(k, c) = *t;
                    c += 1;
                }
            }
            return Some(g);
        }
        let np = match self {
            Effect::Gravity => 3,
            Effect::Payload => 2,
            Effect::Transmission { orders, .. } => 2 * orders.len(),
            Effect::Scale { .. } | Effect::Backlash { .. } => 1,
            _ => return None,
        };
        let mut g = JointMap::zeros(nj, np);
        match self {
            Effect::Gravity if nj >= 3 => {
                *g.at(1, 1) = q[1].cos();
                *g.at(2, 2) = q[2].cos();
            }
            Effect::Payload if nj >= 3 => {
                let m = obs.payload_kg.unwrap_or(0.0);
                *g.at(1, 0) = m * G * crate::paragrip::L1 * q[1].cos();
                *g.at(2, 1) = m * G * crate::paragrip::LK * q[2].cos();
            }
            Effect::Transmission { joint, orders } => {
                for (k, h) in orders.iter().enumerate() {
                    let (sn, cs) = (*h as f64 * q[*joint]).sin_cos();
                    *g.at(*joint, 2 * k) = cs;
                    *g.at(*joint, 2 * k + 1) = sn;
                }
            }
            Effect::Scale { joint } => *g.at(*joint, 0) = q[*joint],
            // The link stops b/2 short of the reading on the side it came from: b > 0 is a
            // gear's play, whose link lags its motor (an outside check's b = 0.02 deg had
            // come back as -0.020 when the sign was the other way).
            Effect::Backlash { joint } => {
                *g.at(*joint, 0) =
                    -0.5 * obs.dir.get(*joint).cloned().flatten().unwrap_or(0) as f64;
            }
            _ => {}
        }
        Some(g)
    }

    /// d(G p)/dq for the joint Jacobian (diagonal terms only: every joint effect here depends
    /// on its own joint).
    fn joint_rate(&self, obs: &Observation, p: &[f64], nj: usize) -> Vec<f64> {
        let q = &obs.joints;
        let mut d = vec![0.0; nj];
        match self {
            Effect::Gravity if nj >= 3 => {
                d[1] = -p[1] * q[1].sin();
                d[2] = -p[2] * q[2].sin();
            }
            Effect::Payload if nj >= 3 => {
                let m = obs.payload_kg.unwrap_or(0.0);
                d[1] = -p[0] * m * G * crate::paragrip::L1 * q[1].sin();
                d[2] = -p[1] * m * G * crate::paragrip::LK * q[2].sin();
            }
            Effect::Transmission { joint, orders } => {
                for (k, h) in orders.iter().enumerate() {
                    let h = *h as f64;
                    let x = h * q[*joint];
                    d[*joint] += h * (-p[2 * k] * x.sin() + p[2 * k + 1] * x.cos());
                }
            }
            Effect::Scale { joint } => d[*joint] = p[0],
            _ => {}
        }
        d
    }
}

/// How an effect's column is read from one observation ([`Effect::column`]).
type ColumnOf = Box<dyn Fn(&Observation) -> Option<f64>>;

/// The matrix G(q, obs) of an effect acting on the joints: row j, column c is the shift of
/// joint j per unit of the effect's parameter c.
struct JointMap {
    columns: usize,
    g: Vec<f64>,
}

impl JointMap {
    fn zeros(rows: usize, columns: usize) -> JointMap {
        JointMap {
            columns,
            g: vec![0.0; rows * columns],
        }
    }

    fn at(&mut self, row: usize, column: usize) -> &mut f64 {
        &mut self.g[row * self.columns + column]
    }

    fn get(&self, row: usize, column: usize) -> f64 {
        self.g[row * self.columns + column]
    }

    /// The joint shifts G p.
    fn rows(&self) -> impl Iterator<Item = &[f64]> {
        self.g.chunks(self.columns.max(1))
    }
}

/// A base model with effects. Parameters: the base model's, then each effect's in order.
pub struct Augmented {
    /// The model named by the user (serial, hybrid, ur5, ...).
    declared: String,
    /// The kinematic model the effects extend (the hybrid model when `parallelogram` is on).
    base: Box<dyn Model>,
    effects: Vec<Effect>,
    specs: Vec<ParamSpec>,
    /// Offset of each effect's parameters in the full vector.
    offsets: Vec<usize>,
    joints: Vec<String>,
    /// The user's base model when it is not a built-in one (a robot from a file), so that
    /// [`Augmented::rebuild`] can add other effects to the same base.
    declared_model: Option<Box<dyn Model>>,
    /// [`Augmented::gravity_torques`] per pose (joint readings' bits).
    torque_cache: std::sync::Mutex<TorqueCache>,
    /// Gravity's direction for the joint gravity effects in place of the base model's
    /// ([`gravity_of`]): the diagnosis tries other mounts with it ([`Augmented::with_gravity`]).
    gravity: Option<Vector3<f64>>,
}

type TorqueCache = std::collections::HashMap<Vec<u64>, std::sync::Arc<GravityShapes>>;

impl Augmented {
    /// Builds `declared` (a model name) extended by `effects`.
    pub fn new(declared: &str, effects: Vec<Effect>) -> Result<Augmented, String> {
        let has_parallelogram = effects.contains(&Effect::Parallelogram);
        let base_name = if has_parallelogram {
            if declared != "serial" {
                return Err("the parallelogram effect applies to the serial model only".into());
            }
            "hybrid"
        } else {
            declared
        };
        let base = crate::model_by_name(base_name)
            .ok_or_else(|| format!("unknown model '{base_name}'"))?;
        Self::with_base(declared, base, effects)
    }

    /// `base` (any model, a robot read from a file included) extended by `effects`; the
    /// parallelogram effect turns the serial PARAGRIP model into the hybrid one as in
    /// [`Augmented::new`].
    pub fn new_on(base: &dyn Model, effects: Vec<Effect>) -> Result<Augmented, String> {
        if effects.contains(&Effect::Parallelogram) {
            return Self::new(base.name(), effects);
        }
        let own = match base.boxed_clone() {
            Some(m) => m,
            None => crate::model_by_name(base.name())
                .ok_or_else(|| format!("unknown model '{}'", base.name()))?,
        };
        let mut out = Self::with_base(base.name(), own, effects)?;
        out.declared_model = base.boxed_clone();
        Ok(out)
    }

    /// The same declared base model with other effects (and the same gravity).
    pub fn rebuild(&self, effects: Vec<Effect>) -> Result<Augmented, String> {
        let mut out = match &self.declared_model {
            Some(m) => Self::new_on(m.as_ref(), effects),
            None => Self::new(&self.declared, effects),
        }?;
        out.gravity = self.gravity;
        Ok(out)
    }

    /// The joint gravity effects with gravity along `direction` (measurement frame, any
    /// length) instead of the robot description's; a zero or non-finite direction is
    /// refused.
    pub fn with_gravity(mut self, direction: Vector3<f64>) -> Result<Augmented, String> {
        let g = unit_direction(direction)
            .ok_or_else(|| format!("gravity {direction:?} is not a direction"))?;
        self.gravity = Some(g);
        self.torque_cache = Default::default();
        Ok(self)
    }

    /// The direction of gravity the joint gravity effects use (unit, measurement frame).
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
            .unwrap_or_else(|| gravity_of(self.base.as_ref()))
    }

    /// As [`Augmented::new`] with an explicit base model object.
    pub fn with_base(
        declared: &str,
        base: Box<dyn Model>,
        effects: Vec<Effect>,
    ) -> Result<Augmented, String> {
        let joints = base.joint_names();
        let mut specs: Vec<ParamSpec> = base.parameters().to_vec();
        let mut offsets = Vec::new();
        let mut names = std::collections::HashSet::new();
        for e in &effects {
            if !names.insert(e.name(&joints)) {
                return Err(format!("effect {} given twice", e.name(&joints)));
            }
            if let Effect::Transmission { joint, .. }
            | Effect::Scale { joint }
            | Effect::Backlash { joint } = e
            {
                if *joint >= joints.len() {
                    return Err(format!(
                        "effect on joint {} of a {}-joint model",
                        joint + 1,
                        joints.len()
                    ));
                }
            }
            offsets.push(specs.len());
            specs.extend(e.parameters(&joints));
        }
        Ok(Augmented {
            declared: declared.to_string(),
            base,
            effects,
            specs,
            offsets,
            joints,
            declared_model: None,
            torque_cache: Default::default(),
            gravity: None,
        })
    }

    pub fn effects(&self) -> &[Effect] {
        &self.effects
    }

    pub fn base(&self) -> &dyn Model {
        self.base.as_ref()
    }

    pub fn base_parameter_count(&self) -> usize {
        self.base.parameters().len()
    }

    pub fn effect_specs(&self) -> Vec<EffectSpec> {
        self.effects.iter().map(|e| e.spec(&self.joints)).collect()
    }

    fn effect_params<'a>(&self, p: &'a [f64], k: usize) -> &'a [f64] {
        let start = self.offsets[k];
        let end = self.offsets.get(k + 1).cloned().unwrap_or(p.len());
        &p[start..end]
    }

    /// Effective joints and the per-effect joint rows.
    fn effective_obs<'o>(
        &self,
        p: &[f64],
        obs: &'o Observation,
    ) -> std::borrow::Cow<'o, Observation> {
        self.effective_obs_with(p, obs, &self.all_joint_rows(obs))
    }

    /// Each effect's joint rows G(q, obs) at one observation ([`Effect::joint_rows`]),
    /// computed once per evaluation: the gravity shapes cost a chain walk each.
    fn all_joint_rows(&self, obs: &Observation) -> Vec<Option<JointMap>> {
        let nj = obs.joints.len();
        let torques = self.gravity_torques(&obs.joints);
        self.effects
            .iter()
            .map(|e| e.joint_rows(torques.as_deref(), obs, nj))
            .collect()
    }

    /// [`gravity_shapes`] of the base model at joints `q`, when a joint gravity effect
    /// is in the model. They depend on the joints alone (nominal geometry), and a fit
    /// evaluates every pose dozens of times: each model keeps them per pose.
    fn gravity_torques(&self, q: &[f64]) -> Option<std::sync::Arc<GravityShapes>> {
        use std::sync::Arc;
        if !self.effects.iter().any(|e| {
            matches!(
                e,
                Effect::JointGravity | Effect::JointGravityMasses | Effect::JointPayload
            )
        }) {
            return None;
        }
        let key: Vec<u64> = q.iter().map(|x| x.to_bits()).collect();
        if let Some(t) = self
            .torque_cache
            .lock()
            .ok()
            .and_then(|c| c.get(&key).cloned())
        {
            return Some(t);
        }
        let t = Arc::new(gravity_shapes(self.base.as_ref(), q, self.gravity()));
        if let Ok(mut c) = self.torque_cache.lock() {
            // Bounded: a model of a long-running server sees many poses.
            if c.len() > 200_000 {
                c.clear();
            }
            c.insert(key, t.clone());
        }
        Some(t)
    }

    fn effective_obs_with<'o>(
        &self,
        p: &[f64],
        obs: &'o Observation,
        maps: &[Option<JointMap>],
    ) -> std::borrow::Cow<'o, Observation> {
        if maps.iter().all(Option::is_none) {
            return std::borrow::Cow::Borrowed(obs);
        }
        let mut eff = obs.clone();
        for (k, map) in maps.iter().enumerate() {
            if let Some(map) = map {
                let pe = self.effect_params(p, k);
                for (j, row) in map.rows().enumerate() {
                    eff.joints[j] += row.iter().zip(pe).map(|(g, x)| g * x).sum::<f64>();
                }
            }
        }
        std::borrow::Cow::Owned(eff)
    }

    /// Factor (1 + alpha dT) and additive drift.
    fn position_terms(&self, p: &[f64], obs: &Observation) -> (f64, Vector3<f64>) {
        let mut scale = 1.0;
        let mut add = Vector3::zeros();
        for (k, e) in self.effects.iter().enumerate() {
            let pe = self.effect_params(p, k);
            match e {
                // The sag costs a structure solve the first time a pose is seen: skip it while
                // its scale is zero.
                Effect::Gravity if pe[0] != 0.0 => {
                    add += msa_sag(&obs.joints) * pe[0];
                }
                Effect::Drift => {
                    let t = obs.t_s.unwrap_or(0.0);
                    add += Vector3::new(pe[0], pe[1], pe[2]) * t;
                }
                Effect::Thermal { t0_c } => {
                    let dt = obs.temp_c.map(|t| t - t0_c).unwrap_or(0.0);
                    scale += pe[0] * dt;
                }
                _ => {}
            }
        }
        (scale, add)
    }
}

impl Model for Augmented {
    fn name(&self) -> &str {
        &self.declared
    }

    fn parameters(&self) -> &[ParamSpec] {
        &self.specs
    }

    fn joint_names(&self) -> Vec<String> {
        self.joints.clone()
    }

    fn position(&self, p: &[f64], obs: &Observation) -> Vector3<f64> {
        let nb = self.base_parameter_count();
        let eff = self.effective_obs(p, obs);
        let r = self.base.position(&p[..nb], &eff);
        let (scale, add) = self.position_terms(p, obs);
        r * scale + add
    }

    fn position_jacobian(
        &self,
        p: &[f64],
        obs: &Observation,
        columns: &[usize],
    ) -> (Vector3<f64>, Matrix3xX<f64>) {
        let nb = self.base_parameter_count();
        let nj = obs.joints.len();
        let joint_rows = self.all_joint_rows(obs);
        let eff = self.effective_obs_with(p, obs, &joint_rows);
        let base_cols: Vec<usize> = columns.iter().cloned().filter(|&c| c < nb).collect();
        let (r, jb) = self.base.position_jacobian(&p[..nb], &eff, &base_cols);
        let (scale, add) = self.position_terms(p, obs);
        let needs_jq = columns.iter().any(|&c| c >= nb);
        let jq = if needs_jq {
            self.base.joint_jacobian(&p[..nb], &eff)
        } else {
            Matrix3xX::zeros(nj)
        };
        let mut out = Matrix3xX::zeros(columns.len());
        let mut bi = 0;
        for (k, &c) in columns.iter().enumerate() {
            if c < nb {
                out.set_column(k, &(jb.column(bi) * scale));
                bi += 1;
                continue;
            }
            // Which effect and which of its parameters.
            let e_idx = self.offsets.iter().rposition(|&o| o <= c).unwrap_or(0);
            let local = c - self.offsets[e_idx];
            let e = &self.effects[e_idx];
            let col = match e {
                Effect::Gravity if local == 0 => msa_sag(&obs.joints),
                Effect::Drift => {
                    let mut v = Vector3::zeros();
                    v[local] = obs.t_s.unwrap_or(0.0);
                    v
                }
                Effect::Thermal { t0_c } => r * obs.temp_c.map(|t| t - t0_c).unwrap_or(0.0),
                _ => match &joint_rows[e_idx] {
                    Some(map) => {
                        let g: Vec<f64> = (0..nj).map(|j| map.get(j, local)).collect();
                        (&jq * nalgebra::DVector::from_vec(g)) * scale
                    }
                    None => Vector3::zeros(),
                },
            };
            out.set_column(k, &col);
        }
        (r * scale + add, out)
    }

    fn joint_jacobian(&self, p: &[f64], obs: &Observation) -> Matrix3xX<f64> {
        let nb = self.base_parameter_count();
        let nj = obs.joints.len();
        let eff = self.effective_obs(p, obs);
        let jq = self.base.joint_jacobian(&p[..nb], &eff);
        let mut rate = vec![1.0; nj];
        for (k, e) in self.effects.iter().enumerate() {
            let d = e.joint_rate(obs, self.effect_params(p, k), nj);
            for (r, x) in rate.iter_mut().zip(d) {
                *r += x;
            }
        }
        let (scale, _) = self.position_terms(p, obs);
        let mut out = jq;
        for (j, r) in rate.iter().enumerate() {
            out.column_mut(j).scale_mut(r * scale);
        }
        out
    }

    fn encoder_noise(&self) -> Vec<f64> {
        self.base.encoder_noise()
    }

    fn robot_description(&self) -> Option<&crate::mdh::RobotDescription> {
        self.base.robot_description()
    }

    fn nominal_inverse(&self, target: &Vector3<f64>) -> Option<Vec<f64>> {
        self.base.nominal_inverse(target)
    }
}

/// Maps parameter values by name from one registry to another (for warm starts: the
/// serial model's values into the hybrid one, a fit without an effect into one with it).
pub fn map_by_name(from_specs: &[ParamSpec], from: &[f64], to_specs: &[ParamSpec]) -> Vec<f64> {
    to_specs
        .iter()
        .map(|s| {
            from_specs
                .iter()
                .position(|f| f.name == s.name)
                .map(|i| from[i])
                .unwrap_or(0.0)
        })
        .collect()
}

/// The candidate effects for a base model: every library effect, transmission with one
/// harmonic order each (the selection adds orders one at a time).
pub fn library(base: &dyn Model) -> Vec<Effect> {
    let nj = base.joint_names().len();
    let mut out = vec![Effect::Gravity, Effect::Payload, Effect::Parallelogram];
    for j in 0..nj {
        for h in 1..=8 {
            out.push(Effect::Transmission {
                joint: j,
                orders: vec![h],
            });
        }
    }
    for j in 0..nj {
        out.push(Effect::Scale { joint: j });
    }
    for j in 0..nj {
        out.push(Effect::Backlash { joint: j });
    }
    out.push(Effect::Drift);
    out.push(Effect::Thermal { t0_c: 20.0 });
    out.push(Effect::JointGravity);
    out.push(Effect::JointGravityMasses);
    out.push(Effect::JointPayload);
    out
}
