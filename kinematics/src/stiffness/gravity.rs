//! Gravity loads (thesis section 5.5): joint and other masses as point forces, the distributed
//! weight of a link as equivalent nodal loads (tables 5-3 to 5-5, eq. 5.58-5.61).
//!
//! For a vertical beam the weight splits into two end forces `m g / 2` (table 5-3). For a
//! horizontal beam, simply supported (table 5-4) or cantilever (table 5-5), the equivalence of
//! end deflections and rotations gives the same end forces and the end moments
//! `M1 = -M2 = q l^2 / 12` (the consistent loads of the principle of virtual work). A beam at
//! an angle superposes both, so the moments scale with the transverse component of the weight,
//! `cos(phi) m g l / 12` (eq. 5.60, 5.61). In vector form, with `e` the beam axis from its first
//! to its second end and `W` its weight: `M1 = (l / 12) e x W`, `M2 = -M1`.

use nalgebra::Vector3;

use super::NodeLoad;

/// Standard gravity, m/s^2.
pub const G: f64 = 9.81;

/// Gravity vector in the arm base frame (z up).
pub fn gravity() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -G)
}

/// A point mass carried by a node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMass {
    pub node: usize,
    pub point: Vector3<f64>,
    pub mass_kg: f64,
}

/// The weight of a beam between two nodes, its ends at `end1` (first node) and `end2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamWeight {
    pub nodes: (usize, usize),
    pub end1: Vector3<f64>,
    pub end2: Vector3<f64>,
    pub mass_kg: f64,
}

impl BeamWeight {
    /// Equivalent nodal loads (eq. 5.58-5.61) for gravity `g`.
    pub fn nodal_loads(&self, g: &Vector3<f64>) -> [NodeLoad; 2] {
        let w = g * self.mass_kg;
        let d = self.end2 - self.end1;
        let l = d.norm();
        let m1 = if l > 0.0 {
            (d / l).cross(&w) * (l / 12.0)
        } else {
            Vector3::zeros()
        };
        [
            NodeLoad {
                node: self.nodes.0,
                force: w / 2.0,
                moment: m1,
                point: Some(self.end1),
            },
            NodeLoad {
                node: self.nodes.1,
                force: w / 2.0,
                moment: -m1,
                point: Some(self.end2),
            },
        ]
    }
}

/// All gravity loads.
pub fn gravity_loads(
    points: &[PointMass],
    beams: &[BeamWeight],
    g: &Vector3<f64>,
) -> Vec<NodeLoad> {
    let mut out: Vec<NodeLoad> = points
        .iter()
        .map(|p| NodeLoad {
            node: p.node,
            force: g * p.mass_kg,
            moment: Vector3::zeros(),
            point: Some(p.point),
        })
        .collect();
    for b in beams {
        out.extend(b.nodal_loads(g));
    }
    out
}
