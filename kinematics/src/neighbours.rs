//! A replicate-free test of structure left in a residual: do neighbouring poses err alike?
//!
//! Without repeated cycles and without a stated instrument noise, the chi-square tests of the
//! diagnosis have no noise floor to compare with. Noise, though, is independent from pose to
//! pose, while an effect the model lacks moves neighbouring poses (nearest in joint space)
//! alike. The statistic is the spatial autocorrelation of the residual vectors over the
//! nearest-neighbour graph (Moran's I with one neighbour per pose; P. A. P. Moran, "Notes on
//! continuous stochastic phenomena", Biometrika 37, 1950):
//!
//! ```text
//! I = sum_k e_k . e_n(k) / sum_k |e_k|^2,   e_k the residual of pose k less the mean.
//! ```
//!
//! Its null distribution comes from permutations: the residuals shuffled over the poses, the
//! graph kept (a Monte Carlo permutation test, 199 draws, seeded); the p value is the normal
//! tail of the observed I against the permutations' mean and standard deviation, so that it
//! can go below 1/200.
//!
//! Half the mean squared difference of neighbours' residuals, |e_k - e_n(k)|^2 / 2 per axis,
//! bounds the noise from above (the nugget of a variogram): structure between neighbours only
//! adds to it.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::stats::chi2_sf;

/// The outcome of [`neighbour_test`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeighbourTest {
    /// Poses in the test.
    pub poses: usize,
    /// Moran's I of the residuals over the nearest-neighbour graph.
    pub correlation: f64,
    /// One-sided p value of "no structure" (I no larger than by chance).
    pub p_value: f64,
    /// Mean joint-space distance of a pose to its nearest neighbour, deg.
    pub mean_distance_deg: f64,
    /// Upper bound of the position noise per axis from neighbours' residual differences, mm.
    pub noise_bound_mm: f64,
}

/// Draws of the permutation test.
const DRAWS: usize = 199;

/// Index of each point's nearest other point (Euclidean), by brute force: O(n^2 d).
pub fn nearest_neighbours(points: &[Vec<f64>]) -> Vec<usize> {
    (0..points.len())
        .map(|k| {
            let mut best = (usize::MAX, f64::INFINITY);
            for (j, q) in points.iter().enumerate() {
                if j == k {
                    continue;
                }
                let d: f64 = points[k]
                    .iter()
                    .zip(q)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum();
                if d < best.1 {
                    best = (j, d);
                }
            }
            best.0
        })
        .collect()
}

/// The test on one residual per pose (`joints` in rad). `None` with fewer than 8 poses.
pub fn neighbour_test(
    joints: &[Vec<f64>],
    resid: &[Vector3<f64>],
    seed: u64,
) -> Option<NeighbourTest> {
    let n = joints.len().min(resid.len());
    if n < 8 {
        return None;
    }
    let nn = nearest_neighbours(&joints[..n]);
    let mean = resid[..n].iter().sum::<Vector3<f64>>() / n as f64;
    let e: Vec<Vector3<f64>> = resid[..n].iter().map(|r| r - mean).collect();
    let ss: f64 = e.iter().map(|v| v.norm_squared()).sum();
    if !(ss > 0.0 && ss.is_finite()) {
        return None;
    }
    let moran =
        |e: &[Vector3<f64>]| -> f64 { (0..n).map(|k| e[k].dot(&e[nn[k]])).sum::<f64>() / ss };
    let observed = moran(&e);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut shuffled = e.clone();
    let draws: Vec<f64> = (0..DRAWS)
        .map(|_| {
            shuffled.shuffle(&mut rng);
            moran(&shuffled)
        })
        .collect();
    let mu = draws.iter().sum::<f64>() / DRAWS as f64;
    let sd = (draws.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (DRAWS - 1) as f64).sqrt();
    let z = if sd > 0.0 { (observed - mu) / sd } else { 0.0 };
    // Upper normal tail: P(Z > z) = chi2_sf(z^2, 1) / 2 for z >= 0.
    let tail = 0.5 * chi2_sf(z * z, 1.0);
    let p_value = if z >= 0.0 { tail } else { 1.0 - tail };
    let mean_distance_deg = (0..n)
        .map(|k| {
            joints[k]
                .iter()
                .zip(&joints[nn[k]])
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt()
        })
        .sum::<f64>()
        / n as f64;
    let nugget = (0..n)
        .map(|k| (resid[k] - resid[nn[k]]).norm_squared())
        .sum::<f64>()
        / n as f64
        / 2.0
        / 3.0;
    Some(NeighbourTest {
        poses: n,
        correlation: observed,
        p_value,
        mean_distance_deg: mean_distance_deg.to_degrees(),
        noise_bound_mm: nugget.sqrt() * 1e3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, Normal};

    fn grid() -> Vec<Vec<f64>> {
        let mut pts = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                pts.push(vec![i as f64 * 0.05, j as f64 * 0.05]);
            }
        }
        pts
    }

    #[test]
    fn noise_is_not_structure_and_a_smooth_field_is() {
        let pts = grid();
        let mut rng = StdRng::seed_from_u64(3);
        let noise = Normal::new(0.0, 1e-5).unwrap();
        let mut flagged = 0;
        for s in 0..20 {
            let r: Vec<Vector3<f64>> = pts
                .iter()
                .map(|_| Vector3::from_fn(|_, _| noise.sample(&mut rng)))
                .collect();
            let t = neighbour_test(&pts, &r, s).unwrap();
            if t.p_value < 0.01 {
                flagged += 1;
            }
            // The nugget of pure noise is the noise (10 um per axis), within sampling error
            // of 144 pairs (about 10 % on a standard deviation).
            assert!(
                (t.noise_bound_mm - 0.01).abs() < 0.004,
                "{}",
                t.noise_bound_mm
            );
        }
        // At 1 %, 20 noise fields flag none or one or two by chance (binomial: P(>2) < 0.001).
        assert!(flagged <= 2, "{flagged} of 20 noise fields flagged");
        // A smooth field plus the noise (amplitude 30 um against 10 um per axis): part of
        // the field is its mean over the grid, which the test removes, so I is lower than the
        // field's own neighbour correlation (0.46 in this draw); noise alone gives |I| of
        // order 1/sqrt(144) = 0.08.
        let r: Vec<Vector3<f64>> = pts
            .iter()
            .map(|q| {
                Vector3::new((6.0 * q[0]).sin(), (4.0 * q[1]).cos(), 0.0) * 3e-5
                    + Vector3::from_fn(|_, _| noise.sample(&mut rng))
            })
            .collect();
        let t = neighbour_test(&pts, &r, 1).unwrap();
        assert!(t.p_value < 1e-6, "{t:?}");
        assert!(t.correlation > 0.3, "{t:?}");
    }

    #[test]
    fn nearest_neighbour_by_brute_force() {
        let pts = vec![vec![0.0], vec![1.0], vec![1.1], vec![5.0]];
        assert_eq!(nearest_neighbours(&pts), vec![1, 2, 1, 2]);
    }
}
