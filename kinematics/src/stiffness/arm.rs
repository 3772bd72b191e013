//! The PARAGRIP arm's stiffness model (thesis section 5.4, Annex 9.5, Table 9-4, Figure 9-1),
//! its gravity sag (section 5.5) and the identification load cases (Annex 9.6, 9.7).
//!
//! Nodes (Figure 9-1): 0 base, 1 after drive D0, 2 the arm carrier (after link 5), 3-4 link 1
//! (A0 to A), 5-6 link 2 (A to C), 6-7 link k (C to the end of the link), 8-9 link 4 (B0 to B),
//! 10-11 link 3 (B to C), 12 the gripped object at the TCP.
//!
//! What Table 9-4 gives legibly is used as printed. The OCR garbles some exponents: they are
//! derived from the load cases of Table 9-6 ([`super::analysis::rank_exponents`]), the
//! printed mantissas kept. The thesis gives no masses, materials, bearing or gripper curves:
//! the gripper's values that the load cases determine are identified from them (as section
//! 5.4.1 identifies its unknown values), the rest is ASSUMED. Each field says which, and why.
//! The comparison with the thesis is in `docs/stiffness.md`.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};

use super::elements::{
    Beam, Bearing, CombinedCurve, Curve, Element, Predefined, Section, SectionProperties,
    Stiffness, VacuumGripper,
};
use super::gravity::{self, BeamWeight, PointMass};
use super::{Member, Node, NodeLoad, SolveOptions, StiffnessError, Structure};
use crate::paragrip::{L1, L2, L3, L4, LK};

/// Node indices of the arm model.
pub mod node {
    pub const BASE: usize = 0;
    pub const D0: usize = 1;
    pub const CARRIER: usize = 2;
    pub const LINK1_A0: usize = 3;
    pub const LINK1_A: usize = 4;
    pub const LINK2_A: usize = 5;
    pub const LINK2_C: usize = 6;
    pub const LINKK_END: usize = 7;
    pub const LINK4_B0: usize = 8;
    pub const LINK4_B: usize = 9;
    pub const LINK3_B: usize = 10;
    pub const LINK3_C: usize = 11;
    pub const TCP: usize = 12;
}

/// Length of the end-effector from the end of link k to the TCP: lk - l2 - (lk - l2 - l_TCP)
/// with Table 9-4's link-k length 0.3575 m.
pub const L_TCP: f64 = LK - L2 - 0.3575;
/// y of link 1's plane and of joints A0 and A (Table 9-4); the two bearings sit 20 mm either side.
pub const Y_LINK1: f64 = 0.06075;
/// y of links 3 and 4 and joints B0, B, C (Table 9-4).
pub const Y_LINK3: f64 = -0.03225;
/// Half the distance of the two bearings of joints A0, A and B0 (Table 9-4: 0.08075 / 0.04075 m
/// and -0.01225 / -0.05225 m).
pub const BEARING_HALF_SPAN: f64 = 0.020;

/// Hertzian characteristic curve `delta = c F^(2/3)`, with stiffness `k_ref` at `f_ref`, sampled
/// at the given loads. ASSUMED shape (point contact of balls), see [`ArmStiffness`].
pub fn hertz_curve(k_ref: f64, f_ref: f64, loads: &[f64]) -> Curve {
    let c = f_ref / k_ref / f_ref.powf(2.0 / 3.0);
    Curve {
        points: loads.iter().map(|&f| [f, c * f.powf(2.0 / 3.0)]).collect(),
    }
}

/// A linear characteristic curve (rubber of the vacuum gripper).
pub fn linear_curve(k: f64, max_load: f64) -> Curve {
    Curve {
        points: vec![[1.0, 1.0 / k], [max_load, max_load / k]],
    }
}

/// The curve `c` made `stiffer_by` times stiffer at every load.
pub fn scaled(c: &Curve, stiffer_by: f64) -> Curve {
    Curve {
        points: c.points.iter().map(|p| [p[0], p[1] / stiffer_by]).collect(),
    }
}

const BEARING_LOADS: [f64; 8] = [1.0, 5.0, 20.0, 50.0, 100.0, 200.0, 400.0, 1000.0];

/// All values of the arm model (SI). Each field says where its default comes from:
/// "Table 9-4" (printed and legible), "DERIVED" (a garbled Table 9-4 exponent chosen by
/// [`super::analysis::rank_exponents`] over the load cases of Table 9-6, printed mantissa
/// kept), "IDENTIFIED" (not in the text, fitted to Table 9-6 as section 5.4.1 does) or
/// "ASSUMED" (not in the text and not determined by the load cases). The derivation and the
/// residuals are in `docs/stiffness.md` and the tests `garbled_exponents_*`.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmStiffness {
    /// Drive D0 (nodes 0-1, at z = -0.1885 m), tilts about x and y: 5.4462e4 N m/rad each
    /// (Table 9-4, its "10*" read as 10^4). Translations rigid (unspecified, eq. 5.50).
    pub d0_krx: f64,
    pub d0_kry: f64,
    /// Drive D0 about the main axis z: 7.6735e4 N m/rad. Table 9-4 prints 7.6735 with a
    /// garbled exponent; DERIVED 10^4 (with the gripper identified for each combination):
    /// 10^2 fails load cases 7, 8 (11.53 N at 0.63 m; R = 15.3); 10^4 to 10^6 fit equally
    /// (R = 0.366, the same to 1e-5). 10^3 (7.6735e3, drive 1's decade) was evaluated as the
    /// alternative and fits almost as well, but is not taken (test
    /// `d0_main_axis_readings_compared`, the table in `docs/stiffness.md`):
    /// - Load cases: they lean to 10^4 without excluding 10^3. Cases 7 and 8 see the main
    ///   axis and the gripper's lateral stiffness parallel to S in series: with 10^4 the
    ///   gripper takes half of them (0.51 of 0.99 mm, identified 2.26e4 N/m); with 10^3 the
    ///   softer axis takes that half (a rigid gripper gives 1.016 mm against 0.480 with
    ///   10^4), so the gripper must be rigid (identified at its limit, 2.2e10 N/m; R 0.547
    ///   at 1e5, 0.384 at 1e6, 0.379 from 1e7 up). R = 0.379 against 0.366; case 2 -2.404 mm
    ///   against -2.362 (measured -2.36), cases 7, 8 -1.016 / 1.016 against -0.990 / 0.990
    ///   (measured -0.98 / 1.00): the readings differ by 0.042 and 0.026 mm, about the 0.03
    ///   mm of eq. 5.55 below which the thesis counts a deviation as measurement accuracy.
    /// - Physically 10^3 is not the sounder one. D0 is not a drive of drive 1's kind:
    ///   "the main actuators are realized using standard servo drives in combination with
    ///   form-fit traction belts, while the additional actuators are servo drives directly
    ///   attached to the main axis of rotation" (section 3), and section 5.4 counts the
    ///   belt gear into drives 1 and 4 but the internal bearings and the connection to the
    ///   base into D0; drive 4, a belt drive like drive 1, is 8.4562e4 by cases 3 and 4.
    ///   And a gripper rigid parallel to S (at least 1e7 N/m: 450 times its perpendicular
    ///   stiffness and only 4 to 10 times below the assumed A0 bearings) contradicts section
    ///   5.3.4 (parallel to S the stiffness "is mainly determined by the lateral stiffness
    ///   of the rubber contact element and the wrist-joint bearings") and 5.4.3 ("the
    ///   translational stiffness values are approximately 2500 times lower for the
    ///   end-effector, compared to the bearings in joint A0").
    /// - The other checks do not decide it and were not used: the self-weight sag is the
    ///   same for both (gravity is parallel to the main axis, the gripper carries no weight;
    ///   largest change over the 10,327 poses of the map below 2e-10 mm), and Figure 5-23's
    ///   single-arm shares agree better with 10^3 (actuators 31.5 %, end-effector 34.8 %;
    ///   with 10^4 16.4 % and 49.7 %; thesis 41 % and about 13 %).
    ///
    /// Of 10^4 to 10^6, 10^4 is taken: the main axis about as stiff as the bearing support
    /// of its tilts (5.4e4), not 10 to 100 times stiffer.
    pub d0_krz: f64,
    /// Link 5, the base attachment (nodes 1-2, z = -0.177 m), translations x and z: 1.2137e6
    /// N/m each. Table 9-4 prints 1.2137 twice with the same garbled exponent; DERIVED 10^6
    /// from load cases 1-4, which load neither link 3 nor the gripper (R over cases 1-4 with
    /// drive 4 at 10^4: 0.366 with 10^6, 1.12 with 10^7, 6.9 with 10^5, which puts case 1 at
    /// 2.56 mm against the measured 1.90 mm). Other directions rigid.
    pub link5_kx: f64,
    pub link5_kz: f64,
    /// Drive 1 (nodes 2-3) about the joint axis: 7.0330e3 N m/rad (Table 9-4). Its other
    /// directions are free: the bearings of joint A0, in parallel, carry them.
    pub drive1_k: f64,
    /// Drive 4 (nodes 2-8) about the joint axis: 8.4562e4 N m/rad. Table 9-4 prints 8.4562
    /// with a garbled exponent; DERIVED 10^4 from load cases 3 and 4 (98.1 N at B, 0.15 m
    /// lever): 10^3 gives 0.26 mm from the drive alone against the measured 0.16 mm of case 3
    /// (and the thesis' own modelled 0.183 mm), 10^5 leaves 0.09 mm; R over cases 1-4 is
    /// 0.366 with 10^4, 1.93 with 10^3, 0.62 with 10^5. Its other directions are free (the
    /// bearings of joint B0).
    pub drive4_k: f64,
    /// Link 4, predefined from FEA (nodes 8-9, at B), translations [kx along the link, ky out
    /// of the arm plane, kz in the plane]; rotations rigid. kz = 2.5642e7 N/m (Table 9-4).
    /// kx: the OCR prints "15353 105". No load case decides it (with phi4 = 0 link 3 is
    /// perpendicular to link 4, so no case loads kx; R is the same for 10^5 to 10^9).
    /// 1.5353e5 N/m would make the 0.15 m lever 170 times softer along its axis than in
    /// bending (kz), which a lever carrying link 3's force is not, and link 4 alone would
    /// then take 17 % of the single arm's compliance in the influence analysis, against
    /// section 5.4.3's "the influence of the second kinematic chain ... is low for the single
    /// arm"; so the "5" is read as a misprinted "8": 1.5353e8 N/m ASSUMED. (The printed
    /// reading would bring the self-weight sag closer to section 5.5, see
    /// `docs/stiffness.md`; the sag is kept as an independent check, not used to choose.)
    /// ky: 9.2065 with a garbled exponent, 9.2065e6 N/m ASSUMED; no result depends on it:
    /// link 3 is a two-force member (pivoting bearings) in the plane y = -0.03225 m and
    /// never loads link 4 out of that plane.
    pub link4_k: [f64; 3],
    /// Aluminium links 1, 2, k (ASSUMED: E = 70 GPa, G = 26.5 GPa, 2700 kg/m^3).
    pub e_links: f64,
    pub g_links: f64,
    pub rho_links: f64,
    /// Link 1 wall thickness: the OCR's 0.030 m is impossible for a thin-walled 50 mm wide
    /// tube (it would be solid); ASSUMED 0.003 m, the same digits with the zero misplaced.
    pub link1_t: f64,
    /// Link 3, round tube 13 x 2 mm (Table 9-4; ASSUMED steel: 210 GPa, 81 GPa, 7850
    /// kg/m^3).
    pub e_link3: f64,
    pub g_link3: f64,
    pub rho_link3: f64,
    /// Ball bearing FAG 3807 (joints A0, A, B0; two per joint). The curves of Figure 5-13 are
    /// not in the text: ASSUMED Hertzian curves (delta ~ F^(2/3), ball contacts) with radial
    /// 1.0e8 N/m and axial 4.0e7 N/m at 100 N, tilt 3.0e3 N m/rad at 1 N m; a 40 N m moment
    /// stiffens axially by 89 % and radially by 50 % (section 5.3.2). The load cases load the
    /// joints little (all joints alone: 0.13 mm of case 5's 2.82 mm, 0.10 mm of cases 7 and
    /// 8, at most 0.05 mm elsewhere), too little to identify curves from Table 9-6.
    pub bearing_3807: Bearing,
    /// Pivoting bearing (joints B, C): no moments; ASSUMED radial 3.0e7, axial 1.0e7 N/m at
    /// 100 N (Hertzian).
    pub bearing_pivot: Bearing,
    /// Vacuum end-effector (Figure 5-15 is not in the text), linear curves, normal along link
    /// k, lateral y parallel to the S axis.
    /// - lateral parallel 2.26e4 N/m and perpendicular 2.23e4 N/m: IDENTIFIED from Table 9-6
    ///   (load cases 7, 8 and 5) by `analysis::identify_arm_stiffness` with
    ///   `ArmParam::GripperParallel` and `GripperPerpendicular` (Nelder-Mead on R of eq. 5.56,
    ///   from 2.4e5 and 1.2e5, all other values at their defaults), rounded to 3 digits. The
    ///   cases are then met within 0.01 mm, where R is flat (eq. 5.55 weights deviations
    ///   below 0.03 mm by 0.05), so the third digit is not determined. They agree with the
    ///   text: perpendicular the softer (section 5.3.4; the 1 % between them is below what R
    ///   determines), parallel to S the rubber's lateral stiffness, and 1800 to 4400 times
    ///   below the assumed A0 bearings (4.0e7 axial, 1.0e8 radial), where section 5.4.3 says
    ///   "approximately 2500 times lower".
    /// - tension 2.5e6 N/m: bounded by Table 9-6, not identified: case 6 (46.66 N along link
    ///   k) measures 0.89 mm, 0.468 times case 1 (1.90 mm for 98.1 N through the same drive 1
    ///   and link 1) for 0.476 times the force, so the gripper's share is zero within the
    ///   bands of the two measurements (0.02 and 0.03 mm); identified together with the
    ///   lateral values it runs above 1e8 N/m, i.e. no compliance at all (the rest of the
    ///   model gives 0.88 mm). 2.5e6 N/m gives 0.019 mm at 46.66 N.
    ///   Physically: below the vacuum's holding force the object stays pressed on the plastic
    ///   contact surface.
    /// - compression 6.25e6 N/m: ASSUMED 2.5 times the tension (section 5.3.4: tension is
    ///   the softer); no load case loads it.
    pub gripper: VacuumGripper,
    /// ASSUMED masses (kg): joint A (bearings, housing, shaft), joints B and C, the
    /// end-effector with its wrist joint (at the middle of the end-effector, on the arm's
    /// side of the rubber contact: without a gripped object the rubber carries no weight);
    /// link 4 (a short lever).
    pub mass_joint_a: f64,
    pub mass_joint_b: f64,
    pub mass_joint_c: f64,
    pub mass_end_effector: f64,
    pub mass_link4: f64,
}

impl Default for ArmStiffness {
    fn default() -> Self {
        let radial = hertz_curve(1.0e8, 100.0, &BEARING_LOADS);
        let axial = hertz_curve(4.0e7, 100.0, &BEARING_LOADS);
        let tilt = hertz_curve(3.0e3, 1.0, &[1.0, 2.0, 5.0, 10.0, 20.0, 50.0]);
        ArmStiffness {
            d0_krx: 5.4462e4,
            d0_kry: 5.4462e4,
            d0_krz: 7.6735e4,
            link5_kx: 1.2137e6,
            link5_kz: 1.2137e6,
            drive1_k: 7.0330e3,
            drive4_k: 8.4562e4,
            link4_k: [1.5353e8, 9.2065e6, 2.5642e7],
            e_links: 70e9,
            g_links: 26.5e9,
            rho_links: 2700.0,
            link1_t: 0.003,
            e_link3: 210e9,
            g_link3: 81e9,
            rho_link3: 7850.0,
            bearing_3807: Bearing {
                radial_with_moment: Some(CombinedCurve {
                    moment: 40.0,
                    curve: scaled(&radial, 1.5),
                }),
                axial_with_moment: Some(CombinedCurve {
                    moment: 40.0,
                    curve: scaled(&axial, 1.89),
                }),
                radial,
                axial,
                tilt: Some(tilt),
                threshold: 1.0,
            },
            bearing_pivot: Bearing {
                radial: hertz_curve(3.0e7, 100.0, &BEARING_LOADS),
                axial: hertz_curve(1.0e7, 100.0, &BEARING_LOADS),
                tilt: None,
                radial_with_moment: None,
                axial_with_moment: None,
                threshold: 1.0,
            },
            gripper: VacuumGripper {
                compression: linear_curve(6.25e6, 200.0),
                tension: linear_curve(2.5e6, 200.0),
                lateral_parallel: linear_curve(2.26e4, 200.0),
                lateral_perpendicular: linear_curve(2.23e4, 200.0),
                threshold: 2.0,
            },
            mass_joint_a: 0.25,
            mass_joint_b: 0.10,
            mass_joint_c: 0.10,
            mass_end_effector: 0.40,
            mass_link4: 0.20,
        }
    }
}

/// Modifications of the structure for the identification load cases (section 5.4.1). Table
/// 9-5's "drive 1 stopped", "drives 1,4 stopped" and "drives active" need none: section
/// 5.4.1 says the drives were braked or position controlled and that "the results for
/// stopped and activated motors did not differ", so each drive has one stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ArmConfig {
    /// Link 3 (and joints B, C) removed (load cases 1-4).
    pub without_link3: bool,
    /// Drive D0 bridged by a rigid connection (load cases 1, 3, 5, 6).
    pub d0_fixed: bool,
    /// The carrier clamped to the base: drive D0 and link 5 both rigid, whatever `d0_fixed`
    /// says; see [`FixationReading`].
    pub link5_fixed: bool,
}

/// What the rigid connection of load cases 1, 3, 5 and 6 bridges. Table 9-5 calls the cases
/// "link 5 fixed" (1, 3) and "drive D0 fixed" (5, 6); section 5.4.1 says "the drive D0 was
/// fixed for load cases 1, 3, 5 and 6 using a rigid connection to directly attach link 5 to
/// the base", which does not say whether the connection grips link 5 above or below the
/// compliance that the element `link 5` (nodes 1-2, 11.5 mm above D0) stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixationReading {
    /// Only drive D0 is bridged; link 5 stays compliant.
    DriveD0,
    /// The carrier is clamped to the base: drive D0 and link 5 are both bridged.
    DriveD0AndLink5,
}

/// The arm's structure for a pose, with its gravity masses.
#[derive(Debug, Clone)]
pub struct ArmPose {
    pub structure: Structure,
    pub point_masses: Vec<PointMass>,
    pub beam_weights: Vec<BeamWeight>,
    /// TCP, joint A and joint B positions (m, arm base frame).
    pub tcp: Vector3<f64>,
    pub joint_a: Vector3<f64>,
    pub joint_b: Vector3<f64>,
}

fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

fn fixed_all(k: [Option<f64>; 6]) -> Arc<dyn Element> {
    Arc::new(Predefined {
        k: k.map(|v| v.map_or(Stiffness::RIGID, Stiffness::Value)),
    })
}

/// The arm's frames and points in one pose (m, arm base frame; Table 9-4's geometry).
struct PoseGeometry {
    /// Rotation by phi0 about the vertical axis.
    r0: Matrix3<f64>,
    /// Frames of links 1 and 3 (x along link 1) and of links 2, k and 4 (x along link 4).
    f1: Matrix3<f64>,
    f4: Matrix3<f64>,
    e1: Vector3<f64>,
    e4: Vector3<f64>,
    /// Joints A, B and C, the TCP, link k's end and C in link 2's plane (y = 0).
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    tcp: Vector3<f64>,
    k_end: Vector3<f64>,
    c_link2: Vector3<f64>,
    /// Length of link k between C and the end-effector.
    lkk: f64,
    s1: f64,
    c1: f64,
}

impl PoseGeometry {
    fn new(p0: f64, p1: f64, p4: f64) -> Self {
        let r0 = rz(p0);
        let at = |x: f64, y: f64, z: f64| r0 * Vector3::new(x, y, z);
        let (s1, c1) = p1.sin_cos();
        let (s4, c4) = p4.sin_cos();
        let f1 = r0 * ry(-p1);
        let f4 = r0 * ry(-p4);
        let e4 = f4.column(0).into_owned();
        let a = at(L1 * c1, 0.0, L1 * s1);
        let tcp = at(L1 * c1 + LK * c4, 0.0, L1 * s1 + LK * s4);
        PoseGeometry {
            r0,
            f1,
            f4,
            e1: f1.column(0).into_owned(),
            e4,
            a,
            b: at(L4 * c4, Y_LINK3, L4 * s4),
            c: at(L1 * c1 + L2 * c4, Y_LINK3, L1 * s1 + L2 * s4),
            tcp,
            k_end: tcp - e4 * L_TCP,
            c_link2: a + e4 * L2,
            lkk: LK - L2 - L_TCP,
            s1,
            c1,
        }
    }

    /// A point of the arm plane (x radial, y normal, z up) rotated by phi0.
    fn at(&self, x: f64, y: f64, z: f64) -> Vector3<f64> {
        self.r0 * Vector3::new(x, y, z)
    }

    /// Joint A on link 1's side (link 1 is offset by `Y_LINK1` from the arm plane).
    fn joint_a(&self) -> Vector3<f64> {
        self.a + self.r0 * Vector3::new(0.0, Y_LINK1, 0.0)
    }

    fn nodes(&self) -> Vec<Node> {
        let n = |name: &str, p: Vector3<f64>, fixed: bool| Node {
            name: name.to_string(),
            position: p,
            fixed: [fixed; 6],
        };
        vec![
            n("base", self.at(0.0, 0.0, -0.1885), true),
            n("d0", self.at(0.0, 0.0, -0.1885), false),
            n("carrier", self.at(0.0, 0.0, 0.0), false),
            n("link1.a0", self.at(0.0, Y_LINK1, 0.0), false),
            n("link1.a", self.joint_a(), false),
            n("link2.a", self.a, false),
            n("link2.c", self.c_link2, false),
            n("linkk.end", self.k_end, false),
            n("link4.b0", self.at(0.0, Y_LINK3, 0.0), false),
            n("link4.b", self.b, false),
            n("link3.b", self.b, false),
            n("link3.c", self.c, false),
            n("tcp", self.tcp, false),
        ]
    }
}

/// The members of a pose in assembly order.
#[derive(Default)]
struct Members(Vec<Member>);

impl Members {
    fn add(
        &mut self,
        name: &str,
        group: &str,
        nodes: (usize, usize),
        at: Vector3<f64>,
        frame: Matrix3<f64>,
        e: Arc<dyn Element>,
    ) {
        self.0.push(Member::new(name, group, nodes, at, frame, e));
    }

    /// The two bearings of a joint, half a span to either side of `y` in the arm plane.
    fn bearing_pair(
        &mut self,
        joint: &str,
        nodes: (usize, usize),
        centre: impl Fn(f64) -> Vector3<f64>,
        frame: Matrix3<f64>,
        bearing: &Arc<dyn Element>,
    ) {
        for (i, dy) in [BEARING_HALF_SPAN, -BEARING_HALF_SPAN]
            .into_iter()
            .enumerate()
        {
            self.add(
                &format!("joint {joint} bearing {}", i + 1),
                "joints",
                nodes,
                centre(dy),
                frame,
                bearing.clone(),
            );
        }
    }
}

/// A drive: stiff about its own axis (local y) only, free otherwise (the bearings carry the
/// rest).
fn drive(k: f64) -> Arc<dyn Element> {
    Arc::new(Predefined {
        k: [
            Stiffness::FREE,
            Stiffness::FREE,
            Stiffness::FREE,
            Stiffness::FREE,
            Stiffness::Value(k),
            Stiffness::FREE,
        ],
    })
}

fn beam(length: f64, section: SectionProperties, e: f64, g: f64) -> Arc<dyn Element> {
    Arc::new(Beam {
        length,
        e,
        g,
        section,
        shear_factor: 1.0,
    })
}

/// Links 2 and k: aluminium rectangular tube 40 x 60 mm, 2 mm wall (Table 9-4).
fn link2_section() -> SectionProperties {
    Section::Rectangular {
        b: 0.040,
        h: 0.060,
        t: 0.002,
    }
    .properties()
}

/// Link 3: round tube 13 mm, 2 mm wall (Table 9-4).
fn link3_section() -> SectionProperties {
    Section::Round { d: 0.013, t: 0.002 }.properties()
}

impl ArmStiffness {
    /// The structure for joints `q = [phi0, phi1, phi4]` (rad, nominal geometry).
    pub fn pose(&self, q: &[f64], cfg: ArmConfig) -> Result<ArmPose, StiffnessError> {
        if q.len() != 3 || q.iter().any(|v| !v.is_finite()) {
            return Err(StiffnessError::Invalid(
                "the arm pose needs three finite joint angles".into(),
            ));
        }
        let g = PoseGeometry::new(q[0], q[1], q[2]);
        let mut m = Members::default();
        self.base_members(&g, cfg, &mut m);
        self.link1_members(&g, &mut m);
        self.link2_members(&g, &mut m);
        self.link4_members(&g, &mut m);
        if !cfg.without_link3 {
            self.link3_members(&g, &mut m);
        }
        let (point_masses, beam_weights) = self.gravity_masses(&g, cfg);
        Ok(ArmPose {
            structure: Structure {
                nodes: g.nodes(),
                members: m.0,
            },
            point_masses,
            beam_weights,
            tcp: g.tcp,
            joint_a: g.joint_a(),
            joint_b: g.b,
        })
    }

    /// Drive D0 (the turn about the vertical axis) and link 5, the carrier's column.
    fn base_members(&self, g: &PoseGeometry, cfg: ArmConfig, m: &mut Members) {
        use node::*;
        let d0 = if cfg.d0_fixed || cfg.link5_fixed {
            fixed_all([None; 6])
        } else {
            fixed_all([
                None,
                None,
                None,
                Some(self.d0_krx),
                Some(self.d0_kry),
                Some(self.d0_krz),
            ])
        };
        m.add(
            "drive D0",
            "base",
            (BASE, D0),
            g.at(0.0, 0.0, -0.1885),
            g.r0,
            d0,
        );
        let link5 = if cfg.link5_fixed {
            fixed_all([None; 6])
        } else {
            fixed_all([
                Some(self.link5_kx),
                None,
                Some(self.link5_kz),
                None,
                None,
                None,
            ])
        };
        m.add(
            "link 5",
            "base",
            (D0, CARRIER),
            g.at(0.0, 0.0, -0.177),
            g.r0,
            link5,
        );
    }

    /// Drive 1, joint A0's bearings, link 1 and joint A's bearings.
    fn link1_members(&self, g: &PoseGeometry, m: &mut Members) {
        use node::*;
        m.add(
            "drive 1",
            "actuators",
            (CARRIER, LINK1_A0),
            g.at(0.0, Y_LINK1, 0.0),
            g.f1,
            drive(self.drive1_k),
        );
        let b3807: Arc<dyn Element> = Arc::new(self.bearing_3807.clone());
        m.bearing_pair(
            "A0",
            (CARRIER, LINK1_A0),
            |dy| g.at(0.0, Y_LINK1 + dy, 0.0),
            g.f1,
            &b3807,
        );
        let sec1 = Section::Rectangular {
            b: 0.050,
            h: 0.070,
            t: self.link1_t,
        }
        .properties();
        m.add(
            "link 1",
            "links",
            (LINK1_A0, LINK1_A),
            g.at(L1 / 2.0 * g.c1, Y_LINK1, L1 / 2.0 * g.s1),
            g.f1,
            beam(L1, sec1, self.e_links, self.g_links),
        );
        m.bearing_pair(
            "A",
            (LINK1_A, LINK2_A),
            |dy| g.a + g.r0 * Vector3::new(0.0, Y_LINK1 + dy, 0.0),
            g.f1,
            &b3807,
        );
    }

    /// Link 2, link k and the end-effector (the gripper's stiffness, to the TCP).
    fn link2_members(&self, g: &PoseGeometry, m: &mut Members) {
        use node::*;
        let sec2 = link2_section();
        m.add(
            "link 2",
            "links",
            (LINK2_A, LINK2_C),
            g.a + g.e4 * (L2 / 2.0),
            g.f4,
            beam(L2, sec2, self.e_links, self.g_links),
        );
        m.add(
            "link k",
            "links",
            (LINK2_C, LINKK_END),
            g.c_link2 + g.e4 * (g.lkk / 2.0),
            g.f4,
            beam(g.lkk, sec2, self.e_links, self.g_links),
        );
        m.add(
            "end-effector",
            "end-effector",
            (LINKK_END, TCP),
            g.tcp,
            g.f4,
            Arc::new(self.gripper.clone()),
        );
    }

    /// Drive 4, joint B0's bearings and link 4 (a predefined element, Table 9-4).
    fn link4_members(&self, g: &PoseGeometry, m: &mut Members) {
        use node::*;
        m.add(
            "drive 4",
            "actuators",
            (CARRIER, LINK4_B0),
            g.at(0.0, Y_LINK3, 0.0),
            g.f4,
            drive(self.drive4_k),
        );
        let b3807: Arc<dyn Element> = Arc::new(self.bearing_3807.clone());
        m.bearing_pair(
            "B0",
            (CARRIER, LINK4_B0),
            |dy| g.at(0.0, Y_LINK3 + dy, 0.0),
            g.f4,
            &b3807,
        );
        let [kx, ky, kz] = self.link4_k;
        m.add(
            "link 4",
            "links",
            (LINK4_B0, LINK4_B),
            g.b,
            g.f4,
            fixed_all([Some(kx), Some(ky), Some(kz), None, None, None]),
        );
    }

    /// Joint B, link 3 and joint C: the parallelogram's closing side.
    fn link3_members(&self, g: &PoseGeometry, m: &mut Members) {
        use node::*;
        let pivot: Arc<dyn Element> = Arc::new(self.bearing_pivot.clone());
        m.add(
            "joint B",
            "joints",
            (LINK4_B, LINK3_B),
            g.b,
            g.f1,
            pivot.clone(),
        );
        m.add(
            "link 3",
            "links",
            (LINK3_B, LINK3_C),
            g.b + g.e1 * (L3 / 2.0),
            g.f1,
            beam(L3, link3_section(), self.e_link3, self.g_link3),
        );
        m.add("joint C", "joints", (LINK3_C, LINK2_C), g.c, g.f4, pivot);
    }

    /// Gravity (section 5.5): joints as point masses, links as beam weights.
    fn gravity_masses(
        &self,
        g: &PoseGeometry,
        cfg: ArmConfig,
    ) -> (Vec<PointMass>, Vec<BeamWeight>) {
        use node::*;
        let rect_mass = |b: f64, h: f64, t: f64, l: f64| 2.0 * (b + h) * t * l * self.rho_links;
        let mut point_masses = vec![
            PointMass {
                node: LINK1_A,
                point: g.joint_a(),
                mass_kg: self.mass_joint_a,
            },
            PointMass {
                node: LINKK_END,
                point: g.k_end + g.e4 * (L_TCP / 2.0),
                mass_kg: self.mass_end_effector,
            },
        ];
        let mut beam_weights = vec![
            BeamWeight {
                nodes: (LINK1_A0, LINK1_A),
                end1: g.at(0.0, Y_LINK1, 0.0),
                end2: g.joint_a(),
                mass_kg: rect_mass(0.05, 0.07, self.link1_t, L1),
            },
            BeamWeight {
                nodes: (LINK2_A, LINK2_C),
                end1: g.a,
                end2: g.c_link2,
                mass_kg: rect_mass(0.04, 0.06, 0.002, L2),
            },
            BeamWeight {
                nodes: (LINK2_C, LINKK_END),
                end1: g.c_link2,
                end2: g.k_end,
                mass_kg: rect_mass(0.04, 0.06, 0.002, g.lkk),
            },
            BeamWeight {
                nodes: (LINK4_B0, LINK4_B),
                end1: g.at(0.0, Y_LINK3, 0.0),
                end2: g.b,
                mass_kg: self.mass_link4,
            },
        ];
        if !cfg.without_link3 {
            point_masses.push(PointMass {
                node: LINK3_B,
                point: g.b,
                mass_kg: self.mass_joint_b,
            });
            point_masses.push(PointMass {
                node: LINK3_C,
                point: g.c,
                mass_kg: self.mass_joint_c,
            });
            beam_weights.push(BeamWeight {
                nodes: (LINK3_B, LINK3_C),
                end1: g.b,
                end2: g.c,
                mass_kg: link3_section().a * L3 * self.rho_link3,
            });
        }
        (point_masses, beam_weights)
    }
}

impl ArmPose {
    /// Gravity loads of the pose (section 5.5).
    pub fn gravity_loads(&self) -> Vec<NodeLoad> {
        gravity::gravity_loads(&self.point_masses, &self.beam_weights, &gravity::gravity())
    }

    /// Displacement (m) of the TCP for loads.
    pub fn tcp_displacement(
        &self,
        loads: &[NodeLoad],
        opts: &SolveOptions,
    ) -> Result<Vector3<f64>, StiffnessError> {
        let sol = self.structure.solve(loads, opts)?;
        Ok(sol.translation_at(&self.structure, node::TCP, &self.tcp))
    }
}

/// Sag of the TCP under the arm's own weight (m, arm base frame) for joints `q` (rad): the
/// gravity loads of section 5.5 through the stiffness model, 3 solves (fig. 5-9). Pure and
/// independent per pose, so a caller can map many poses in parallel.
pub fn gravity_sag(arm: &ArmStiffness, q: &[f64]) -> Result<Vector3<f64>, StiffnessError> {
    let pose = arm.pose(q, ArmConfig::default())?;
    pose.tcp_displacement(&pose.gravity_loads(), &SolveOptions::default())
}

/// One identification load case (Annex 9.6, Table 9-5) and its measurement (Annex 9.7,
/// Table 9-6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadCase {
    pub case: u32,
    /// Joints phi0, phi1, phi4 in degrees (a "-" of the table, the joint of the chain that
    /// does not carry the load once link 3 is removed, is taken as 90 deg for phi1 and 0 deg
    /// for phi4).
    pub joints_deg: [f64; 3],
    pub config: ArmConfig,
    /// Where the force acts and the displacement is measured.
    pub at: LoadPoint,
    /// Force, N (global axes).
    pub force: [f64; 3],
    /// Measured direction (0 x, 1 y, 2 z).
    pub axis: usize,
    pub measured_mm: f64,
    /// The thesis' modelled value (Table 9-6).
    pub thesis_modelled_mm: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadPoint {
    JointA,
    JointB,
    Tcp,
}

/// The reading of the rigid connection used by [`load_cases`]: only drive D0 bridged. Over
/// load cases 1-4 (which neither the gripper nor link 3 enter) the best exponents give R =
/// 0.366 with this reading and 0.965 with link 5 bridged too: case 1 needs link 5's
/// compliance (1.835 mm with it, 1.754 without, measured 1.90) and so does case 3 (0.111 mm
/// against 0.031, measured 0.16). Section 5.4.1's "This allows for the determination of
/// K_link 5 from the measured displacements without fixation" can be read either way.
pub const LOAD_CASE_READING: FixationReading = FixationReading::DriveD0;

/// The eight load cases of Table 9-5 / 9-6 with the reading of the rigid connection that
/// the models uses ([`LOAD_CASE_READING`]).
pub fn load_cases() -> Vec<LoadCase> {
    load_cases_read_as(LOAD_CASE_READING)
}

/// The eight load cases of Table 9-5 / 9-6, the rigid connection of cases 1, 3, 5, 6 read as
/// `reading`. Force signs follow the measured displacement (the OCR drops some signs).
pub fn load_cases_read_as(reading: FixationReading) -> Vec<LoadCase> {
    let lc = |case, q: [f64; 3], without_link3, d0_fixed, at, force, axis, m, t| LoadCase {
        case,
        joints_deg: q,
        config: ArmConfig {
            without_link3,
            d0_fixed,
            link5_fixed: d0_fixed && reading == FixationReading::DriveD0AndLink5,
        },
        at,
        force,
        axis,
        measured_mm: m,
        thesis_modelled_mm: t,
    };
    use LoadPoint::*;
    vec![
        lc(
            1,
            [0.0, 90.0, 0.0],
            true,
            true,
            JointA,
            [-98.1, 0.0, 0.0],
            0,
            -1.90,
            -1.870,
        ),
        lc(
            2,
            [0.0, 90.0, 0.0],
            true,
            false,
            JointA,
            [-98.1, 0.0, 0.0],
            0,
            -2.36,
            -2.333,
        ),
        lc(
            3,
            [0.0, 90.0, 0.0],
            true,
            true,
            JointB,
            [0.0, 0.0, 98.1],
            2,
            0.16,
            0.183,
        ),
        lc(
            4,
            [0.0, 90.0, 0.0],
            true,
            false,
            JointB,
            [0.0, 0.0, 98.1],
            2,
            0.18,
            0.210,
        ),
        lc(
            5,
            [0.0, 90.0, 0.0],
            false,
            true,
            Tcp,
            [0.0, 0.0, 46.66],
            2,
            2.82,
            2.775,
        ),
        lc(
            6,
            [0.0, 90.0, 0.0],
            false,
            true,
            Tcp,
            [46.66, 0.0, 0.0],
            0,
            0.89,
            0.956,
        ),
        lc(
            7,
            [0.0, 90.0, 0.0],
            false,
            false,
            Tcp,
            [0.0, -11.53, 0.0],
            1,
            -0.98,
            -0.981,
        ),
        lc(
            8,
            [0.0, 90.0, 0.0],
            false,
            false,
            Tcp,
            [0.0, 11.53, 0.0],
            1,
            1.00,
            0.981,
        ),
    ]
}

/// Modelled displacement (mm) of a load case.
pub fn model_load_case(arm: &ArmStiffness, c: &LoadCase) -> Result<f64, StiffnessError> {
    let q = c.joints_deg.map(f64::to_radians);
    let pose = arm.pose(&q, c.config)?;
    let (n, p) = match c.at {
        LoadPoint::JointA => (node::LINK1_A, pose.joint_a),
        LoadPoint::JointB => (node::LINK4_B, pose.joint_b),
        LoadPoint::Tcp => (node::TCP, pose.tcp),
    };
    let load = NodeLoad {
        node: n,
        force: Vector3::from(c.force),
        moment: Vector3::zeros(),
        point: Some(p),
    };
    let sol = pose.structure.solve(&[load], &SolveOptions::default())?;
    Ok(sol.translation_at(&pose.structure, n, &p)[c.axis] * 1e3)
}
