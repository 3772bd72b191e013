//! The stiffness studies behind `paracal stiffness` and the server's jobs (`gravity_map`,
//! `influence`, `loadcases`), so both give the same JSON: a structure solve, the gravity sag
//! map over the workspace (thesis 5.5, Figure 5-24), the identification load cases (Annex
//! 9.6, 9.7, Table 9-6) and the influence analysis (5.4.3, eq. 5.57, Figure 5-23) for the
//! single arm and for the handling system of three arms holding one object.
//!
//! Interfaces in mm and deg; the models inside in SI. Independent poses or samples are
//! evaluated through a [`Runner`], so a caller with threads (the server, the CLI) can map
//! them in parallel while this crate stays without threads (it builds for wasm32).
//!
//! One file per study: `solve` (a structure solve), `gravity_map`, `load_cases` (Table
//! 9-6), `verification_cases` (Table 9-7), `identify` (stiffness from load tests, 5.4.1) and
//! `influence` (5.4.3, Figure 5-23); this index holds the pose runner they share.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::analysis::{identify_arm_stiffness_until, load_case_residual, ArmParam};
use super::arm::{self, ArmConfig, ArmStiffness};
use super::{Member, Node, NodeLoad, SolveOptions, StiffnessError, Structure};
use crate::paragrip::{nominal_inverse, Workspace};
use crate::runner::Runner;

/// Progress callback: `(done, total)`. A study is cancelled through its [`Runner`], between
/// any two poses, as every long work of the crate is.
pub type StudyProgress<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// A progress callback that tells nobody.
pub fn no_progress(_: usize, _: usize) {}

fn mm(v: &Vector3<f64>) -> [f64; 3] {
    [v.x * 1e3, v.y * 1e3, v.z * 1e3]
}

/// Maps `f` over `0..n` in chunks through the runner, results in index order, reporting
/// progress after each chunk; `None` when the runner was cancelled.
fn map_chunked<T: Send>(
    runner: &dyn Runner,
    n: usize,
    chunk: usize,
    progress: StudyProgress,
    f: &(dyn Fn(usize) -> T + Sync),
) -> Option<Vec<T>> {
    let chunk = chunk.max(1);
    let done = AtomicUsize::new(0);
    let parts = crate::runner::map(runner, n.div_ceil(chunk), &|c| {
        let mut part = Vec::with_capacity(chunk);
        for i in c * chunk..((c + 1) * chunk).min(n) {
            if runner.cancelled() {
                return None;
            }
            part.push(f(i));
        }
        progress(
            done.fetch_add(part.len(), Ordering::Relaxed) + part.len(),
            n,
        );
        Some(part)
    });
    if runner.cancelled() {
        return None;
    }
    let mut all = Vec::with_capacity(n);
    for part in parts {
        all.extend(part.flatten()?);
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
