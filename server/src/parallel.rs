//! Parallel evaluation for the kinematics crate's pluggable runners (the crate itself has no
//! threads, so it builds for wasm32): scoped threads, one per core by default.

use std::sync::atomic::{AtomicUsize, Ordering};

use kinematics::diagnose::{CandidateFit, CandidateRunner};
use kinematics::stiffness::studies::PoseRunner;

/// Runs independent candidate fits on `threads` scoped threads.
pub struct Threads {
    pub threads: usize,
}

impl Default for Threads {
    fn default() -> Self {
        Threads {
            threads: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
        }
    }
}

impl CandidateRunner for Threads {
    fn run(
        &self,
        n: usize,
        f: &(dyn Fn(usize) -> Option<CandidateFit> + Sync),
    ) -> Vec<Option<CandidateFit>> {
        self.map_indexed(n, f)
    }
}

/// The stiffness studies' poses (gravity map, influence samples).
impl PoseRunner for Threads {
    fn map(&self, n: usize, f: &(dyn Fn(usize) -> Vec<f64> + Sync)) -> Vec<Vec<f64>> {
        self.map_indexed(n, f)
    }
}

impl Threads {
    /// `f(0..n)` on the threads, results in index order.
    pub fn map_indexed<T: Send + Default>(
        &self,
        n: usize,
        f: &(dyn Fn(usize) -> T + Sync),
    ) -> Vec<T> {
        let threads = self.threads.clamp(1, n.max(1));
        if threads == 1 {
            return (0..n).map(f).collect();
        }
        // Work stealing by a shared counter: candidate fits differ a lot in cost.
        let next = AtomicUsize::new(0);
        let mut parts: Vec<Vec<(usize, T)>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|_| {
                    s.spawn(|| {
                        let mut out = Vec::new();
                        loop {
                            let i = next.fetch_add(1, Ordering::Relaxed);
                            if i >= n {
                                break;
                            }
                            out.push((i, f(i)));
                        }
                        out
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_default())
                .collect()
        });
        let mut all: Vec<T> = (0..n).map(|_| T::default()).collect();
        for part in parts.iter_mut() {
            for (i, fit) in part.drain(..) {
                all[i] = fit;
            }
        }
        all
    }
}
