//! The element catalog of thesis section 5.3 and the trait new element types implement.
//!
//! Every element gives its local 6 x 6 stiffness matrix `miK_mi` in its own frame at its own
//! origin (the "center of stiffness" of eq. 5.40); the assembly generalises it by the adjoint
//! transform (eq. 5.22) and never needs to know the element type. Directions an element
//! declares rigid are eliminated exactly by the assembly (master-slave), not by a large number.
//!
//! Local load and displacement order: `[fx, fy, fz, mx, my, mz]`, `[ux, uy, uz, rx, ry, rz]`.
//! The cut load `f = K (dx_k - dx_l)` (eq. 5.19) is the load the element applies to its second
//! node, expressed in the element frame.

use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// A compliant element of the structure. Implement this to add an element type; the assembly
/// only calls these methods.
pub trait Element: Send + Sync + std::fmt::Debug {
    /// Short type name (`beam`, `bearing`, ...).
    fn kind(&self) -> &'static str;

    /// Local stiffness matrix in the element frame (SI: N/m, N m/rad). `cut_load` is the
    /// element's cut load of the previous iteration (eq. 5.35), `None` in the first iteration,
    /// where load dependent elements use their predefined unit load (section 5.2.3). Entries of
    /// rigid directions are ignored.
    fn local_stiffness(&self, cut_load: Option<&Vector6<f64>>) -> Matrix6<f64>;

    /// Directions that are rigid (eq. 5.50: unspecified values of a predefined element).
    fn rigid_directions(&self) -> [bool; 6] {
        [false; 6]
    }

    /// Whether the stiffness depends on the cut load (then the solver iterates, fig. 5-9).
    fn is_load_dependent(&self) -> bool {
        false
    }
}

// ---------------------------------------------------------------------------------------------
// Timoshenko beam (eq. 5.39-5.48)

/// Cross section of a beam. Local axes: x along the beam, y across the width `b`, z across the
/// height `h`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum Section {
    /// Thin-walled rectangular tube (Figure 5-11b): outer width `b` (along y), outer height
    /// `h` (along z), wall thickness `t`, metres.
    Rectangular { b: f64, h: f64, t: f64 },
    /// Thin-walled round tube (Figure 5-11c): outer diameter `d`, wall thickness `t`, metres.
    Round { d: f64, t: f64 },
    /// Any section given by its constants (m^2, m^4).
    General { a: f64, iy: f64, iz: f64, it: f64 },
}

/// Section constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SectionProperties {
    /// Area, m^2.
    pub a: f64,
    /// Second moment about local y (bending in the x-z plane), m^4.
    pub iy: f64,
    /// Second moment about local z (bending in the x-y plane), m^4.
    pub iz: f64,
    /// Torsion constant, m^4.
    pub it: f64,
}

impl Section {
    /// Checks dimensions; the message names the offending value.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("section {name} = {v} must be positive"))
            }
        };
        match *self {
            Section::Rectangular { b, h, t } => {
                pos("b", b)?;
                pos("h", h)?;
                pos("t", t)?;
                if 2.0 * t >= b.min(h) {
                    return Err(format!(
                        "rectangular section: wall thickness t = {t} m must be less than half \
                         of min(b, h) = {} m",
                        b.min(h)
                    ));
                }
                Ok(())
            }
            Section::Round { d, t } => {
                pos("d", d)?;
                pos("t", t)?;
                if 2.0 * t > d {
                    return Err(format!(
                        "round section: wall thickness t = {t} m exceeds the radius {} m",
                        d / 2.0
                    ));
                }
                Ok(())
            }
            Section::General { a, iy, iz, it } => {
                pos("a", a)?;
                pos("iy", iy)?;
                pos("iz", iz)?;
                pos("it", it)
            }
        }
    }

    /// Section constants (eq. 5.42-5.48).
    pub fn properties(&self) -> SectionProperties {
        use std::f64::consts::PI;
        match *self {
            Section::Rectangular { b, h, t } => {
                let bi = b - 2.0 * t;
                let hi = h - 2.0 * t;
                // eq. 5.45, 5.46
                let iy = (b * h.powi(3) - bi * hi.powi(3)) / 12.0;
                let iz = (b.powi(3) * h - bi.powi(3) * hi) / 12.0;
                // eq. 5.48 (thin-walled area)
                let a = 2.0 * (b + h) * t;
                // eq. 5.47, Bredt's formula for a closed thin-walled tube: I_T = 4 A_m^2 t / U,
                // with the area enclosed by the wall's mid line A_m and its perimeter U.
                let am = (b - t) * (h - t);
                let it = 4.0 * am * am * t / (2.0 * ((b - t) + (h - t)));
                SectionProperties { a, iy, iz, it }
            }
            Section::Round { d, t } => {
                let di = d - 2.0 * t;
                let i = PI / 64.0 * (d.powi(4) - di.powi(4)); // eq. 5.43
                let it = PI / 32.0 * (d.powi(4) - di.powi(4)); // eq. 5.42
                let a = PI / 4.0 * (d * d - di * di); // eq. 5.44
                SectionProperties {
                    a,
                    iy: i,
                    iz: i,
                    it,
                }
            }
            Section::General { a, iy, iz, it } => SectionProperties { a, iy, iz, it },
        }
    }
}

/// Timoshenko beam (eq. 5.39-5.41): the element frame is at the beam's centre, x along the
/// beam from its first node to its second.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Beam {
    /// Length, m.
    pub length: f64,
    /// Young's modulus, Pa.
    pub e: f64,
    /// Shear modulus, Pa.
    pub g: f64,
    pub section: SectionProperties,
    /// Shear correction factor k (shear area k A). Eq. 5.40 uses the plain area (k = 1).
    pub shear_factor: f64,
}

impl Beam {
    /// Compliance at the centre of the beam, diagonal (eq. 5.40).
    pub fn compliance_diagonal(&self) -> [f64; 6] {
        let l = self.length;
        let s = &self.section;
        let shear = l / (self.g * self.shear_factor * s.a);
        [
            l / (self.e * s.a),
            l.powi(3) / (12.0 * self.e * s.iz) + shear,
            l.powi(3) / (12.0 * self.e * s.iy) + shear,
            l / (self.g * s.it),
            l / (self.e * s.iy),
            l / (self.e * s.iz),
        ]
    }
}

impl Element for Beam {
    fn kind(&self) -> &'static str {
        "beam"
    }
    fn local_stiffness(&self, _cut_load: Option<&Vector6<f64>>) -> Matrix6<f64> {
        // eq. 5.41: K = C^-1, C diagonal at the centre of stiffness.
        let c = self.compliance_diagonal();
        Matrix6::from_diagonal(&Vector6::from_fn(|i, _| 1.0 / c[i]))
    }
}

// ---------------------------------------------------------------------------------------------
// Characteristic curves (sections 5.3.2, 5.3.4)

/// A characteristic curve: displacement (m or rad) for increasing load (N or N m). The secant
/// stiffness `k = F / delta(F)` (eq. 5.49) is interpolated linearly between the points and
/// extrapolated along the last segment; loads below `threshold` use the threshold (backlash).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curve {
    /// `[load, displacement]` pairs, load strictly increasing and positive.
    pub points: Vec<[f64; 2]>,
}

impl Curve {
    pub fn validate(&self) -> Result<(), String> {
        if self.points.len() < 2 {
            return Err("a characteristic curve needs at least 2 points".into());
        }
        for (i, p) in self.points.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite() && p[0] > 0.0 && p[1] > 0.0) {
                return Err(format!(
                    "curve point {i}: load {} and displacement {} must be positive",
                    p[0], p[1]
                ));
            }
            if i > 0 && p[0] <= self.points[i - 1][0] {
                return Err(format!("curve point {i}: loads must increase"));
            }
            if i > 0 && p[1] < self.points[i - 1][1] {
                return Err(format!("curve point {i}: displacements must not decrease"));
            }
        }
        Ok(())
    }

    /// Displacement at load `f` (>= 0), linear interpolation.
    pub fn displacement(&self, f: f64) -> f64 {
        let p = &self.points;
        let seg = match p.iter().position(|q| q[0] >= f) {
            Some(0) => 0,
            Some(i) => i - 1,
            None => p.len() - 2,
        };
        let (a, b) = (p[seg], p[seg + 1]);
        let d = a[1] + (b[1] - a[1]) * (f - a[0]) / (b[0] - a[0]);
        d.max(f64::MIN_POSITIVE)
    }

    /// Secant stiffness at load `f`, with the threshold for small loads.
    pub fn stiffness(&self, f: f64, threshold: f64) -> f64 {
        let f = f.abs().max(threshold);
        f / self.displacement(f)
    }
}

/// A characteristic curve measured together with a moment (pre-tensioning, section 5.3.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CombinedCurve {
    /// The moment of the combined load case, N m.
    pub moment: f64,
    pub curve: Curve,
}

/// Ball bearing from characteristic curves (section 5.3.2, eq. 5.49). Local frame: y is the
/// bearing axis (free rotation), x and z radial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bearing {
    pub radial: Curve,
    pub axial: Curve,
    /// Tilting moment versus tilt angle; `None` for a pivoting bearing (no moment).
    #[serde(default)]
    pub tilt: Option<Curve>,
    /// Radial curve under an additional moment; the stiffness is interpolated linearly
    /// between the uniaxial and this curve by the actual moment (section 5.3.2).
    #[serde(default)]
    pub radial_with_moment: Option<CombinedCurve>,
    #[serde(default)]
    pub axial_with_moment: Option<CombinedCurve>,
    /// Load threshold for forces (N) and moments (N m): 1 in the thesis.
    #[serde(default = "one")]
    pub threshold: f64,
}

fn one() -> f64 {
    1.0
}

fn two() -> f64 {
    2.0
}

impl Bearing {
    pub fn validate(&self) -> Result<(), String> {
        self.radial.validate().map_err(|e| format!("radial: {e}"))?;
        self.axial.validate().map_err(|e| format!("axial: {e}"))?;
        if let Some(t) = &self.tilt {
            t.validate().map_err(|e| format!("tilt: {e}"))?;
        }
        for (name, c) in [
            ("radial_with_moment", &self.radial_with_moment),
            ("axial_with_moment", &self.axial_with_moment),
        ] {
            if let Some(c) = c {
                c.curve.validate().map_err(|e| format!("{name}: {e}"))?;
                if !(c.moment.is_finite() && c.moment > 0.0) {
                    return Err(format!("{name}: moment must be positive"));
                }
            }
        }
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            return Err("threshold must be positive".into());
        }
        Ok(())
    }

    fn with_moment(&self, uni: &Curve, comb: &Option<CombinedCurve>, f: f64, m: f64) -> f64 {
        let k = uni.stiffness(f, self.threshold);
        match comb {
            Some(c) => {
                let kc = c.curve.stiffness(f, self.threshold);
                let w = (m / c.moment).clamp(0.0, 1.0);
                k + (kc - k) * w
            }
            None => k,
        }
    }
}

impl Element for Bearing {
    fn kind(&self) -> &'static str {
        "bearing"
    }
    fn local_stiffness(&self, cut_load: Option<&Vector6<f64>>) -> Matrix6<f64> {
        // First iteration: the predefined unit load (the threshold).
        let f = cut_load.copied().unwrap_or_else(Vector6::zeros);
        let f_rad = f[0].hypot(f[2]);
        let f_ax = f[1].abs();
        let m_rad = f[3].hypot(f[5]);
        let k_rad = self.with_moment(&self.radial, &self.radial_with_moment, f_rad, m_rad);
        let k_ax = self.with_moment(&self.axial, &self.axial_with_moment, f_ax, m_rad);
        let k_tor = self
            .tilt
            .as_ref()
            .map_or(0.0, |c| c.stiffness(m_rad, self.threshold));
        // eq. 5.49, the rotation about the axis is free.
        Matrix6::from_diagonal(&Vector6::new(k_rad, k_ax, k_rad, k_tor, 0.0, k_tor))
    }
    fn is_load_dependent(&self) -> bool {
        true
    }
}

// ---------------------------------------------------------------------------------------------
// Predefined diagonal element (eq. 5.50)

/// One diagonal value of a predefined element.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Stiffness {
    /// N/m or N m/rad.
    Value(f64),
    /// `"rigid"` or `"free"`.
    Named(Named),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Named {
    Rigid,
    Free,
}

impl Stiffness {
    pub const RIGID: Stiffness = Stiffness::Named(Named::Rigid);
    pub const FREE: Stiffness = Stiffness::Named(Named::Free);
}

/// Predefined stiffness element (eq. 5.50): diagonal values; unspecified values are rigid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Predefined {
    pub k: [Stiffness; 6],
}

impl Predefined {
    pub fn validate(&self) -> Result<(), String> {
        for (i, k) in self.k.iter().enumerate() {
            if let Stiffness::Value(v) = k {
                if !(v.is_finite() && *v >= 0.0) {
                    return Err(format!(
                        "{} = {v} must be a non-negative number, \"rigid\" or \"free\"",
                        DIRECTIONS_K[i]
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Names of the six diagonal entries in the structure JSON.
pub const DIRECTIONS_K: [&str; 6] = ["kx", "ky", "kz", "krx", "kry", "krz"];

impl Element for Predefined {
    fn kind(&self) -> &'static str {
        "predefined"
    }
    fn local_stiffness(&self, _cut_load: Option<&Vector6<f64>>) -> Matrix6<f64> {
        Matrix6::from_diagonal(&Vector6::from_fn(|i, _| match self.k[i] {
            Stiffness::Value(v) => v,
            Stiffness::Named(_) => 0.0,
        }))
    }
    fn rigid_directions(&self) -> [bool; 6] {
        std::array::from_fn(|i| self.k[i] == Stiffness::RIGID)
    }
}

// ---------------------------------------------------------------------------------------------
// Vacuum end-effector (eq. 5.51)

/// Vacuum end-effector (section 5.3.4, eq. 5.51): local x is the normal (T axis) pointing from
/// the arm (first node) to the object (second node), y lateral parallel to the wrist's S axis,
/// z lateral perpendicular to it; rotations are free (the wrist joint).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VacuumGripper {
    /// Normal load pressing the object onto the gripper.
    pub compression: Curve,
    /// Normal load pulling the object away (suction of the outer rubber ring, softer).
    pub tension: Curve,
    pub lateral_parallel: Curve,
    pub lateral_perpendicular: Curve,
    /// Threshold of the absolute load, N (2 N in the thesis).
    #[serde(default = "two")]
    pub threshold: f64,
}

impl VacuumGripper {
    pub fn validate(&self) -> Result<(), String> {
        for (n, c) in [
            ("compression", &self.compression),
            ("tension", &self.tension),
            ("lateral_parallel", &self.lateral_parallel),
            ("lateral_perpendicular", &self.lateral_perpendicular),
        ] {
            c.validate().map_err(|e| format!("{n}: {e}"))?;
        }
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            return Err("threshold must be positive".into());
        }
        Ok(())
    }
}

impl Element for VacuumGripper {
    fn kind(&self) -> &'static str {
        "vacuum_gripper"
    }
    fn local_stiffness(&self, cut_load: Option<&Vector6<f64>>) -> Matrix6<f64> {
        let f = cut_load.copied().unwrap_or_else(Vector6::zeros);
        // The cut load is the load the gripper applies to the object (second node): f_x < 0
        // holds back an object pulled away (tension), f_x > 0 pushes back an object pressed
        // on (compression). The first iteration (no load) uses the compression curve.
        let normal = if f[0] < 0.0 {
            &self.tension
        } else {
            &self.compression
        };
        let k_n = normal.stiffness(f[0], self.threshold);
        let k_par = self.lateral_parallel.stiffness(f[1], self.threshold);
        let k_per = self.lateral_perpendicular.stiffness(f[2], self.threshold);
        Matrix6::from_diagonal(&Vector6::new(k_n, k_par, k_per, 0.0, 0.0, 0.0))
    }
    fn is_load_dependent(&self) -> bool {
        true
    }
}
