//! Observability of object poses and the choice of identification poses (thesis 6.4,
//! eq. 6.35-6.38), with the extra condition on the wrist angle alpha_S.
//!
//! The error propagation matrix X (eq. 6.36, 6.37) is the Jacobian, at the nominal grasp
//! points, of the residuals the identification fits: the wrist angles and the grasp-point
//! distances of eq. 6.31-6.33, each weighted by its expected standard deviation. With the
//! joint readings held fixed, alpha_R depends on the grasp points only through HT_Obj (three
//! rotations), so the wrist angles alone give X a rank of 6 for 9 parameters; the distance
//! rows supply the other three, as the distance constraint does in the identification.
//! O1 = (sigma_1 ... sigma_n)^(1/n) / sqrt(m) (eq. 6.38).

use nalgebra::{DMatrix, Vector3};
use serde::{Deserialize, Serialize};

use super::identify::{PoseReading, Problem, SelfcalIdentifyOptions};
use super::object::{euler_zyx_matrix, wrist_angles, Pose};
use super::system::System;
use super::SelfcalError;

/// Noise-free readings of the system holding the object at `poses` with its nominal grasp
/// points and zero wrist offsets (calibrated arm models).
pub fn nominal_readings(system: &System, poses: &[Pose]) -> Result<Vec<PoseReading>, String> {
    poses
        .iter()
        .enumerate()
        .map(|(k, pose)| {
            let joints = system.pose_joints(pose, &system.nominal_uv(), true)?;
            let alpha_r = system
                .arms
                .iter()
                .zip(&joints)
                .map(|(arm, q)| {
                    let (ex, ey) = arm.wrist_axes(&arm.calibrated, q);
                    wrist_angles(&ex, &ey, &(pose.rot * arm.plane.normal))
                        .map(|(r, _)| r)
                        .ok_or_else(|| format!("arm {}: wrist singularity", arm.label))
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(PoseReading {
                pose: format!("S{:02}", k + 1),
                joints,
                alpha_r,
            })
        })
        .collect()
}

/// The thesis' factor on the selection target (6.4): 1 up to a smallest alpha_S of 20 deg,
/// rising linearly to 2 at 30 deg and above.
pub fn alpha_factor(min_alpha_s_deg: f64) -> f64 {
    (1.0 + (min_alpha_s_deg - 20.0) / 10.0).clamp(1.0, 2.0)
}

/// Smallest alpha_S (deg) over the arms holding the object at `pose` with nominal grasp
/// points; None when an arm cannot reach.
pub fn min_alpha_s_deg(system: &System, pose: &Pose) -> Option<f64> {
    let joints = system.pose_joints(pose, &system.nominal_uv(), true).ok()?;
    let mut worst = f64::INFINITY;
    for (arm, q) in system.arms.iter().zip(&joints) {
        let (ex, ey) = arm.wrist_axes(&arm.calibrated, q);
        let (_, s) = wrist_angles(&ex, &ey, &(pose.rot * arm.plane.normal))?;
        worst = worst.min(s.to_degrees());
    }
    Some(worst)
}

/// Observability of one pose set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseSetQuality {
    /// O1 of eq. 6.38.
    pub o1: f64,
    /// Smallest alpha_S over the arms and poses (deg).
    pub min_alpha_s_deg: f64,
    /// The alpha_S factor of 6.4.
    pub alpha_factor: f64,
}

/// One candidate pose with its information matrix X_j^T X_j.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub pose: Pose,
    pub info: DMatrix<f64>,
    pub rows: usize,
    pub min_alpha_s_deg: f64,
}

fn opts_for_selection() -> SelfcalIdentifyOptions {
    SelfcalIdentifyOptions {
        min_alpha_s_deg: 0.0,
        ..Default::default()
    }
}

/// The candidate's Jacobian block (eq. 6.36) at the nominal parameters.
pub fn candidate(system: &System, pose: &Pose) -> Option<Candidate> {
    let min_s = min_alpha_s_deg(system, pose)?;
    let readings = nominal_readings(system, std::slice::from_ref(pose)).ok()?;
    let problem = Problem::build(system, &readings, &opts_for_selection(), 1).ok()?;
    let x0 = problem.nominal();
    let j = problem.jacobian(&x0)?;
    Some(Candidate {
        pose: *pose,
        rows: j.nrows(),
        info: j.transpose() * &j,
        min_alpha_s_deg: min_s,
    })
}

/// ln O1 of a set from its summed information matrix (prod sigma = sqrt(det X^T X)).
fn ln_o1(info: &DMatrix<f64>, rows: usize) -> f64 {
    let n = info.nrows() as f64;
    match info.clone().cholesky() {
        Some(ch) => {
            let ln_det: f64 = ch.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
            ln_det / (2.0 * n) - 0.5 * (rows as f64).ln()
        }
        None => f64::NEG_INFINITY,
    }
}

pub fn quality(cands: &[&Candidate]) -> PoseSetQuality {
    let n = cands.first().map(|c| c.info.nrows()).unwrap_or(0);
    let mut info = DMatrix::zeros(n, n);
    let mut rows = 0;
    let mut min_s = f64::INFINITY;
    for c in cands {
        info += &c.info;
        rows += c.rows;
        min_s = min_s.min(c.min_alpha_s_deg);
    }
    PoseSetQuality {
        o1: ln_o1(&info, rows).exp(),
        min_alpha_s_deg: min_s,
        alpha_factor: alpha_factor(min_s),
    }
}

/// Observability of the given poses.
pub fn pose_set_quality(system: &System, poses: &[Pose]) -> Result<PoseSetQuality, SelfcalError> {
    let cands: Vec<Candidate> = poses
        .iter()
        .enumerate()
        .map(|(k, p)| {
            candidate(system, p).ok_or_else(|| {
                SelfcalError::Input(format!("pose {}: not reachable or singular", k + 1))
            })
        })
        .collect::<Result<_, _>>()?;
    Ok(quality(&cands.iter().collect::<Vec<_>>()))
}

/// Candidate poses about the home pose: positions on a 3 x 3 x 3 grid of +-80 mm (x, y) and
/// +-50 mm (z), orientations a in {-12, 0, 12} deg, (b, c) in {(0, 0), (8, -8), (-8, 8)} deg;
/// kept when every arm reaches and alpha_S >= 10 deg.
pub fn candidates(system: &System) -> Vec<Candidate> {
    let mut out = Vec::new();
    let h = system.home;
    for dx in [-80.0, 0.0, 80.0] {
        for dy in [-80.0, 0.0, 80.0] {
            for dz in [-50.0, 0.0, 50.0] {
                for a in [-12.0f64, 0.0, 12.0] {
                    for (b, c) in [(0.0f64, 0.0f64), (8.0, -8.0), (-8.0, 8.0)] {
                        let pose = Pose {
                            rot: euler_zyx_matrix(a.to_radians(), b.to_radians(), c.to_radians())
                                * h.rot,
                            pos: h.pos + Vector3::new(dx, dy, dz),
                        };
                        if let Some(c) = candidate(system, &pose) {
                            if c.min_alpha_s_deg >= 10.0 {
                                out.push(c);
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// A selected pose set.
#[derive(Debug, Clone)]
pub struct Selection {
    pub poses: Vec<Pose>,
    pub quality: PoseSetQuality,
}

/// Chooses `count` poses maximising O1 (or O1 times the alpha_S factor) by a greedy start and
/// exchange passes (the thesis optimised the same target numerically, Figures 6-8, 6-9).
pub fn select(
    cands: &[Candidate],
    count: usize,
    with_alpha: bool,
) -> Result<Selection, SelfcalError> {
    if cands.len() < count || count == 0 {
        return Err(SelfcalError::Input(format!(
            "{} usable candidate poses for a set of {count}",
            cands.len()
        )));
    }
    let n = cands[0].info.nrows();
    let score = |set: &[usize]| -> f64 {
        let mut info = DMatrix::<f64>::identity(n, n) * 1e-9;
        let mut rows = 0;
        let mut min_s = f64::INFINITY;
        for &i in set {
            info += &cands[i].info;
            rows += cands[i].rows;
            min_s = min_s.min(cands[i].min_alpha_s_deg);
        }
        let f = if with_alpha {
            alpha_factor(min_s).ln()
        } else {
            0.0
        };
        ln_o1(&info, rows) + f
    };
    let mut set: Vec<usize> = Vec::with_capacity(count);
    while set.len() < count {
        let mut best = (f64::NEG_INFINITY, 0);
        for c in 0..cands.len() {
            if set.contains(&c) {
                continue;
            }
            set.push(c);
            let s = score(&set);
            set.pop();
            if s > best.0 {
                best = (s, c);
            }
        }
        set.push(best.1);
    }
    let mut current = score(&set);
    for _ in 0..10 {
        let mut improved = false;
        for slot in 0..count {
            for c in 0..cands.len() {
                if set.contains(&c) {
                    continue;
                }
                let old = set[slot];
                set[slot] = c;
                let s = score(&set);
                if s > current + 1e-12 {
                    current = s;
                    improved = true;
                } else {
                    set[slot] = old;
                }
            }
        }
        if !improved {
            break;
        }
    }
    let chosen: Vec<&Candidate> = set.iter().map(|&i| &cands[i]).collect();
    Ok(Selection {
        poses: chosen.iter().map(|c| c.pose).collect(),
        quality: quality(&chosen),
    })
}
