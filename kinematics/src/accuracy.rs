//! Position errors and EN ISO 9283 accuracy (thesis 4.4, eq. 4.39-4.44).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::model::{Model, Observation};

/// One measured pose: what the model needs (observation) and what the metrology saw.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub pose: String,
    pub cycle: u32,
    pub obs: Observation,
    /// Measured TCP position in metres, arm base frame.
    pub measured: Vector3<f64>,
    /// Standard uncertainty of `measured` per axis, metres (`sx_mm`..`sz_mm`), when the
    /// file gives all three.
    pub std_m: Option<Vector3<f64>>,
}

/// Summary of position errors ||r_model - r_measured|| over a set of measurements.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ErrorStats {
    pub n: usize,
    pub mean_mm: f64,
    pub rms_mm: f64,
    pub max_mm: f64,
}

impl ErrorStats {
    pub fn from_errors_mm(errors: &[f64]) -> Self {
        if errors.is_empty() {
            return ErrorStats::default();
        }
        let n = errors.len();
        let mean = errors.iter().sum::<f64>() / n as f64;
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        let max = errors.iter().cloned().fold(0.0, f64::max);
        ErrorStats {
            n,
            mean_mm: mean,
            rms_mm: rms,
            max_mm: max,
        }
    }
}

/// Position error of each sample in mm (eq. 4.46).
pub fn position_errors_mm(model: &dyn Model, p: &[f64], samples: &[Sample]) -> Vec<f64> {
    samples
        .iter()
        .map(|s| (model.position(p, &s.obs) - s.measured).norm() * 1e3)
        .collect()
}

pub fn error_stats(model: &dyn Model, p: &[f64], samples: &[Sample]) -> ErrorStats {
    ErrorStats::from_errors_mm(&position_errors_mm(model, p, samples))
}

/// ISO 9283 figures for one reference pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferencePoint {
    pub pose: String,
    /// Absolute position accuracy AP_p (eq. 4.39), mm.
    pub ap_mm: f64,
    /// Position repeatability RP_p = mean(l_j) + 3 s_l (eq. 4.41-4.44), mm.
    pub rp_mm: f64,
    pub cycles: usize,
    /// Mean measured minus model position, mm (the direction of the error).
    pub deviation_mm: [f64; 3],
}

/// ISO 9283 accuracy over the reference poses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ReferenceAccuracy {
    pub ap_mean_mm: f64,
    pub ap_max_mm: f64,
    pub rp_mean_mm: f64,
    pub points: Vec<ReferencePoint>,
}

/// Groups samples by pose label, in order of first appearance.
pub fn group_by_pose(samples: &[Sample]) -> Vec<(String, Vec<&Sample>)> {
    // An index by label keeps this linear: campaigns of real robots have thousands of poses.
    let mut index: std::collections::HashMap<&str, usize> = std::collections::HashMap::new();
    let mut groups: Vec<(String, Vec<&Sample>)> = Vec::new();
    for s in samples {
        match index.get(s.pose.as_str()) {
            Some(&g) => groups[g].1.push(s),
            None => {
                index.insert(s.pose.as_str(), groups.len());
                groups.push((s.pose.clone(), vec![s]));
            }
        }
    }
    groups
}

/// AP_p and RP_p for each reference pose (KINEMATICS.md "Errors and accuracy", thesis eq.
/// 4.39-4.44): the model's point for the commanded pose against the mean of the measured
/// positions over its n cycles.
///
/// The model's point is the mean over the cycles of the model's point for each cycle, at that
/// cycle's joint readings and covariates (`dir_*`, `t_s`, `payload_kg`, `temp_c`). Without
/// effects this equals the point at the mean joint readings to first order; with an effect
/// that differs between cycles (backlash approached from both sides, drift over interleaved
/// cycles, a varying payload) only the per-cycle mean is right: one cycle's covariates would
/// charge the model with the others' effect.
pub fn reference_accuracy(model: &dyn Model, p: &[f64], samples: &[Sample]) -> ReferenceAccuracy {
    let mut points = Vec::new();
    for (pose, group) in group_by_pose(samples) {
        let n = group.len();
        let mut mean_meas = Vector3::zeros();
        let mut model_point = Vector3::zeros();
        for s in &group {
            mean_meas += s.measured;
            model_point += model.position(p, &s.obs);
        }
        mean_meas /= n as f64;
        model_point /= n as f64;
        let dev = mean_meas - model_point;
        let ap = dev.norm() * 1e3;
        // RP: distances of the cycles from their mean (eq. 4.42-4.44). Cycles measured in
        // another instrument setup are in another frame: each is taken from the mean of
        // its own setup's cycles, so the frames' offset is not counted as scatter.
        let setup_mean = |setup: usize| {
            let (sum, k) = group
                .iter()
                .filter(|s| s.obs.setup == setup)
                .fold((Vector3::zeros(), 0usize), |(a, k), s| {
                    (a + s.measured, k + 1)
                });
            sum / k as f64
        };
        let l: Vec<f64> = group
            .iter()
            .map(|s| (s.measured - setup_mean(s.obs.setup)).norm() * 1e3)
            .collect();
        let l_mean = l.iter().sum::<f64>() / n as f64;
        let s_l = if n > 1 {
            (l.iter().map(|x| (x - l_mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        points.push(ReferencePoint {
            pose,
            ap_mm: ap,
            rp_mm: l_mean + 3.0 * s_l,
            cycles: n,
            deviation_mm: [dev.x * 1e3, dev.y * 1e3, dev.z * 1e3],
        });
    }
    if points.is_empty() {
        return ReferenceAccuracy::default();
    }
    let k = points.len() as f64;
    ReferenceAccuracy {
        ap_mean_mm: points.iter().map(|p| p.ap_mm).sum::<f64>() / k,
        ap_max_mm: points.iter().map(|p| p.ap_mm).fold(0.0, f64::max),
        rp_mean_mm: points.iter().map(|p| p.rp_mm).sum::<f64>() / k,
        points,
    }
}
