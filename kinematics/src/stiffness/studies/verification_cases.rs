//! The verification load cases (section 5.4.2, Annex 9.8, Table 9-7).

use super::*;

/// The eight positions of Table 9-7: joints phi0, phi1, phi4 (deg) and the TCP the thesis
/// gives for them (m, arm base frame).
pub const VERIFICATION_POSITIONS: [([f64; 3], [f64; 3]); 8] = [
    ([35.0, 45.0, 3.10], [0.7119, 0.4985, 0.2812]),
    ([25.0, 47.85, 17.80], [0.7500, 0.3497, 0.4498]),
    ([15.0, 57.70, 32.50], [0.6878, 0.1843, 0.6303]),
    ([5.0, 91.29, 24.99], [0.5542, 0.0485, 0.6129]),
    ([-5.0, 149.00, 45.99], [0.1320, -0.0115, 0.6280]),
    ([-15.0, 146.00, 26.51], [0.2578, -0.0691, 0.4736]),
    ([-25.0, 143.00, 6.99], [0.3066, -0.1430, 0.2864]),
    ([-35.0, 90.50, 5.05], [0.5054, -0.3539, 0.4048]),
];

/// The load of each direction in Table 9-7 (N), along x, y, z of the base frame. The OCR
/// of the header reads "F Fe Fe"; the order x, y, z is ASSUMED.
pub const VERIFICATION_FORCES_N: [f64; 3] = [23.05, 11.53, 11.53];

/// One verification case: a position of Table 9-7 and one load direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerificationCase {
    /// 1..24: position 1 with x, y, z, then position 2, ...
    pub case: u32,
    /// The position's number in Table 9-7 (1..8).
    pub position: u32,
    /// The position's TCP as Table 9-7 prints it (m, arm base frame).
    pub position_m: [f64; 3],
    pub joints_deg: [f64; 3],
    /// This model's nominal TCP at the joints (mm).
    pub model_tcp_mm: [f64; 3],
    /// `x`, `y` or `z`.
    pub axis: String,
    pub force_n: [f64; 3],
    /// Paracal's modelled TCP displacement under the load (mm), unmodified arm, drives
    /// active.
    pub modelled_mm: [f64; 3],
    /// Its component along the load.
    pub along_load_mm: f64,
    /// With a lab's measurements (`--measured`): the measured displacement and the
    /// deviation, measured minus modelled (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_mm: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deviation_mm: Option<[f64; 3]>,
}

/// `paracal stiffness loadcases --verification --json` and the `loadcases` job with
/// `verification: true`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerificationReport {
    pub cases: Vec<VerificationCase>,
    /// What is read into the table and how: for a lab that measures the cases.
    pub notes: Vec<String>,
    /// A lab's measurements of the cases against the model (`--measured FILE`), with the
    /// statistics of Table 5-2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured: Option<super::super::verification::MeasuredComparison>,
}

/// The 24 verification cases of Table 9-7 (8 positions, 3 load directions; the thesis
/// measured 21 of them) through the stiffness model: the displacement a lab measuring them
/// compares with.
pub fn verification_report(a: &ArmStiffness) -> Result<VerificationReport, StiffnessError> {
    let hybrid = crate::paragrip::HybridModel::default();
    let nominal = vec![0.0; crate::Model::parameters(&hybrid).len()];
    let mut cases = Vec::new();
    for (k, (joints_deg, tcp_m)) in VERIFICATION_POSITIONS.iter().enumerate() {
        let q = joints_deg.map(f64::to_radians);
        let model_tcp = crate::Model::position(
            &hybrid,
            &nominal,
            &crate::model::Observation::from_joints(q.to_vec()),
        ) * 1e3;
        let pose = a.pose(&q, ArmConfig::default())?;
        for axis in 0..3 {
            let mut force = [0.0; 3];
            force[axis] = VERIFICATION_FORCES_N[axis];
            let load = NodeLoad {
                node: arm::node::TCP,
                force: Vector3::from(force),
                moment: Vector3::zeros(),
                point: Some(pose.tcp),
            };
            let d = pose.tcp_displacement(&[load], &SolveOptions::default())? * 1e3;
            cases.push(VerificationCase {
                case: (3 * k + axis + 1) as u32,
                position: (k + 1) as u32,
                position_m: *tcp_m,
                joints_deg: *joints_deg,
                model_tcp_mm: [model_tcp.x, model_tcp.y, model_tcp.z],
                axis: ["x", "y", "z"][axis].into(),
                force_n: force,
                modelled_mm: [d.x, d.y, d.z],
                along_load_mm: d[axis],
                measured_mm: None,
                deviation_mm: None,
            });
        }
    }
    Ok(VerificationReport {
        cases,
        notes: vec![
            "positions and loads of thesis Table 9-7 (Annex 9.8); the thesis measured 21 of \
             the 24 cases with an optical CMM of 0.15 mm absolute accuracy"
                .into(),
            "load directions x, y, z of the arm base frame in the order of the table's \
             columns (ASSUMED: the OCR of the header is garbled); the load acts at the TCP, \
             the arm unmodified, drives active"
                .into(),
            "the table's TCP lies 6.8 mm short of the kinematic model's TCP along link k at \
             all eight positions (6.77-6.85 mm, tested): the verification point is a target \
             on the gripper; the load and the displacement here are at the kinematic TCP"
                .into(),
        ],
        measured: None,
    })
}
