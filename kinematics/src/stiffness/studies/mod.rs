//! The stiffness studies behind `paracal stiffness` and the server's jobs (`gravity_map`,
//! `influence`, `loadcases`), so both give the same JSON: a structure solve, the gravity sag
//! map over the workspace (thesis 5.5, Figure 5-24), the identification load cases (Annex
//! 9.6, 9.7, Table 9-6) and the influence analysis (5.4.3, eq. 5.57, Figure 5-23) for the
//! single arm and for the handling system of three arms holding one object.
//!
//! Interfaces in mm and deg; the models inside in SI. Independent poses or samples are
//! evaluated through a [`PoseRunner`], so a caller with threads (the server, the CLI) can map
//! them in parallel while this crate stays without threads (it builds for wasm32).
//!
//! One file per study: `solve` (a structure solve), `gravity_map`, `load_cases` (Table
//! 9-6), `verification_cases` (Table 9-7), `identify` (stiffness from load tests, 5.4.1) and
//! `influence` (5.4.3, Figure 5-23); this index holds the pose runner they share.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::analysis::{identify_arm_stiffness, load_case_residual, ArmParam};
use super::arm::{self, ArmConfig, ArmStiffness};
use super::{Member, Node, NodeLoad, SolveOptions, StiffnessError, Structure};
use crate::paragrip::{nominal_inverse, Workspace};

/// Maps `f` over `0..n` and returns the results in index order. The default runs them one
/// after another; the server and the CLI pass threads.
pub trait PoseRunner: Sync {
    fn map(&self, n: usize, f: &(dyn Fn(usize) -> Vec<f64> + Sync)) -> Vec<Vec<f64>>;
}

/// One after another.
pub struct Sequential;

impl PoseRunner for Sequential {
    fn map(&self, n: usize, f: &(dyn Fn(usize) -> Vec<f64> + Sync)) -> Vec<Vec<f64>> {
        (0..n).map(f).collect()
    }
}

/// Progress callback: `(done, total)`; returning `false` cancels the study.
pub type Progress<'a> = &'a (dyn Fn(usize, usize) -> bool + Sync);

/// A progress callback that never cancels.
pub fn no_progress(_: usize, _: usize) -> bool {
    true
}

fn mm(v: &Vector3<f64>) -> [f64; 3] {
    [v.x * 1e3, v.y * 1e3, v.z * 1e3]
}

/// Maps `n` items in chunks, reporting progress after each chunk and stopping when the
/// callback cancels (then `None`).
fn map_chunked(
    runner: &dyn PoseRunner,
    n: usize,
    chunk: usize,
    progress: Progress,
    f: &(dyn Fn(usize) -> Vec<f64> + Sync),
) -> Option<Vec<Vec<f64>>> {
    let chunks = n.div_ceil(chunk.max(1));
    let done = AtomicUsize::new(0);
    let cancelled = AtomicBool::new(false);
    let parts = runner.map(chunks, &|c| {
        if cancelled.load(Ordering::Relaxed) {
            return Vec::new();
        }
        let range = c * chunk..((c + 1) * chunk).min(n);
        let len = range.len();
        let mut out = Vec::new();
        for i in range {
            let r = f(i);
            out.push(r.len() as f64);
            out.extend(r);
        }
        let d = done.fetch_add(len, Ordering::Relaxed) + len;
        if !progress(d, n) {
            cancelled.store(true, Ordering::Relaxed);
        }
        out
    });
    if cancelled.load(Ordering::Relaxed) {
        return None;
    }
    let mut all = Vec::with_capacity(n);
    for p in parts {
        let mut k = 0;
        while k < p.len() {
            let len = p[k] as usize;
            all.push(p[k + 1..k + 1 + len].to_vec());
            k += 1 + len;
        }
    }
    (all.len() == n).then_some(all)
}

mod gravity_map;
mod identify;
mod influence;
mod load_cases;
mod solve;
mod verification_cases;

pub use gravity_map::*;
pub use identify::*;
pub use influence::*;
pub use load_cases::*;
pub use solve::*;
pub use verification_cases::*;
