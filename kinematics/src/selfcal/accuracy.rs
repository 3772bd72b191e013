//! Object accuracy in position and orientation (thesis 6.5, eq. 6.39-6.44; EN ISO 9283 with
//! Euler angles z, y', x'') and the realised object pose when the arms are commanded with one
//! set of grasp points while the object is really held at another (6.6.2, 6.6.3).

use nalgebra::Vector3;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::object::{euler_zyx, object_pose, Pose};
use super::system::System;

/// Accuracy over the reference poses: the mean and the maximum over the poses of AP_p
/// (eq. 4.39) and of the orientation accuracy (eq. 6.43 for the mean, eq. 6.44 for the max).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ObjectAccuracy {
    pub ap_mean_mm: f64,
    pub ap_max_mm: f64,
    pub ao_mean_deg: f64,
    pub ao_max_deg: f64,
}

/// AP_p (mm) and AP_a, AP_b, AP_c (deg, eq. 6.39-6.41) of one pose measured once (n = 1 in
/// eq. 6.42, so the mean of the cycles is the one value).
pub fn pose_error(nominal: &Pose, actual: &Pose) -> (f64, [f64; 3]) {
    let ap = (actual.pos - nominal.pos).norm();
    let e_nom = euler_zyx(&nominal.rot);
    let e_act = euler_zyx(&actual.rot);
    let d = [0, 1, 2].map(|k| {
        let x = (e_act[k] - e_nom[k]).to_degrees();
        (x + 180.0).rem_euclid(360.0) - 180.0
    });
    (ap, d)
}

/// Summary of the pose errors over the reference poses.
pub fn summarize(errors: &[(f64, [f64; 3])]) -> ObjectAccuracy {
    if errors.is_empty() {
        return ObjectAccuracy::default();
    }
    let n = errors.len() as f64;
    let ao_mean = |d: &[f64; 3]| (d[0].abs() + d[1].abs() + d[2].abs()) / 3.0; // eq. 6.43
    let ao_max = |d: &[f64; 3]| d[0].abs().max(d[1].abs()).max(d[2].abs()); // eq. 6.44
    ObjectAccuracy {
        ap_mean_mm: errors.iter().map(|e| e.0).sum::<f64>() / n,
        ap_max_mm: errors.iter().map(|e| e.0).fold(0.0, f64::max),
        ao_mean_deg: errors.iter().map(|e| ao_mean(&e.1)).sum::<f64>() / n,
        ao_max_deg: errors.iter().map(|e| ao_max(&e.1)).fold(0.0, f64::max),
    }
}

/// A normal vector with independent components of standard deviations `sigma`.
pub fn normal3<R: Rng>(rng: &mut R, sigma: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(
        sigma[0] * rng.sample::<f64, _>(StandardNormal),
        sigma[1] * rng.sample::<f64, _>(StandardNormal),
        sigma[2] * rng.sample::<f64, _>(StandardNormal),
    )
}

/// The object pose that results when every arm is commanded to the TCP that puts grasp points
/// `command_uv` at `pose`, each arm reaches its target only to within its position accuracy
/// (a normal error of `sigma_mm` per direction of its base frame 0A_i, eq. 6.50), and the
/// object is really held at `truth_uv`: the direct kinematics of eq. 6.4, 6.5 with the
/// actual grasp points (thesis 6.6.2: "the direct kinematic calculation with the actual grasp
/// points, the calibrated kinematic model and the theoretical joint angles").
pub fn realised_pose<R: Rng>(
    system: &System,
    pose: &Pose,
    command_uv: &[[f64; 2]],
    truth_uv: &[[f64; 2]],
    sigma_mm: &[f64; 3],
    rng: &mut R,
) -> Option<Pose> {
    let tcps: Vec<Vector3<f64>> = system
        .arms
        .iter()
        .zip(command_uv)
        .map(|(arm, uv)| pose.apply(&arm.grasp_point(*uv)) + arm.base_rot * normal3(rng, sigma_mm))
        .collect();
    let truth: Vec<Vector3<f64>> = system
        .arms
        .iter()
        .zip(truth_uv)
        .map(|(arm, uv)| arm.grasp_point(*uv))
        .collect();
    object_pose(&tcps, &truth)
}

/// Object accuracy at the system's reference poses for one draw of the arm errors.
pub fn reference_accuracy<R: Rng>(
    system: &System,
    command_uv: &[[f64; 2]],
    truth_uv: &[[f64; 2]],
    sigma_mm: &[f64; 3],
    rng: &mut R,
) -> Option<ObjectAccuracy> {
    let mut errors = Vec::with_capacity(system.reference_poses.len());
    for pose in &system.reference_poses {
        let actual = realised_pose(system, pose, command_uv, truth_uv, sigma_mm, rng)?;
        errors.push(pose_error(pose, &actual));
    }
    Some(summarize(&errors))
}

/// The mean of several accuracies (the average of Table 6-3 over trials or draws).
pub fn mean_accuracy(list: &[ObjectAccuracy]) -> ObjectAccuracy {
    if list.is_empty() {
        return ObjectAccuracy::default();
    }
    let n = list.len() as f64;
    ObjectAccuracy {
        ap_mean_mm: list.iter().map(|a| a.ap_mean_mm).sum::<f64>() / n,
        ap_max_mm: list.iter().map(|a| a.ap_max_mm).sum::<f64>() / n,
        ao_mean_deg: list.iter().map(|a| a.ao_mean_deg).sum::<f64>() / n,
        ao_max_deg: list.iter().map(|a| a.ao_max_deg).sum::<f64>() / n,
    }
}

/// Draws of a standard normal for callers that need one.
pub fn std_normal<R: Rng>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}
