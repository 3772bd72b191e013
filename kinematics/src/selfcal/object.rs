//! Kinematics of the integrated object: direct kinematics of its orientation through the
//! intermediate frame H (thesis eq. 6.3-6.14) and of its position (eq. 6.4), and the inverse
//! kinematics of the nominal wrist-joint angle alpha_R (eq. 6.15-6.21).

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::system::{PoseSpec, System};
use super::SelfcalError;

/// A rigid pose: 0A_Obj of eq. 6.3 as rotation 0T_Obj and position 0r_Obj (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rot: Matrix3<f64>,
    pub pos: Vector3<f64>,
}

impl Pose {
    pub fn from_spec(p: &PoseSpec) -> Pose {
        let [a, b, c] = p.euler_zyx_deg.map(f64::to_radians);
        Pose {
            rot: euler_zyx_matrix(a, b, c),
            pos: Vector3::from(p.position_mm),
        }
    }

    pub fn to_spec(&self) -> PoseSpec {
        PoseSpec {
            position_mm: [self.pos.x, self.pos.y, self.pos.z],
            euler_zyx_deg: euler_zyx(&self.rot).map(f64::to_degrees),
        }
    }

    /// A point of the object frame in the global frame.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.pos
    }
}

/// Rz(a) Ry(b) Rx(c): the Euler z, y', x'' convention of thesis 6.5.
pub fn euler_zyx_matrix(a: f64, b: f64, c: f64) -> Matrix3<f64> {
    *(Rotation3::from_axis_angle(&Vector3::z_axis(), a)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), b)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), c))
    .matrix()
}

/// Euler angles z, y', x'' (rad) of a rotation matrix R = Rz(a) Ry(b) Rx(c).
pub fn euler_zyx(r: &Matrix3<f64>) -> [f64; 3] {
    let b = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let a = r[(1, 0)].atan2(r[(0, 0)]);
    let c = r[(2, 1)].atan2(r[(2, 2)]);
    [a, b, c]
}

/// Orthonormal frame of three points (columns x, y, z), as eq. 6.7-6.9 (for TCPs) and
/// eq. 6.12-6.14 (for grasp points): x from point 2 to point 1, z normal to the plane of the
/// three points, y = z x x. None when the points are (nearly) collinear.
pub fn frame_of_points(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    p3: &Vector3<f64>,
) -> Option<Matrix3<f64>> {
    let d12 = p1 - p2;
    let len = d12.norm();
    if len < 1e-9 {
        return None;
    }
    let ex = d12 / len; // eq. 6.7 / 6.12
    let z = ex.cross(&(p3 - p2));
    let zn = z.norm();
    // sin of the angle at point 2 below 1e-6: collinear, no plane
    if zn < 1e-6 * (p3 - p2).norm().max(1e-9) {
        return None;
    }
    let ez = z / zn; // eq. 6.8 / 6.13
    let ey = ez.cross(&ex); // eq. 6.9 / 6.14
    Some(Matrix3::from_columns(&[ex, ey, ez]))
}

/// 0T_Obj = 0T_H HT_Obj (eq. 6.5), with 0T_H from the TCPs of the first three arms (eq. 6.6)
/// and HT_Obj = (Obj e_Hx, Obj e_Hy, Obj e_Hz)^T from their grasp points (eq. 6.11). For more
/// than three arms the frame H is still built from arms 1-3; the others add their wrist angles
/// and distances to the residual.
pub fn object_rotation(tcp_frame: &Matrix3<f64>, grasp_frame: &Matrix3<f64>) -> Matrix3<f64> {
    tcp_frame * grasp_frame.transpose()
}

/// Object pose from the TCPs (global, mm) and grasp points (object frame, mm): orientation by
/// eq. 6.5 and position by eq. 6.4, 0r_Obj = 0r_TCPi - 0T_Obj Obj b_i, averaged over the arms
/// because the single-arm positions disagree by the arms' errors (the reason the thesis builds
/// the formulation on the orientation).
pub fn object_pose(tcps: &[Vector3<f64>], grasps: &[Vector3<f64>]) -> Option<Pose> {
    let th = frame_of_points(&tcps[0], &tcps[1], &tcps[2])?;
    let gh = frame_of_points(&grasps[0], &grasps[1], &grasps[2])?;
    let rot = object_rotation(&th, &gh);
    let n = tcps.len() as f64;
    let pos = tcps
        .iter()
        .zip(grasps)
        .map(|(t, b)| t - rot * b)
        .sum::<Vector3<f64>>()
        / n;
    Some(Pose { rot, pos })
}

/// The wrist angles of one arm from its wrist frame axes (global) and the contact normal
/// 0n_i = 0T_Obj Obj n_i (eq. 6.19).
///
/// alpha_R (eq. 6.15) is the angle between 0e_WJy and 0e_Sy, where 0e_Sy = n x e_WJx /
/// |n x e_WJx| (eq. 6.18) is the direction of the S axis. Both are normal to the R axis
/// (e_WJx), so alpha_R is the rotation about R; we give it the sign of that rotation (atan2)
/// where eq. 6.15 writes the unsigned arccos, so that the angle and its derivative stay
/// defined through 0 and the measured angle of the encoder can be compared with its sign.
///
/// alpha_S is the angle between the R axis (link 2, pointing to the object) and the T axis
/// (the contact normal pointing into the object, -n); alpha_S = 0 is the singular
/// configuration of section 6.4 with R and T collinear. Returns (alpha_R, alpha_S) in rad, or
/// None in the singularity itself.
pub fn wrist_angles(ex: &Vector3<f64>, ey: &Vector3<f64>, n: &Vector3<f64>) -> Option<(f64, f64)> {
    let s = n.cross(ex);
    let sn = s.norm();
    let alpha_s = (-ex.dot(n)).clamp(-1.0, 1.0).acos();
    if sn < 1e-9 {
        return None;
    }
    let es = s / sn; // eq. 6.18
    let alpha_r = ey.cross(&es).dot(ex).atan2(ey.dot(&es)); // eq. 6.15, signed
    Some((alpha_r, alpha_s))
}

/// The contact planes must not share a tangent (thesis 6.2, Figure 6-5, blue): if every
/// normal is perpendicular to one direction t, the object can slide along t without any grasp
/// point leaving its plane and without any joint noticing, so the grasp points cannot be
/// identified. Checked by the smallest singular value of the stacked unit normals.
pub fn check_contact_planes(system: &System) -> Result<(), SelfcalError> {
    let rows: Vec<Vector3<f64>> = system.arms.iter().map(|a| a.plane.normal).collect();
    let m = nalgebra::DMatrix::from_fn(rows.len(), 3, |i, j| rows[i][j]);
    let svd = m.svd(false, true);
    let (k, smin) =
        svd.singular_values
            .iter()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |acc, (k, &s)| if s < acc.1 { (k, s) } else { acc },
            );
    // 0.2: the normals span less than about 12 deg out of a common plane
    if smin < 0.2 {
        let t = svd
            .v_t
            .as_ref()
            .map(|vt| Vector3::new(vt[(k, 0)], vt[(k, 1)], vt[(k, 2)]))
            .unwrap_or_else(Vector3::zeros);
        let planes: Vec<&str> = system.arms.iter().map(|a| a.plane_name.as_str()).collect();
        return Err(SelfcalError::Geometry(format!(
            "the contact planes {} share the tangent direction ({:.3}, {:.3}, {:.3}) (smallest \
             singular value of the normals {smin:.3}): the object can slide along it without \
             moving a grasp point off its plane, so the grasp points are not identifiable \
             (thesis 6.2, Figure 6-5); grasp a face whose normal has a component along it",
            planes.join(", "),
            t.x,
            t.y,
            t.z
        )));
    }
    Ok(())
}

/// The grasp points of arms 1-3 must span a plane (eq. 6.12-6.13 divide by its normal).
pub fn check_grasp_triangle(system: &System, uv: &[[f64; 2]]) -> Result<(), SelfcalError> {
    let b: Vec<Vector3<f64>> = system
        .arms
        .iter()
        .zip(uv)
        .map(|(a, uv)| a.grasp_point(*uv))
        .collect();
    if frame_of_points(&b[0], &b[1], &b[2]).is_none() {
        return Err(SelfcalError::Geometry(
            "the grasp points of arms 1-3 are collinear: the intermediate frame H of eq. 6.12-6.14 \
             is undefined"
                .into(),
        ));
    }
    Ok(())
}
