//! The PARAGRIP arm: serial model (thesis eq. 4.5, 4.6) and hybrid model with the real
//! four-bar closure (eq. 4.35, 4.38, Annex 9.1), nominal inverse kinematics, the workspace and
//! the ISO 9283 reference points (Table 4-4).
//!
//! Conventions (frames, parameter order, units) are those of `shared/spec/KINEMATICS.md`.

use nalgebra::Vector3;
use num_dual::DualNum;

use crate::differentiable_model_methods;
use crate::model::{Differentiable, Model, Observation};
use crate::params::{ParamSpec, Unit};

/// Nominal link lengths in metres (KINEMATICS.md, thesis Figure 3-4).
pub const L1: f64 = 0.350;
pub const L2: f64 = 0.150;
pub const L3: f64 = 0.350;
pub const L4: f64 = 0.150;
pub const LK: f64 = 0.6293;

/// Joint names of the arm; CSV columns are `phi0_deg`, `phi1_deg`, `phi4_deg`.
pub const JOINTS: [&str; 3] = ["phi0", "phi1", "phi4"];

/// Whether a model is the PARAGRIP arm (its joints are [`JOINTS`]): the one place that
/// decides which file layout, workspace and effect library a model takes.
pub fn is_paragrip(model: &dyn crate::Model) -> bool {
    model.joint_names() == JOINTS
}

/// EN ISO 9283 reference points for the arm, mm in frame 0A (thesis Table 4-4).
pub const REFERENCE_POINTS_MM: [[f64; 3]; 5] = [
    [500.0, 0.0, 506.0],
    [700.0, -320.0, 366.0],
    [700.0, 320.0, 366.0],
    [300.0, 320.0, 600.0],
    [300.0, -320.0, 600.0],
];

fn rotated_and_offset<D: DualNum<f64> + Copy>(
    q0: D,
    v: [D; 3],
    dalpha: D,
    dbeta: D,
    t: [D; 3],
) -> [D; 3] {
    // r = Rx(dbeta) Ry(dalpha) Rz(q0) v + t   (eq. 4.5 / 4.38)
    let (s0, c0) = q0.sin_cos();
    let a = [c0 * v[0] - s0 * v[1], s0 * v[0] + c0 * v[1], v[2]];
    let (sa, ca) = dalpha.sin_cos();
    let b = [ca * a[0] + sa * a[2], a[1], -sa * a[0] + ca * a[2]];
    let (sb, cb) = dbeta.sin_cos();
    let c = [b[0], cb * b[1] - sb * b[2], sb * b[1] + cb * b[2]];
    [c[0] + t[0], c[1] + t[1], c[2] + t[2]]
}

fn deg(name: &str, typical: f64, description: &str) -> ParamSpec {
    ParamSpec::new(name, Unit::Deg, typical, description)
}

fn mm(name: &str, typical: f64, description: &str) -> ParamSpec {
    ParamSpec::new(name, Unit::Mm, typical, description)
}

/// The arm's stick figure in the order A0 (main axis joint), A (end of link 1), C (end of
/// link 2 at the parallelogram), TCP, B (end of link 4): link 1 is A0-A, link 2 A-C-TCP,
/// link 3 B-C, link 4 A0-B. `phi2` is the passive angle of link 2 (phi4 for the ideal
/// parallelogram). `p` and `q` are SI; lengths are the model's own.
#[allow(clippy::too_many_arguments)]
fn linkage_points(
    q: &[f64],
    offsets: [f64; 3],
    lengths: [f64; 5],
    phi2: f64,
    xaxis: f64,
    ytcp: f64,
    tilt: [f64; 2],
    t: [f64; 3],
) -> Vec<Vector3<f64>> {
    let [l1, l2, _l3, l4, lk] = lengths;
    let q0 = q[0] + offsets[0];
    let q1 = q[1] + offsets[1];
    let q4 = q[2] + offsets[2];
    let a = [l1 * q1.cos(), l1 * q1.sin()];
    let planar = [
        [0.0, 0.0],
        a,
        [a[0] + l2 * phi2.cos(), a[1] + l2 * phi2.sin()],
        [a[0] + lk * phi2.cos(), a[1] + lk * phi2.sin()],
        [l4 * q4.cos(), l4 * q4.sin()],
    ];
    planar
        .iter()
        .enumerate()
        .map(|(k, r)| {
            // Only the TCP carries the out-of-plane offset.
            let y = if k == 3 { ytcp } else { 0.0 };
            let v = rotated_and_offset(q0, [r[0] + xaxis, y, r[1]], tilt[0], tilt[1], t);
            Vector3::new(v[0], v[1], v[2])
        })
        .collect()
}

/// Serial model of the arm: ideal parallelogram, 11 parameters (eq. 4.6).
#[derive(Debug, Clone)]
pub struct SerialModel {
    specs: Vec<ParamSpec>,
}

impl Default for SerialModel {
    fn default() -> Self {
        Self::new()
    }
}

impl SerialModel {
    pub fn new() -> Self {
        // Typical magnitudes from the thesis' identified arms (Table 9-3).
        let specs = vec![
            deg("dphi0", 0.15, "offset of the main axis encoder D0"),
            deg("dphi1", 0.2, "offset of the link-1 encoder"),
            deg("dphi4", 0.2, "offset of the link-4 encoder"),
            mm("dl1", 1.0, "length of link 1 (A0-A)"),
            mm("dlk", 1.0, "distance from A to the TCP along link 2"),
            mm("dx", 1.0, "arm frame offset in x"),
            mm("dy", 1.0, "arm frame offset in y"),
            mm("dz", 1.0, "arm frame offset in z"),
            mm("dytcp", 0.3, "TCP offset normal to the arm plane"),
            deg("dalpha", 0.1, "tilt of the main axis about y"),
            deg("dbeta", 0.15, "tilt of the main axis about x"),
        ];
        SerialModel { specs }
    }
}

impl Differentiable for SerialModel {
    fn eval<D: DualNum<f64> + Copy>(&self, p: &[D], q: &[D], _obs: &Observation) -> [D; 3] {
        let q0 = q[0] + p[0];
        let q1 = q[1] + p[1];
        let q4 = q[2] + p[2];
        let l1 = p[3] + L1;
        let lk = p[4] + LK;
        let (s1, c1) = q1.sin_cos();
        let (s4, c4) = q4.sin_cos();
        let v = [l1 * c1 + lk * c4, p[8], l1 * s1 + lk * s4];
        rotated_and_offset(q0, v, p[9], p[10], [p[5], p[6], p[7]])
    }
}

impl Model for SerialModel {
    fn name(&self) -> &str {
        "serial"
    }
    fn parameters(&self) -> &[ParamSpec] {
        &self.specs
    }
    fn joint_names(&self) -> Vec<String> {
        JOINTS.iter().map(|s| s.to_string()).collect()
    }
    differentiable_model_methods!();
    fn encoder_noise(&self) -> Vec<f64> {
        crate::simulate::ENCODER_NOISE_DEG
            .iter()
            .map(|d| d.to_radians())
            .collect()
    }
    fn nominal_inverse(&self, target: &Vector3<f64>) -> Option<Vec<f64>> {
        nominal_inverse(target)
    }
    fn boxed_clone(&self) -> Option<Box<dyn Model>> {
        Some(Box::new(self.clone()))
    }
    fn linkage(&self, p: &[f64], q: &[f64]) -> Vec<Vector3<f64>> {
        if p.len() != self.specs.len() || q.len() != 3 {
            return Vec::new();
        }
        linkage_points(
            q,
            [p[0], p[1], p[2]],
            [p[3] + L1, L2, L3, L4, p[4] + LK],
            q[2] + p[2],
            0.0,
            p[8],
            [p[9], p[10]],
            [p[5], p[6], p[7]],
        )
    }
}

/// Hybrid model of the arm: the parallelogram as a general four-bar linkage, 14 identified
/// parameters (eq. 4.35) plus `dl4`, fixed by default because `dl2` and `dl4` are redundant
/// (eq. 4.34); freeing both is reported by the rank analysis.
#[derive(Debug, Clone)]
pub struct HybridModel {
    specs: Vec<ParamSpec>,
}

impl Default for HybridModel {
    fn default() -> Self {
        Self::new()
    }
}

/// Index of the hybrid model's parameters (KINEMATICS.md order; `DL4` appended).
pub mod hybrid_index {
    pub const DPHI0: usize = 0;
    pub const DPHI1: usize = 1;
    pub const DPHI4: usize = 2;
    pub const DL1: usize = 3;
    pub const DL2: usize = 4;
    pub const DL3: usize = 5;
    pub const DLK: usize = 6;
    pub const DX: usize = 7;
    pub const DY: usize = 8;
    pub const DZ: usize = 9;
    pub const DYTCP: usize = 10;
    pub const DALPHA: usize = 11;
    pub const DBETA: usize = 12;
    pub const DXAXIS: usize = 13;
    pub const DL4: usize = 14;
}

impl HybridModel {
    pub fn new() -> Self {
        // Typical magnitudes from the thesis' identified arms (Tables 9-1, 9-2).
        let specs = vec![
            deg("dphi0", 0.15, "offset of the main axis encoder D0"),
            deg("dphi1", 0.3, "offset of the link-1 encoder"),
            deg("dphi4", 0.3, "offset of the link-4 encoder"),
            mm("dl1", 0.5, "length of link 1 (A0-A)"),
            mm("dl2", 0.15, "length of link 2 (A-C)"),
            mm("dl3", 0.5, "length of link 3 (B-C)"),
            mm("dlk", 0.5, "distance from A to the TCP along link 2"),
            mm("dx", 1.0, "arm frame offset in x"),
            mm("dy", 1.0, "arm frame offset in y"),
            mm("dz", 1.0, "arm frame offset in z"),
            mm("dytcp", 0.5, "TCP offset normal to the arm plane"),
            deg("dalpha", 0.1, "tilt of the main axis about y"),
            deg("dbeta", 0.15, "tilt of the main axis about x"),
            mm(
                "dxaxis",
                0.5,
                "offset of the arm plane frame from the main axis",
            ),
            mm(
                "dl4",
                0.15,
                "length of link 4 (B0-B); redundant with dl2 (eq. 4.34)",
            )
            .fixed_by_default(),
        ];
        HybridModel { specs }
    }
}

/// Passive joint angle phi2 of the general four-bar linkage (Annex 9.1, eq. 9.4-9.7):
/// A cos(phi2) + B sin(phi2) = C, the branch nearest `q4` (the ideal parallelogram has
/// phi2 = phi4). Non-finite when the linkage cannot close.
pub fn four_bar_phi2<D: DualNum<f64> + Copy>(l1: D, l2: D, l3: D, l4: D, q1: D, q4: D) -> D {
    let (s1, c1) = q1.sin_cos();
    let (s4, c4) = q4.sin_cos();
    let a = (l1 * c1 - l4 * c4) * l2 * 2.0;
    let b = (l1 * s1 - l4 * s4) * l2 * 2.0;
    let c = l3 * l3 - l1 * l1 - l2 * l2 - l4 * l4 + l1 * l4 * (q1 - q4).cos() * 2.0;
    let base = b.atan2(a);
    let h = (a * a + b * b).sqrt();
    let delta = (c / h).acos();
    let plus = base + delta;
    let minus = base - delta;
    let dist = |x: D| wrap_angle(x.re() - q4.re()).abs();
    if dist(plus) <= dist(minus) {
        plus
    } else {
        minus
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x > std::f64::consts::PI {
        x -= two_pi;
    } else if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

impl Differentiable for HybridModel {
    fn eval<D: DualNum<f64> + Copy>(&self, p: &[D], q: &[D], _obs: &Observation) -> [D; 3] {
        use hybrid_index::*;
        let q0 = q[0] + p[DPHI0];
        let q1 = q[1] + p[DPHI1];
        let q4 = q[2] + p[DPHI4];
        let l1 = p[DL1] + L1;
        let l2 = p[DL2] + L2;
        let l3 = p[DL3] + L3;
        let l4 = p[DL4] + L4;
        let lk = p[DLK] + LK;
        let phi2 = four_bar_phi2(l1, l2, l3, l4, q1, q4);
        let (s1, c1) = q1.sin_cos();
        let (s2, c2) = phi2.sin_cos();
        let v = [l1 * c1 + lk * c2 + p[DXAXIS], p[DYTCP], l1 * s1 + lk * s2];
        rotated_and_offset(q0, v, p[DALPHA], p[DBETA], [p[DX], p[DY], p[DZ]])
    }
}

impl HybridModel {
    /// The passive angle phi2 (rad) for parameters `p` (SI) and joints `q` (rad).
    pub fn phi2(&self, p: &[f64], q: &[f64]) -> f64 {
        use hybrid_index::*;
        four_bar_phi2(
            p[DL1] + L1,
            p[DL2] + L2,
            p[DL3] + L3,
            p[DL4] + L4,
            q[1] + p[DPHI1],
            q[2] + p[DPHI4],
        )
    }
}

impl Model for HybridModel {
    fn name(&self) -> &str {
        "hybrid"
    }
    fn parameters(&self) -> &[ParamSpec] {
        &self.specs
    }
    fn joint_names(&self) -> Vec<String> {
        JOINTS.iter().map(|s| s.to_string()).collect()
    }
    differentiable_model_methods!();
    fn encoder_noise(&self) -> Vec<f64> {
        crate::simulate::ENCODER_NOISE_DEG
            .iter()
            .map(|d| d.to_radians())
            .collect()
    }
    fn nominal_inverse(&self, target: &Vector3<f64>) -> Option<Vec<f64>> {
        nominal_inverse(target)
    }
    fn boxed_clone(&self) -> Option<Box<dyn Model>> {
        Some(Box::new(self.clone()))
    }
    fn linkage(&self, p: &[f64], q: &[f64]) -> Vec<Vector3<f64>> {
        use hybrid_index::*;
        if p.len() != self.specs.len() || q.len() != 3 {
            return Vec::new();
        }
        linkage_points(
            q,
            [p[DPHI0], p[DPHI1], p[DPHI4]],
            [
                p[DL1] + L1,
                p[DL2] + L2,
                p[DL3] + L3,
                p[DL4] + L4,
                p[DLK] + LK,
            ],
            self.phi2(p, q),
            p[DXAXIS],
            p[DYTCP],
            [p[DALPHA], p[DBETA]],
            [p[DX], p[DY], p[DZ]],
        )
    }
}

/// Nominal inverse kinematics (KINEMATICS.md): phi0 = atan2(y, x); in the arm plane
/// (rho, z) the two-link solution with phi1 > phi4. Angles in rad, target in m.
pub fn nominal_inverse(target: &Vector3<f64>) -> Option<Vec<f64>> {
    let phi0 = target.y.atan2(target.x);
    let rho = target.x.hypot(target.y);
    let z = target.z;
    let d2 = rho * rho + z * z;
    let cos_gamma = (d2 - L1 * L1 - LK * LK) / (2.0 * L1 * LK);
    if !(-1.0..=1.0).contains(&cos_gamma) {
        return None;
    }
    // gamma = phi1 - phi4 >= 0 picks the branch with phi1 > phi4.
    let gamma = cos_gamma.acos();
    let phi4 = z.atan2(rho) - (L1 * gamma.sin()).atan2(L1 * gamma.cos() + LK);
    let phi1 = phi4 + gamma;
    Some(vec![phi0, phi1, phi4])
}

/// Joint limits of the arm's workspace, in degrees. The thesis gives no numeric limits; these
/// cover its identification and reference points (Figures 4-14, 4-15, Table 4-4) and keep the
/// parallelogram away from its flat positions (phi1 - phi4 near 0 or 180 deg).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    pub phi0_deg: (f64, f64),
    pub phi1_deg: (f64, f64),
    pub phi4_deg: (f64, f64),
    /// Allowed range of phi1 - phi4.
    pub spread_deg: (f64, f64),
}

impl Default for Workspace {
    fn default() -> Self {
        Workspace {
            phi0_deg: (-50.0, 50.0),
            phi1_deg: (60.0, 150.0),
            phi4_deg: (-20.0, 45.0),
            spread_deg: (40.0, 140.0),
        }
    }
}

impl Workspace {
    pub fn contains_deg(&self, q: &[f64]) -> bool {
        let inside = |x: f64, r: (f64, f64)| x >= r.0 - 1e-9 && x <= r.1 + 1e-9;
        q.len() == 3
            && inside(q[0], self.phi0_deg)
            && inside(q[1], self.phi1_deg)
            && inside(q[2], self.phi4_deg)
            && inside(q[1] - q[2], self.spread_deg)
    }

    /// `n` uniformly random joint poses (deg) inside the workspace, reproducible by seed.
    pub fn random_deg(&self, n: usize, seed: u64) -> Vec<[f64; 3]> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let q = [
                rng.random_range(self.phi0_deg.0..=self.phi0_deg.1),
                rng.random_range(self.phi1_deg.0..=self.phi1_deg.1),
                rng.random_range(self.phi4_deg.0..=self.phi4_deg.1),
            ];
            if self.contains_deg(&q) {
                out.push(q);
            }
        }
        out
    }

    /// A regular grid of joint poses (deg) inside the workspace, about `n` of them.
    pub fn grid_deg(&self, n: usize) -> Vec<[f64; 3]> {
        // Per axis count k with k^3 * (fraction inside) ~ n; the spread limit removes about a
        // quarter of the box, so oversample a little and trim.
        let mut k = ((n as f64).cbrt().ceil() as usize).max(2);
        loop {
            let pts = self.grid_with(k);
            if pts.len() >= n || k > 200 {
                return pts;
            }
            k += 1;
        }
    }

    fn grid_with(&self, k: usize) -> Vec<[f64; 3]> {
        let lin = |r: (f64, f64), i: usize| r.0 + (r.1 - r.0) * i as f64 / (k - 1) as f64;
        let mut out = Vec::new();
        for i in 0..k {
            for j in 0..k {
                for l in 0..k {
                    let q = [
                        lin(self.phi0_deg, i),
                        lin(self.phi1_deg, j),
                        lin(self.phi4_deg, l),
                    ];
                    if self.contains_deg(&q) {
                        out.push(q);
                    }
                }
            }
        }
        out
    }
}

/// Planar boundary positions (phi1, phi4) in degrees: far-low, far-high, top, near-high,
/// near-low, bottom of the arm plane's workspace.
const PLANAR_BOUNDARY_DEG: [[f64; 2]; 6] = [
    [65.0, -12.0],
    [72.0, 32.0],
    [100.0, 43.0],
    [145.0, 38.0],
    [140.0, 2.0],
    [100.0, -18.0],
];

/// A thesis-style manual set of identification poses at the workspace boundaries (section
/// 4.6, Figure 4-15): spread nearly symmetric to the x axis and evenly over the boundary,
/// avoiding clusters. 15 poses for the hybrid model, 12 for the serial. Degrees.
pub fn boundary_poses_deg(count: usize) -> Vec<[f64; 3]> {
    let phi0s: &[f64] = if count <= 12 {
        &[-40.0, -14.0, 14.0, 40.0]
    } else {
        &[-42.0, -21.0, 0.0, 21.0, 42.0]
    };
    let n = phi0s.len();
    let per = count.div_ceil(n).max(1);
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        let i = (k / per).min(n - 1);
        // Mirror the planar positions about phi0 = 0, so the set is symmetric to the x axis.
        let mirrored = i.min(n - 1 - i);
        let planar = PLANAR_BOUNDARY_DEG[(mirrored * per + k % per) % PLANAR_BOUNDARY_DEG.len()];
        out.push([phi0s[i], planar[0], planar[1]]);
    }
    out
}

/// The reference poses (deg) of Table 4-4 by nominal inverse kinematics.
pub fn reference_poses_deg() -> Vec<[f64; 3]> {
    REFERENCE_POINTS_MM
        .iter()
        .filter_map(|p| {
            nominal_inverse(&(Vector3::new(p[0], p[1], p[2]) * 1e-3))
                .map(|q| [q[0].to_degrees(), q[1].to_degrees(), q[2].to_degrees()])
        })
        .collect()
}
