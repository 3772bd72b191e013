//! The least-squares rigid motion between two point sets (W. Kabsch, "A solution for the
//! best rotation to relate two sets of vectors", Acta Cryst. A32, 1976; the handedness fix of
//! S. Umeyama, IEEE PAMI 13(4), 1991): `to ~ R from + t`. One implementation for the tracker
//! registration of the importers and the registration of probed marks.

use nalgebra::{Matrix3, Vector3};

/// Which orthogonal transforms the fit may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handedness {
    /// A proper rotation, det R = +1.
    Rotation,
    /// The best reflection, det R = -1 (to tell a mirrored frame from a good one).
    Reflection,
}

/// A fitted rigid motion.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidFit {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    /// Sum of squared distances |R from + t - to|^2 over the points.
    pub sum_of_squares: f64,
}

/// The least-squares motion taking `from` onto `to`. `None` for sets of different lengths,
/// fewer than three points, or points on one line (the rotation about it is undetermined).
pub fn fit(from: &[Vector3<f64>], to: &[Vector3<f64>], handedness: Handedness) -> Option<RigidFit> {
    if from.len() != to.len() || from.len() < 3 {
        return None;
    }
    let n = from.len() as f64;
    let cf = from.iter().sum::<Vector3<f64>>() / n;
    let ct = to.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (a, b) in from.iter().zip(to) {
        h += (a - cf) * (b - ct).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let s = svd.singular_values;
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| s[j].total_cmp(&s[i]));
    // Written so that a NaN spread also refuses.
    let spread = s[order[1]] > 1e-9 * s[order[0]].max(1e-300);
    if !spread {
        return None;
    }
    let v = v_t.transpose();
    let det = (v * u.transpose()).determinant();
    let want = match handedness {
        Handedness::Rotation => 1.0,
        Handedness::Reflection => -1.0,
    };
    // The sign of the weakest direction makes det R the one asked for.
    let mut d = Matrix3::identity();
    d[(order[2], order[2])] = if det * want < 0.0 { -1.0 } else { 1.0 };
    let rotation = v * d * u.transpose();
    let translation = ct - rotation * cf;
    let sum_of_squares = from
        .iter()
        .zip(to)
        .map(|(a, b)| (rotation * a + translation - b).norm_squared())
        .sum();
    Some(RigidFit {
        rotation,
        translation,
        sum_of_squares,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;

    fn points() -> Vec<Vector3<f64>> {
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(100.0, 0.0, 0.0),
            Vector3::new(0.0, 80.0, 0.0),
            Vector3::new(10.0, 20.0, 60.0),
            Vector3::new(-30.0, 50.0, 10.0),
        ]
    }

    #[test]
    fn a_known_motion_is_recovered_exactly() {
        let r = Rotation3::from_euler_angles(0.3, -0.7, 2.1).into_inner();
        let t = Vector3::new(1200.0, -40.0, 310.0);
        let from = points();
        let to: Vec<_> = from.iter().map(|p| r * p + t).collect();
        let f = fit(&from, &to, Handedness::Rotation).expect("fit");
        assert_relative_eq!(f.rotation, r, epsilon = 1e-12);
        assert_relative_eq!(f.translation, t, epsilon = 1e-9);
        assert!(f.sum_of_squares < 1e-18);
    }

    #[test]
    fn a_mirrored_set_fits_a_reflection_better_than_any_rotation() {
        let from = points();
        let to: Vec<_> = from.iter().map(|p| Vector3::new(p.x, p.y, -p.z)).collect();
        let rot = fit(&from, &to, Handedness::Rotation).expect("fit");
        let refl = fit(&from, &to, Handedness::Reflection).expect("fit");
        assert!(refl.sum_of_squares < 1e-18);
        assert!(rot.sum_of_squares > 1.0);
        assert_relative_eq!(refl.rotation.determinant(), -1.0, epsilon = 1e-12);
    }

    #[test]
    fn collinear_or_too_few_points_have_no_fit() {
        let line: Vec<_> = (0..5)
            .map(|k| Vector3::new(k as f64, 2.0 * k as f64, 0.0))
            .collect();
        assert!(fit(&line, &line, Handedness::Rotation).is_none());
        assert!(fit(&points()[..2], &points()[..2], Handedness::Rotation).is_none());
        assert!(fit(&points(), &points()[..4], Handedness::Rotation).is_none());
    }
}
