//! The handling system: PARAGRIP arms on a frame holding one object at plane contact
//! surfaces (thesis section 3, Figure 3-2; section 6.2, Figures 6-5 to 6-7), its JSON form and
//! the built-in geometry.
//!
//! Frames: the global frame 0 of the handling system (z up, origin at the centre of the frame,
//! at the height of the arms' base frames); each arm's base frame 0A_i is placed by a
//! translation and a rotation about z (the arms stand upright on the frame); the object frame
//! Obj sits at the centre of the object box. Interface units are mm and deg.
//!
//! The grasp point vector b_i (eq. 6.1) is the TCP of arm i (the centre of its spherical wrist)
//! in the object frame: the contact point on the plane plus the wrist-joint offset l_WJ along
//! the outward normal. Its two surface coordinates (u, v) on the plane are the identified
//! parameters (eq. 6.2); the third component is fixed by the object dimensions and l_WJ.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::object::Pose;
use super::SelfcalError;
use crate::model::{Model, Observation};
use crate::paragrip::{nominal_inverse, HybridModel, SerialModel, Workspace};
use crate::params::ParameterSet;

/// Poses closer than this to the wrist singularity alpha_S = 0 are refused (deg).
pub const MIN_ALPHA_S_DEG: f64 = 5.0;

/// Standard deviation of the arm's absolute position accuracy per direction of 0A_i (mm),
/// thesis Table 6-2.
pub const ARM_SIGMA_NOMINAL_MM: [f64; 3] = [1.9927, 2.1669, 1.7519];
/// Table 6-2, serial kinematics model, level 2: the conservative choice of section 6.6.1.
pub const ARM_SIGMA_SERIAL_L2_MM: [f64; 3] = [0.3029, 0.2364, 0.1853];

/// An object pose in the global frame: position (mm) and Euler angles z, y', x'' (deg), so
/// that the rotation is Rz(a) Ry(b) Rx(c) (thesis 6.5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    pub position_mm: [f64; 3],
    #[serde(default)]
    pub euler_zyx_deg: [f64; 3],
}

/// One plane contact surface of the object, in the object frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSpec {
    pub name: String,
    /// A point of the plane (mm), the origin of its surface coordinates.
    pub point_mm: [f64; 3],
    /// Outward normal (normalised on reading).
    pub normal: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Box dimensions along the object axes x, y, z (mm); for drawing and for the checks
    /// that the planes lie on the box.
    pub size_mm: [f64; 3],
    pub planes: Vec<PlaneSpec>,
}

/// Where an arm stands on the frame: the origin of 0A_i in the global frame and the rotation
/// of 0A_i about the global z axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseSpec {
    pub position_mm: [f64; 3],
    pub yaw_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    pub label: String,
    /// `serial` or `hybrid` (the arm's calibrated kinematic model, section 4).
    pub model: String,
    pub base: BaseSpec,
    /// Calibrated parameter deviations of the model by name (deg, mm); absent ones are 0.
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// Name of the contact plane of the object this arm grasps.
    pub plane: String,
    /// Nominal grasp point: surface coordinates (u, v) on the plane (mm).
    pub grasp_mm: [f64; 2],
    /// Wrist-joint offset l_WJ: distance of the TCP from the contact surface (mm).
    pub wrist_offset_mm: f64,
}

/// Arm position accuracy per direction of 0A_i (mm, one standard deviation), Table 6-2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccuracySpec {
    pub nominal_mm: [f64; 3],
    pub calibrated_mm: [f64; 3],
}

impl Default for AccuracySpec {
    fn default() -> Self {
        AccuracySpec {
            nominal_mm: ARM_SIGMA_NOMINAL_MM,
            calibrated_mm: ARM_SIGMA_SERIAL_L2_MM,
        }
    }
}

/// The JSON description of a handling system (`paracal selfcal system` writes the built-in
/// one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    pub name: String,
    pub object: ObjectSpec,
    pub arms: Vec<ArmSpec>,
    /// The object's home pose in the global frame.
    pub home: PoseSpec,
    /// The reference poses for the object accuracy (thesis Figure 6-11).
    pub reference_poses: Vec<PoseSpec>,
    /// The manually chosen, evenly spread identification poses (thesis Figure 6-10).
    pub identification_poses: Vec<PoseSpec>,
    #[serde(default)]
    pub accuracy: AccuracySpec,
}

/// A contact plane with its surface axes, object frame, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub point: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
}

impl Plane {
    /// Surface axes: u is the first object axis (x, y, z) not nearly parallel to the normal,
    /// projected into the plane; v = n x u. For the box faces these are object axes, so (u, v)
    /// are two components of b_i as in eq. 6.2.
    pub fn new(point: Vector3<f64>, normal: Vector3<f64>) -> Plane {
        let n = normal.normalize();
        let axis = [Vector3::x(), Vector3::y(), Vector3::z()]
            .into_iter()
            .find(|a| a.dot(&n).abs() < 0.9)
            .unwrap_or_else(Vector3::x);
        let u = (axis - n * axis.dot(&n)).normalize();
        let v = n.cross(&u);
        Plane {
            point,
            normal: n,
            u,
            v,
        }
    }
}

#[derive(Debug, Clone)]
pub enum ArmModel {
    Serial(SerialModel),
    Hybrid(HybridModel),
}

/// One arm of the system, ready to compute: model, calibrated parameters (SI), base frame and
/// its contact.
#[derive(Debug, Clone)]
pub struct Arm {
    pub label: String,
    pub model: ArmModel,
    /// Calibrated parameters, SI (rad, m), in the model's order.
    pub calibrated: Vec<f64>,
    /// All deviations zero: the nominal model.
    pub nominal: Vec<f64>,
    /// Rotation and origin (mm) of 0A_i in the global frame.
    pub base_rot: Matrix3<f64>,
    pub base_pos: Vector3<f64>,
    pub plane_name: String,
    pub plane: Plane,
    pub nominal_uv: [f64; 2],
    pub wrist_offset_mm: f64,
}

/// Joint readings of an arm (rad): phi0, phi1, phi4.
pub type Joints = [f64; 3];

impl Arm {
    fn dyn_model(&self) -> &dyn Model {
        match &self.model {
            ArmModel::Serial(m) => m,
            ArmModel::Hybrid(m) => m,
        }
    }

    pub fn model_name(&self) -> &str {
        self.dyn_model().name()
    }

    /// TCP in the arm frame 0A_i, mm (eq. 4.5 / 4.38 through the crate's models).
    pub fn tcp_arm(&self, p: &[f64], q: &Joints) -> Vector3<f64> {
        self.dyn_model()
            .position(p, &Observation::from_joints(q.to_vec()))
            * 1e3
    }

    /// TCP in the global frame, mm: eq. 6.10, 0r_TCPi = 0A_0Ai 0Ar_TCPi(P_i, dP_i, phi_i).
    pub fn tcp(&self, p: &[f64], q: &Joints) -> Vector3<f64> {
        self.base_rot * self.tcp_arm(p, q) + self.base_pos
    }

    /// Unit vectors x and y of the wrist-joint frame WJ_i in the global frame (eq. 6.16, 6.17,
    /// 6.20, 6.21): y is the normal of the arm plane Rz(phi0) (0, 1, 0); x is the direction of
    /// link 2, Rz(phi0) Ry(-phi2) (1, 0, 0). The calibrated model's encoder offsets, base tilts
    /// (dalpha, dbeta) and, for the hybrid model, the real four-bar angle phi2 are included.
    pub fn wrist_axes(&self, p: &[f64], q: &Joints) -> (Vector3<f64>, Vector3<f64>) {
        let (q0, phi2, dalpha, dbeta) = match &self.model {
            // serial: phi2 = phi4 (ideal parallelogram, eq. 3.2); indices of eq. 4.6
            ArmModel::Serial(_) => (q[0] + p[0], q[2] + p[2], p[9], p[10]),
            ArmModel::Hybrid(m) => (q[0] + p[0], m.phi2(p, q), p[11], p[12]),
        };
        let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), dbeta)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), dalpha)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), q0);
        let r = self.base_rot * tilt.matrix();
        let ex = r * Vector3::new(phi2.cos(), 0.0, phi2.sin());
        let ey = r * Vector3::y();
        (ex, ey)
    }

    /// Joints (rad) that put the TCP of the model with parameters `p` at `target` (global,
    /// mm): the nominal inverse kinematics as the start, then Newton steps on the model with
    /// its joint Jacobian. None when unreachable or outside the arm's workspace.
    pub fn inverse(&self, p: &[f64], target: &Vector3<f64>) -> Option<Joints> {
        let local = self.base_rot.transpose() * (target - self.base_pos);
        let start = nominal_inverse(&(local * 1e-3))?;
        let mut q = [start[0], start[1], start[2]];
        let model = self.dyn_model();
        for _ in 0..30 {
            let obs = Observation::from_joints(q.to_vec());
            let err = local * 1e-3 - model.position(p, &obs);
            if !err.iter().all(|v| v.is_finite()) {
                return None;
            }
            if err.norm() < 1e-13 {
                break;
            }
            let j = model.joint_jacobian(p, &obs);
            let j3 = Matrix3::from_columns(&[j.column(0), j.column(1), j.column(2)]);
            let dq = j3.lu().solve(&err)?;
            for k in 0..3 {
                q[k] += dq[k];
            }
        }
        let reached = (self.tcp_arm(p, &q) - local).norm();
        let deg = [q[0].to_degrees(), q[1].to_degrees(), q[2].to_degrees()];
        (reached < 1e-6 && Workspace::default().contains_deg(&deg)).then_some(q)
    }

    /// The grasp point b_i (TCP in the object frame, mm) for surface coordinates (u, v):
    /// eq. 6.1, 6.2 with the normal component fixed by the plane and l_WJ.
    pub fn grasp_point(&self, uv: [f64; 2]) -> Vector3<f64> {
        self.plane.point
            + self.plane.u * uv[0]
            + self.plane.v * uv[1]
            + self.plane.normal * self.wrist_offset_mm
    }
}

/// A validated handling system.
#[derive(Debug, Clone)]
pub struct System {
    pub spec: SystemSpec,
    pub arms: Vec<Arm>,
    pub home: Pose,
    pub reference_poses: Vec<Pose>,
    pub identification_poses: Vec<Pose>,
}

fn finite(values: &[f64], field: &str) -> Result<(), SelfcalError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(SelfcalError::System(format!(
            "{field}: values must be finite numbers"
        )))
    }
}

impl System {
    /// Reads a system from JSON; errors name the line and column or the field.
    pub fn from_json(text: &str) -> Result<System, SelfcalError> {
        let spec: SystemSpec = serde_json::from_str(text)
            .map_err(|e| SelfcalError::System(format!("system JSON: {e}")))?;
        System::new(spec)
    }

    /// Checks a description and prepares it for computing.
    pub fn new(spec: SystemSpec) -> Result<System, SelfcalError> {
        let err = |m: String| SelfcalError::System(m);
        if spec.arms.len() < 3 {
            return Err(err(format!(
                "arms: {} arm(s); the object orientation needs the TCPs of at least 3 arms \
                 (eq. 6.6-6.9)",
                spec.arms.len()
            )));
        }
        if spec.reference_poses.is_empty() {
            return Err(err(
                "reference_poses: at least one object pose to evaluate the accuracy at".into(),
            ));
        }
        finite(&spec.object.size_mm, "object.size_mm")?;
        if spec.object.size_mm.iter().any(|&s| s <= 0.0) {
            return Err(err("object.size_mm: dimensions must be positive".into()));
        }
        let planes = contact_planes(&spec)?;
        let mut arms = Vec::with_capacity(spec.arms.len());
        let mut labels = std::collections::BTreeSet::new();
        for (k, a) in spec.arms.iter().enumerate() {
            let field = format!("arms[{k}]");
            if !labels.insert(a.label.as_str()) {
                return Err(err(format!("{field}.label: arm '{}' twice", a.label)));
            }
            arms.push(arm_of(a, &field, &planes)?);
        }
        let pose = |p: &PoseSpec, field: String| -> Result<Pose, SelfcalError> {
            finite(&p.position_mm, &field)?;
            finite(&p.euler_zyx_deg, &field)?;
            Ok(Pose::from_spec(p))
        };
        let home = pose(&spec.home, "home".into())?;
        let reference_poses = spec
            .reference_poses
            .iter()
            .enumerate()
            .map(|(k, p)| pose(p, format!("reference_poses[{k}]")))
            .collect::<Result<Vec<_>, _>>()?;
        let identification_poses = spec
            .identification_poses
            .iter()
            .enumerate()
            .map(|(k, p)| pose(p, format!("identification_poses[{k}]")))
            .collect::<Result<Vec<_>, _>>()?;
        finite(&spec.accuracy.nominal_mm, "accuracy.nominal_mm")?;
        finite(&spec.accuracy.calibrated_mm, "accuracy.calibrated_mm")?;
        if spec
            .accuracy
            .nominal_mm
            .iter()
            .chain(&spec.accuracy.calibrated_mm)
            .any(|&s| s < 0.0)
        {
            return Err(err("accuracy: standard deviations must be >= 0".into()));
        }
        let system = System {
            spec,
            arms,
            home,
            reference_poses,
            identification_poses,
        };
        super::object::check_contact_planes(&system)?;
        super::object::check_grasp_triangle(&system, &system.nominal_uv())?;
        system.check_poses_observable()?;
        Ok(system)
    }

    /// Every pose of the file must be one the arms can reach and observe: away from the
    /// wrist singularity of thesis 6.4 (alpha_S at least [`MIN_ALPHA_S_DEG`]).
    fn check_poses_observable(&self) -> Result<(), SelfcalError> {
        let system = self;
        let named = |prefix: &str, poses: &[Pose]| -> Vec<(String, Pose)> {
            poses
                .iter()
                .enumerate()
                .map(|(k, p)| (format!("{prefix}[{k}]"), *p))
                .collect()
        };
        let mut all = vec![("home".to_string(), system.home)];
        all.extend(named("reference_poses", &system.reference_poses));
        all.extend(named("identification_poses", &system.identification_poses));
        for (name, pose) in &all {
            let joints = system
                .pose_joints(pose, &system.nominal_uv(), true)
                .map_err(|e| SelfcalError::System(format!("{name}: {e}")))?;
            for (arm, q) in system.arms.iter().zip(&joints) {
                let (ex, ey) = arm.wrist_axes(&arm.calibrated, q);
                let alpha_s = super::object::wrist_angles(&ex, &ey, &(pose.rot * arm.plane.normal))
                    .map(|(_, s)| s.to_degrees())
                    .unwrap_or(0.0);
                if alpha_s < MIN_ALPHA_S_DEG {
                    return Err(SelfcalError::Geometry(format!(
                        "{name}, arm {}: wrist angle alpha_S = {alpha_s:.2} deg: the wrist axes R \
                         and T are (nearly) collinear, the singular configuration of thesis 6.4, \
                         where alpha_R carries no information; move the pose or the arm base",
                        arm.label
                    )));
                }
            }
        }
        Ok(())
    }

    pub fn nominal_uv(&self) -> Vec<[f64; 2]> {
        self.arms.iter().map(|a| a.nominal_uv).collect()
    }

    /// Joints of every arm (calibrated models, or nominal ones) holding the object at `pose`
    /// with the grasp points `uv`; an error names the arm that cannot reach.
    pub fn pose_joints(
        &self,
        pose: &Pose,
        uv: &[[f64; 2]],
        calibrated: bool,
    ) -> Result<Vec<Joints>, String> {
        self.arms
            .iter()
            .zip(uv)
            .map(|(arm, uv)| {
                let target = pose.apply(&arm.grasp_point(*uv));
                let p = if calibrated {
                    &arm.calibrated
                } else {
                    &arm.nominal
                };
                arm.inverse(p, &target).ok_or_else(|| {
                    format!(
                        "arm {} cannot reach its grasp point at ({:.1}, {:.1}, {:.1}) mm within \
                         its workspace",
                        arm.label, target.x, target.y, target.z
                    )
                })
            })
            .collect()
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.spec).unwrap_or_default()
    }
}

fn pose(x: f64, y: f64, z: f64, a: f64, b: f64, c: f64) -> PoseSpec {
    PoseSpec {
        position_mm: [x, y, z],
        euler_zyx_deg: [a, b, c],
    }
}

/// Calibrated deviations of the built-in arms (deg, mm): of the size the thesis identified
/// (Table 9-3 magnitudes), different for each arm, so that the calibrated and the nominal
/// models differ as on the prototype.
fn calibrated_params(k: usize) -> BTreeMap<String, f64> {
    // The spec's test deviations (KINEMATICS.md) with an arm-dependent sign pattern.
    let base = [
        ("dphi0", 0.1),
        ("dphi1", -0.2),
        ("dphi4", 0.15),
        ("dl1", 0.3),
        ("dlk", -0.6),
        ("dx", 0.7),
        ("dy", -0.8),
        ("dz", 0.9),
        ("dytcp", -1.0),
        ("dalpha", 0.05),
        ("dbeta", -0.07),
    ];
    base.iter()
        .enumerate()
        .map(|(i, (n, v))| {
            let sign = if (i + k).is_multiple_of(3) { -1.0 } else { 1.0 };
            (n.to_string(), v * sign)
        })
        .collect()
}

/// The built-in handling system, modelled on the prototype of Figure 3-2: the arms stand at
/// the corners of a square frame (base origins 0.8 m apart in x and y from the centre's
/// diagonal), the object is a 300 x 300 x 200 mm box held at its top, rear and left faces
/// (Figure 6-5: mutually perpendicular, so no common tangent). Each arm approaches its face
/// obliquely, so the wrist angle alpha_S (between the link-2 axis R and the contact normal T)
/// is about 33 deg at home for the side faces: away from the singularity alpha_S = 0 (section 6.4). With `arms == 4`
/// a fourth arm holds the front face (the outlook of section 8).
pub fn builtin_spec(arms: usize) -> SystemSpec {
    let half = [150.0, 150.0, 100.0];
    let planes = vec![
        PlaneSpec {
            name: "top".into(),
            point_mm: [0.0, 0.0, half[2]],
            normal: [0.0, 0.0, 1.0],
        },
        PlaneSpec {
            name: "rear".into(),
            point_mm: [-half[0], 0.0, 0.0],
            normal: [-1.0, 0.0, 0.0],
        },
        PlaneSpec {
            name: "left".into(),
            point_mm: [0.0, half[1], 0.0],
            normal: [0.0, 1.0, 0.0],
        },
        PlaneSpec {
            name: "front".into(),
            point_mm: [half[0], 0.0, 0.0],
            normal: [1.0, 0.0, 0.0],
        },
    ];
    let arm =
        |k: usize, label: &str, base: [f64; 3], yaw: f64, plane: &str, uv: [f64; 2]| ArmSpec {
            label: label.into(),
            model: "serial".into(),
            base: BaseSpec {
                position_mm: base,
                yaw_deg: yaw,
            },
            params: calibrated_params(k),
            plane: plane.into(),
            grasp_mm: uv,
            wrist_offset_mm: 60.0,
        };
    // Surface coordinates: rear (u = y, v = z), left (u = x, v = -z... see Plane::new), top
    // (u = x, v = y), front (u = y, v = z).
    let mut list = vec![
        arm(0, "1", [-719.0, -378.0, 0.0], 32.0, "rear", [-60.0, 0.0]),
        arm(1, "2", [358.0, 719.0, 0.0], -122.0, "left", [40.0, 0.0]),
        arm(2, "3", [420.0, -420.0, 0.0], 135.0, "top", [40.0, -50.0]),
    ];
    if arms >= 4 {
        list.push(arm(
            3,
            "4",
            [719.0, 378.0, 0.0],
            -148.0,
            "front",
            [60.0, -20.0],
        ));
    }
    let home = pose(0.0, 0.0, 430.0, 0.0, 0.0, 0.0);
    // Five reference poses in a rectangular workspace about home (Figure 6-11).
    let reference_poses = vec![
        home,
        pose(60.0, 60.0, 430.0, 0.0, 0.0, 0.0),
        pose(60.0, -60.0, 430.0, 0.0, 0.0, 0.0),
        pose(-60.0, 60.0, 430.0, 0.0, 0.0, 0.0),
        pose(-60.0, -60.0, 430.0, 0.0, 0.0, 0.0),
    ];
    // Twelve manually chosen identification poses spread over the workspace in position and
    // orientation (Figure 6-10).
    let identification_poses = vec![
        pose(-60.0, -60.0, 380.0, 8.0, 5.0, -5.0),
        pose(60.0, -60.0, 380.0, -4.0, -5.0, 5.0),
        pose(-60.0, 60.0, 380.0, -8.0, 5.0, 5.0),
        pose(60.0, 60.0, 380.0, 8.0, -5.0, -5.0),
        pose(-60.0, -60.0, 480.0, -8.0, -5.0, 5.0),
        pose(60.0, -60.0, 480.0, 8.0, 5.0, -5.0),
        pose(-60.0, 60.0, 480.0, 8.0, -5.0, -5.0),
        pose(60.0, 60.0, 480.0, -8.0, 5.0, 5.0),
        pose(0.0, 0.0, 430.0, 8.0, 0.0, 0.0),
        pose(0.0, 0.0, 430.0, -8.0, 0.0, 0.0),
        pose(0.0, 0.0, 430.0, 0.0, 8.0, 8.0),
        pose(0.0, 0.0, 430.0, 0.0, -8.0, -8.0),
    ];
    SystemSpec {
        name: if arms >= 4 {
            "built-in 4-arm PARAGRIP system".into()
        } else {
            "built-in 3-arm PARAGRIP system".into()
        },
        object: ObjectSpec {
            size_mm: [2.0 * half[0], 2.0 * half[1], 2.0 * half[2]],
            planes: if arms >= 4 {
                planes
            } else {
                planes[..3].to_vec()
            },
        },
        arms: list,
        home,
        reference_poses,
        identification_poses,
        accuracy: AccuracySpec::default(),
    }
}

/// The built-in system, validated.
pub fn builtin(arms: usize) -> System {
    // The built-in geometry is checked by the tests; a failure here is a programming error.
    System::new(builtin_spec(arms)).expect("the built-in system is valid")
}

/// The object's contact planes by name (System::new's `object.planes`).
fn contact_planes(spec: &SystemSpec) -> Result<BTreeMap<&str, Plane>, SelfcalError> {
    let err = |m: String| SelfcalError::System(m);
    let mut planes: BTreeMap<&str, Plane> = BTreeMap::new();
    for (k, p) in spec.object.planes.iter().enumerate() {
        let field = format!("object.planes[{k}]");
        finite(&p.point_mm, &format!("{field}.point_mm"))?;
        finite(&p.normal, &format!("{field}.normal"))?;
        let n = Vector3::from(p.normal);
        if n.norm() < 1e-9 {
            return Err(err(format!("{field}.normal: zero vector")));
        }
        if planes
            .insert(&p.name, Plane::new(Vector3::from(p.point_mm), n))
            .is_some()
        {
            return Err(err(format!("{field}.name: plane '{}' twice", p.name)));
        }
    }
    Ok(planes)
}

/// One arm of the system file: its model with the given parameters, base, plane and grasp.
fn arm_of(a: &ArmSpec, field: &str, planes: &BTreeMap<&str, Plane>) -> Result<Arm, SelfcalError> {
    let err = |m: String| SelfcalError::System(m);
    let model = match a.model.as_str() {
        "serial" => ArmModel::Serial(SerialModel::new()),
        "hybrid" => ArmModel::Hybrid(HybridModel::new()),
        other => {
            return Err(err(format!(
                "{field}.model: '{other}' is not a PARAGRIP arm model (serial, hybrid)"
            )))
        }
    };
    let specs = match &model {
        ArmModel::Serial(m) => m.parameters().to_vec(),
        ArmModel::Hybrid(m) => m.parameters().to_vec(),
    };
    let mut set = ParameterSet::nominal(&specs);
    let nominal = set.si();
    for (name, value) in &a.params {
        if !value.is_finite() {
            return Err(err(format!("{field}.params.{name}: not a finite number")));
        }
        set.set(name, *value).map_err(|e| {
            err(format!(
                "{field}.params: {e} (the {} model has {})",
                a.model,
                set.names().join(", ")
            ))
        })?;
    }
    finite(&a.base.position_mm, &format!("{field}.base.position_mm"))?;
    finite(
        &[
            a.base.yaw_deg,
            a.wrist_offset_mm,
            a.grasp_mm[0],
            a.grasp_mm[1],
        ],
        field,
    )?;
    let plane = *planes.get(a.plane.as_str()).ok_or_else(|| {
        err(format!(
            "{field}.plane: no plane '{}' in object.planes (have {})",
            a.plane,
            planes.keys().copied().collect::<Vec<_>>().join(", ")
        ))
    })?;
    if a.wrist_offset_mm < 0.0 {
        return Err(err(format!(
            "{field}.wrist_offset_mm: the TCP lies outside the object, so l_WJ >= 0"
        )));
    }
    Ok(Arm {
        label: a.label.clone(),
        model,
        calibrated: set.si(),
        nominal,
        base_rot: *Rotation3::from_axis_angle(&Vector3::z_axis(), a.base.yaw_deg.to_radians())
            .matrix(),
        base_pos: Vector3::from(a.base.position_mm),
        plane_name: a.plane.clone(),
        plane,
        nominal_uv: a.grasp_mm,
        wrist_offset_mm: a.wrist_offset_mm,
    })
}
