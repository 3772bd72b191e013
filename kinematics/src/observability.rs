//! Observability of the parameters for a set of poses and the choice of identification poses
//! (thesis 4.6).
//!
//! The error propagation matrix X (eq. 4.53, 4.54) stacks the 3 x n_p Jacobians of the poses,
//! with parameters in rad and m (1 m characteristic length). Its singular values
//! (eq. 4.56) give the five indices compared by Joubair and Bonev:
//! O1 (Born and Menq, eq. 4.57) = (s_1 ... s_L)^(1/L) / sqrt(m), O2 = s_L / s_1 (inverse
//! condition number, Driels and Pathre), O3 = s_L (minimum singular value, Nahvi and
//! Hollerbach), O4 = s_L^2 / s_1 (noise amplification index), O5 = 1 / sum(1 / s_i) (Sun and
//! Hollerbach).

use nalgebra::{DMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::accuracy::Sample;
use crate::identify::stacked_jacobian;
use crate::model::{Model, Observation};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservabilityIndices {
    pub o1: f64,
    pub o2: f64,
    pub o3: f64,
    pub o4: f64,
    pub o5: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observability {
    pub poses: usize,
    pub parameters: Vec<String>,
    /// Singular values of X, largest first.
    pub singular_values: Vec<f64>,
    pub indices: ObservabilityIndices,
    /// Rank of X (singular values above 1e-10 of the largest).
    pub rank: usize,
}

/// Indices from singular values (largest first) for `m` poses.
pub fn indices_from_singular_values(s: &[f64], m: usize) -> ObservabilityIndices {
    let l = s.len();
    if l == 0 || m == 0 {
        return ObservabilityIndices {
            o1: 0.0,
            o2: 0.0,
            o3: 0.0,
            o4: 0.0,
            o5: 0.0,
        };
    }
    let s1 = s[0];
    let sl = s[l - 1];
    let log_mean = s.iter().map(|x| x.max(1e-300).ln()).sum::<f64>() / l as f64;
    let o1 = log_mean.exp() / (m as f64).sqrt();
    let inv_sum: f64 = s.iter().map(|x| 1.0 / x.max(1e-300)).sum();
    ObservabilityIndices {
        o1: if sl > 0.0 { o1 } else { 0.0 },
        o2: if s1 > 0.0 { sl / s1 } else { 0.0 },
        o3: sl,
        o4: if s1 > 0.0 { sl * sl / s1 } else { 0.0 },
        o5: if sl > 0.0 { 1.0 / inv_sum } else { 0.0 },
    }
}

/// Observability of `columns` of the model at parameters `p` (SI) for the given observations.
pub fn observability(
    model: &dyn Model,
    p: &[f64],
    poses: &[Observation],
    columns: &[usize],
) -> Observability {
    let samples: Vec<Sample> = poses
        .iter()
        .map(|o| Sample {
            pose: String::new(),
            cycle: 1,
            obs: o.clone(),
            measured: Vector3::zeros(),
            std_m: None,
        })
        .collect();
    let x = stacked_jacobian(model, p, &samples, columns);
    let mut s: Vec<f64> = x.singular_values().iter().cloned().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    let smax = s.first().cloned().unwrap_or(0.0);
    let rank = s.iter().filter(|&&v| v > smax * 1e-10).count();
    let names = model.parameters();
    Observability {
        poses: poses.len(),
        parameters: columns.iter().map(|&c| names[c].name.clone()).collect(),
        indices: indices_from_singular_values(&s, poses.len()),
        singular_values: s,
        rank,
    }
}

/// Options of the pose selection.
#[derive(Debug, Clone, PartialEq)]
pub struct SelectOptions {
    /// Number of poses to choose.
    pub count: usize,
    /// Minimum distance (m) between the TCP positions of two chosen poses; avoids the
    /// clusters near singularities that the thesis warns about (section 4.6). 0 disables.
    pub min_distance_m: f64,
    /// Maximum passes of the exchange algorithm.
    pub max_passes: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Indices into the candidate list, in the order chosen.
    pub chosen: Vec<usize>,
    pub observability: Observability,
    pub exchanges: usize,
    pub passes: usize,
}

/// log det of the information matrix M = sum X_i^T X_i (O1 is monotone in it for a fixed
/// number of poses: O1 = det(M)^(1/2L) / sqrt(m)).
fn log_det(m: &DMatrix<f64>) -> f64 {
    match m.clone().cholesky() {
        Some(c) => {
            2.0 * c
                .l()
                .diagonal()
                .iter()
                .map(|d| d.max(1e-300).ln())
                .sum::<f64>()
        }
        None => f64::NEG_INFINITY,
    }
}

/// Chooses `count` poses from the candidates that maximise O1, by a greedy start and a
/// Fedorov-style exchange algorithm: swap a chosen pose for a candidate while that raises
/// det(X^T X), subject to the minimum distance between TCP positions.
pub fn select_poses(
    model: &dyn Model,
    p: &[f64],
    candidates: &[Observation],
    columns: &[usize],
    opts: &SelectOptions,
) -> Result<Selection, String> {
    let n = columns.len();
    if opts.count * 3 < n {
        return Err(format!(
            "{} poses give {} data values, fewer than the {} parameters",
            opts.count,
            opts.count * 3,
            n
        ));
    }
    if candidates.len() < opts.count {
        return Err(format!(
            "only {} candidate poses for {} to choose",
            candidates.len(),
            opts.count
        ));
    }
    // Per-candidate information contribution X_i^T X_i and TCP position.
    let mut infos = Vec::with_capacity(candidates.len());
    let mut points = Vec::with_capacity(candidates.len());
    for c in candidates {
        let (r, j) = model.position_jacobian(p, c, columns);
        if !r.iter().all(|v| v.is_finite()) || !j.iter().all(|v| v.is_finite()) {
            infos.push(None);
        } else {
            infos.push(Some(j.transpose() * &j));
        }
        points.push(r);
    }
    let far_enough = |chosen: &[usize], c: usize, skip: Option<usize>| {
        opts.min_distance_m <= 0.0
            || chosen
                .iter()
                .all(|&k| Some(k) == skip || (points[k] - points[c]).norm() >= opts.min_distance_m)
    };
    // Small ridge so the greedy start can rank candidates before M has full rank.
    let ridge = DMatrix::<f64>::identity(n, n) * 1e-12;
    let mut m = ridge.clone();
    let mut chosen: Vec<usize> = Vec::with_capacity(opts.count);
    for _ in 0..opts.count {
        let mut best: Option<(usize, f64)> = None;
        for (c, info) in infos.iter().enumerate() {
            let Some(info) = info else { continue };
            if chosen.contains(&c) || !far_enough(&chosen, c, None) {
                continue;
            }
            let v = log_det(&(&m + info));
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((c, v));
            }
        }
        let Some((c, _)) = best else {
            return Err(format!(
                "cannot place {} poses at least {:.1} mm apart among the candidates",
                opts.count,
                opts.min_distance_m * 1e3
            ));
        };
        if let Some(info) = &infos[c] {
            m += info;
        }
        chosen.push(c);
    }
    // Exchange passes.
    let mut exchanges = 0;
    let mut passes = 0;
    let mut current = log_det(&m);
    for _ in 0..opts.max_passes {
        passes += 1;
        let mut improved = false;
        for slot in 0..chosen.len() {
            let out = chosen[slot];
            let Some(out_info) = &infos[out] else {
                continue;
            };
            let base = &m - out_info;
            let mut best: Option<(usize, f64)> = None;
            for (c, info) in infos.iter().enumerate() {
                let Some(info) = info else { continue };
                if chosen.contains(&c) || !far_enough(&chosen, c, Some(out)) {
                    continue;
                }
                let v = log_det(&(&base + info));
                if v > current + 1e-9 && best.is_none_or(|(_, b)| v > b) {
                    best = Some((c, v));
                }
            }
            if let Some((c, v)) = best {
                m = &base + infos[c].as_ref().expect("checked above");
                chosen[slot] = c;
                current = v;
                exchanges += 1;
                improved = true;
            }
        }
        if !improved {
            break;
        }
    }
    let obs: Vec<Observation> = chosen.iter().map(|&c| candidates[c].clone()).collect();
    Ok(Selection {
        observability: observability(model, p, &obs, columns),
        chosen,
        exchanges,
        passes,
    })
}
