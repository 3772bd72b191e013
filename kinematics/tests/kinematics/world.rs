//! A second simulator of the PARAGRIP arm, for tests that must not share code with the model
//! being fitted: the four-bar closure, the rotations and every effect are written out here
//! again from `shared/spec/KINEMATICS.md` and the physics of the effect, not taken from
//! `kinematics::paragrip`, `kinematics::effects` or `kinematics::simulate`. The campaign
//! leaves it as CSV text and reaches the code under test through `parse_campaign`, the path
//! a lab's file takes.
//!
//! The physics differs from the library's parametrisation on purpose where a real arm does:
//! gravity is lumped drive compliances under the link weights plus a tilt of the base bearing
//! under the overturning moment (not the stiffness model's sag), thermal expansion stretches
//! the links (not the whole position vector), backlash leaves the link short of the commanded
//! angle on the side it came from.
//!
//! Two campaign designs:
//! - [`Design::IsoCycles`]: identification poses once each, then the reference poses in ISO
//!   9283 cycle order (R1..R5, 30 times); every approach direction is the sign of the motion
//!   from the pose before, times run on.
//! - [`Design::Shuffled`]: every measurement (identification poses twice, reference poses 30
//!   times) in a random order, a random approach direction per joint and measurement, a
//!   random payload of {0, 2, 5} kg per measurement and a temperature that rises with time.

use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// Nominal lengths, mm (KINEMATICS.md).
const L1: f64 = 350.0;
const L2: f64 = 150.0;
const L3: f64 = 350.0;
const L4: f64 = 150.0;
const LK: f64 = 629.3;
const G: f64 = 9.80665;

/// Geometric deviations of the hybrid model in the spec's order and units (deg, mm).
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    pub dphi: [f64; 3],
    pub dl1: f64,
    pub dl2: f64,
    pub dl3: f64,
    pub dlk: f64,
    pub dxyz: [f64; 3],
    pub dytcp: f64,
    pub dalpha: f64,
    pub dbeta: f64,
    pub dxaxis: f64,
}

impl Geometry {
    /// Arm 1 of the thesis, Table 9-2.
    pub fn thesis_arm1() -> Self {
        Geometry {
            dphi: [0.106, -0.475, -0.424],
            dl1: -0.050,
            dl2: -0.127,
            dl3: -0.115,
            dlk: -0.213,
            dxyz: [-0.766, -0.945, 1.120],
            dytcp: -0.369,
            dalpha: 0.139,
            dbeta: -0.224,
            dxaxis: -0.496,
        }
    }
}

/// What the simulated arm really does beyond its geometry.
#[derive(Debug, Clone, PartialEq)]
pub enum TrueEffect {
    /// Link angle stops `b/2` short of the commanded angle on the side it came from, deg.
    Backlash { joint: usize, b_deg: f64 },
    /// Gear error of harmonic order `h`: a cos(h q) + b sin(h q), deg.
    Transmission {
        joint: usize,
        order: u32,
        a_deg: f64,
        b_deg: f64,
    },
    /// Encoder gain error: the link turns (1 + s) times the reading.
    Scale { joint: usize, s: f64 },
    /// The tracker frame creeps with time, mm/h.
    Drift { v_mm_per_h: [f64; 3] },
    /// Every link stretches by alpha (T - 22 C), alpha in ppm/K.
    Thermal { alpha_ppm_per_k: f64 },
    /// Self-weight: drive compliances of phi1 and phi4 (deg per N m) under the link weights,
    /// and a tilt of the base bearing (deg per N m) under the overturning moment.
    Gravity {
        c1_deg_per_nm: f64,
        c4_deg_per_nm: f64,
        tilt_deg_per_nm: f64,
    },
    /// A payload at the TCP bending drives 1 and 4, deg per N m.
    Payload {
        c1_deg_per_nm: f64,
        c4_deg_per_nm: f64,
    },
}

/// Link masses of the world's gravity (kg): link 1, the end-effector link (link 2 with its
/// extension to the TCP), link 4 with link 3, and the wrist at the TCP.
const M1: f64 = 4.0;
const MK: f64 = 5.0;
const M4: f64 = 2.0;
const M_WRIST: f64 = 3.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Design {
    IsoCycles,
    Shuffled,
}

#[derive(Debug, Clone)]
pub struct World {
    pub geometry: Geometry,
    pub effects: Vec<TrueEffect>,
    /// CMM noise per axis, mm.
    pub cmm_mm: f64,
    /// Encoder noise per joint, deg.
    pub encoder_deg: [f64; 3],
    /// Scatter of the actual joint position between cycles, deg.
    pub repeatability_deg: f64,
}

impl World {
    pub fn new(effects: Vec<TrueEffect>) -> Self {
        World {
            geometry: Geometry::thesis_arm1(),
            effects,
            cmm_mm: 0.02,
            encoder_deg: [0.003, 0.002, 0.002],
            repeatability_deg: 0.001,
        }
    }
}

fn rx(a: f64, v: [f64; 3]) -> [f64; 3] {
    let (s, c) = a.sin_cos();
    [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]]
}
fn ry(a: f64, v: [f64; 3]) -> [f64; 3] {
    let (s, c) = a.sin_cos();
    [c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]]
}
fn rz(a: f64, v: [f64; 3]) -> [f64; 3] {
    let (s, c) = a.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

/// The hybrid model of KINEMATICS.md at link angles `q` (deg) with all lengths scaled by
/// `stretch` and the arm plane tilted down by `tilt` (rad) about the base, mm. `None` when
/// the four-bar does not close.
fn tcp(g: &Geometry, q_deg: [f64; 3], stretch: f64, tilt: f64) -> Option<[f64; 3]> {
    let q0 = (q_deg[0] + g.dphi[0]).to_radians();
    let q1 = (q_deg[1] + g.dphi[1]).to_radians();
    let q4 = (q_deg[2] + g.dphi[2]).to_radians();
    let (l1, l2, l3, l4, lk) = (
        (L1 + g.dl1) * stretch,
        (L2 + g.dl2) * stretch,
        (L3 + g.dl3) * stretch,
        L4 * stretch,
        (LK + g.dlk) * stretch,
    );
    let a = 2.0 * l2 * (l1 * q1.cos() - l4 * q4.cos());
    let b = 2.0 * l2 * (l1 * q1.sin() - l4 * q4.sin());
    let c = l3 * l3 - l1 * l1 - l2 * l2 - l4 * l4 + 2.0 * l1 * l4 * (q1 - q4).cos();
    let h = a.hypot(b);
    if h == 0.0 || (c / h).abs() > 1.0 {
        return None;
    }
    let base = b.atan2(a);
    let d = (c / h).acos();
    // The branch nearest q4 (angles compared on the circle).
    let dist = |x: f64| {
        ((x - q4 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI)
            .abs()
    };
    let phi2 = if dist(base + d) <= dist(base - d) {
        base + d
    } else {
        base - d
    };
    let mut rho = l1 * q1.cos() + lk * phi2.cos() + g.dxaxis;
    let mut z = l1 * q1.sin() + lk * phi2.sin();
    if tilt != 0.0 {
        // The arm plane tips outwards and down about the base's horizontal axis.
        let (s, c) = tilt.sin_cos();
        (rho, z) = (c * rho + s * z, -s * rho + c * z);
    }
    let v = [rho, g.dytcp, z];
    let r = rx(g.dbeta.to_radians(), ry(g.dalpha.to_radians(), rz(q0, v)));
    Some([r[0] + g.dxyz[0], r[1] + g.dxyz[1], r[2] + g.dxyz[2]])
}

/// One measurement's context.
#[derive(Debug, Clone)]
struct Shot {
    pose: String,
    cycle: u32,
    reference: bool,
    commanded_deg: [f64; 3],
    dir: [i8; 3],
    payload_kg: f64,
    t_s: f64,
    temp_c: f64,
}

impl World {
    /// The TCP the tracker sees for one measurement, given the actual motor angles, mm.
    fn measure(&self, motor_deg: [f64; 3], shot: &Shot) -> Option<[f64; 3]> {
        let mut link = motor_deg;
        let mut stretch = 1.0;
        let mut tilt_deg = 0.0;
        let mut drift = [0.0; 3];
        for e in &self.effects {
            match *e {
                TrueEffect::Backlash { joint, b_deg } => {
                    link[joint] -= f64::from(shot.dir[joint]) * b_deg / 2.0;
                }
                TrueEffect::Transmission {
                    joint,
                    order,
                    a_deg,
                    b_deg,
                } => {
                    let q = motor_deg[joint].to_radians() * f64::from(order);
                    link[joint] += a_deg * q.cos() + b_deg * q.sin();
                }
                TrueEffect::Scale { joint, s } => link[joint] += s * motor_deg[joint],
                TrueEffect::Drift { v_mm_per_h } => {
                    for (d, v) in drift.iter_mut().zip(v_mm_per_h) {
                        *d += v * shot.t_s / 3600.0;
                    }
                }
                TrueEffect::Thermal { alpha_ppm_per_k } => {
                    stretch *= 1.0 + alpha_ppm_per_k * 1e-6 * (shot.temp_c - 22.0);
                }
                TrueEffect::Gravity {
                    c1_deg_per_nm,
                    c4_deg_per_nm,
                    tilt_deg_per_nm,
                } => {
                    let (q1, q4) = (motor_deg[1].to_radians(), motor_deg[2].to_radians());
                    // Link 1 carries its own weight at its middle and the end-effector link
                    // and wrist at A; the end-effector link and wrist hang on drive 4
                    // through the parallelogram (link 4 with link 3 on drive 4 too).
                    let t1 = G * (M1 * 0.5 + MK + M_WRIST) * L1 * 1e-3 * q1.cos();
                    let t4 = G * (MK * 0.5 * LK + M_WRIST * LK + M4 * 0.5 * L4) * 1e-3 * q4.cos();
                    link[1] -= c1_deg_per_nm * t1;
                    link[2] -= c4_deg_per_nm * t4;
                    // Overturning moment about the base: each mass times its reach.
                    let reach1 = L1 * 1e-3 * q1.cos();
                    let reach_k = reach1 + LK * 1e-3 * q4.cos();
                    let moment = G
                        * (M1 * 0.5 * reach1
                            + MK * (reach1 + 0.5 * LK * 1e-3 * q4.cos())
                            + M_WRIST * reach_k);
                    tilt_deg += tilt_deg_per_nm * moment;
                }
                TrueEffect::Payload {
                    c1_deg_per_nm,
                    c4_deg_per_nm,
                } => {
                    let (q1, q4) = (motor_deg[1].to_radians(), motor_deg[2].to_radians());
                    let w = shot.payload_kg * G;
                    link[1] -= c1_deg_per_nm * w * L1 * 1e-3 * q1.cos();
                    link[2] -= c4_deg_per_nm * w * LK * 1e-3 * q4.cos();
                }
            }
        }
        let r = tcp(&self.geometry, link, stretch, tilt_deg.to_radians())?;
        Some([r[0] + drift[0], r[1] + drift[1], r[2] + drift[2]])
    }

    /// A campaign of this world as the spec's CSV text.
    pub fn campaign_csv(
        &self,
        identification_deg: &[[f64; 3]],
        reference_deg: &[[f64; 3]],
        design: Design,
        seed: u64,
    ) -> String {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut shots: Vec<Shot> = Vec::new();
        let shot = |pose: String, cycle: u32, reference: bool, q: [f64; 3]| Shot {
            pose,
            cycle,
            reference,
            commanded_deg: q,
            dir: [1; 3],
            payload_kg: 0.0,
            t_s: 0.0,
            temp_c: 22.0,
        };
        let id_cycles = match design {
            Design::IsoCycles => 1,
            Design::Shuffled => 2,
        };
        for (k, q) in identification_deg.iter().enumerate() {
            for c in 1..=id_cycles {
                shots.push(shot(format!("P{:02}", k + 1), c, false, *q));
            }
        }
        for c in 1..=30 {
            for (k, q) in reference_deg.iter().enumerate() {
                shots.push(shot(format!("R{}", k + 1), c, true, *q));
            }
        }
        if design == Design::Shuffled {
            shots.shuffle(&mut rng);
        }
        let mut previous = [0.0, 90.0, 10.0];
        for (i, s) in shots.iter_mut().enumerate() {
            s.t_s = 40.0 * i as f64;
            match design {
                Design::IsoCycles => {
                    s.dir = std::array::from_fn(|j| {
                        if s.commanded_deg[j] >= previous[j] {
                            1
                        } else {
                            -1
                        }
                    });
                    previous = s.commanded_deg;
                }
                Design::Shuffled => {
                    s.dir = std::array::from_fn(|_| if rng.random_bool(0.5) { 1 } else { -1 });
                    s.payload_kg = [0.0, 2.0, 5.0][rng.random_range(0..3)];
                    // 4 K over the campaign, from 20 C.
                    s.temp_c = 20.0 + 4.0 * s.t_s / 3600.0 / 2.0;
                }
            }
        }
        let cmm = Normal::new(0.0, self.cmm_mm).expect("sigma");
        let rep = Normal::new(0.0, self.repeatability_deg).expect("sigma");
        let enc: Vec<Normal<f64>> = self
            .encoder_deg
            .iter()
            .map(|s| Normal::new(0.0, *s).expect("sigma"))
            .collect();
        let mut out = String::from(
            "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,t_s,dir_phi0,dir_phi1,dir_phi4,payload_kg,temp_c\n",
        );
        for s in &shots {
            let motor: [f64; 3] =
                std::array::from_fn(|j| s.commanded_deg[j] + rep.sample(&mut rng));
            let r = self
                .measure(motor, s)
                .unwrap_or_else(|| panic!("the world's four-bar does not close at {}", s.pose));
            let reading: [f64; 3] = std::array::from_fn(|j| motor[j] + enc[j].sample(&mut rng));
            let m: [f64; 3] = std::array::from_fn(|k| r[k] + cmm.sample(&mut rng));
            out.push_str(&format!(
                "1,{},{},{},{:.6},{:.6},{:.6},{:.5},{:.5},{:.5},{:.1},{},{},{},{},{:.3}\n",
                s.pose,
                s.cycle,
                if s.reference {
                    "reference"
                } else {
                    "identification"
                },
                reading[0],
                reading[1],
                reading[2],
                m[0],
                m[1],
                m[2],
                s.t_s,
                s.dir[0],
                s.dir[1],
                s.dir[2],
                s.payload_kg,
                s.temp_c
            ));
        }
        out
    }
}

#[test]
fn the_world_reproduces_the_spec_test_vectors() {
    // KINEMATICS.md "Test vectors", hybrid column: this file's closure is the spec's.
    let g = Geometry {
        dphi: [0.1, -0.2, 0.15],
        dl1: 0.3,
        dl2: -0.4,
        dl3: 0.5,
        dlk: -0.6,
        dxyz: [0.7, -0.8, 0.9],
        dytcp: -1.0,
        dalpha: 0.05,
        dbeta: -0.07,
        dxaxis: 0.2,
    };
    let cases = [
        ([0.0, 90.0, 0.0], [631.126238, -0.269889, 353.143221]),
        ([35.0, 45.0, 3.1], [718.439127, 502.586073, 285.296229]),
        ([-15.0, 146.0, 26.51], [264.026677, -71.204407, 479.770954]),
        (
            [24.567, 66.052, 4.204],
            [701.400220, 320.199122, 369.135558],
        ),
        (
            [-46.848, 111.417, 25.828],
            [300.737151, -319.890516, 603.853902],
        ),
    ];
    for (q, want) in cases {
        let r = tcp(&g, q, 1.0, 0.0).unwrap();
        for k in 0..3 {
            // The spec prints 6 decimals.
            assert!((r[k] - want[k]).abs() < 2e-6, "{q:?}: {r:?} vs {want:?}");
        }
    }
}
