//! Parallel evaluation for the kinematics crate's pluggable runners (the crate itself has no
//! threads, so it builds for wasm32): scoped threads, one per core by default.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use kinematics::diagnose::{CandidateFit, CandidateRunner};
use kinematics::selfcal::montecarlo::{Trial, TrialRunner};
use kinematics::stiffness::studies::PoseRunner;

/// Runs independent candidate fits on `threads` scoped threads; with a cancel flag, the
/// diagnosis stops at its next candidate once the flag is set.
pub struct Threads {
    pub threads: usize,
    pub cancel: Option<Arc<AtomicBool>>,
}

impl Default for Threads {
    fn default() -> Self {
        Threads::new(
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
        )
    }
}

impl Threads {
    pub fn new(threads: usize) -> Self {
        Threads {
            threads,
            cancel: None,
        }
    }

    /// The same threads, stopping when `flag` is set (a job's cancel request).
    pub fn with_cancel(mut self, flag: Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }
}

impl CandidateRunner for Threads {
    fn run(
        &self,
        n: usize,
        f: &(dyn Fn(usize) -> Option<CandidateFit> + Sync),
    ) -> Vec<Option<CandidateFit>> {
        run_indexed(self.threads, n, f)
            .into_iter()
            .map(Option::flatten)
            .collect()
    }

    fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
    }
}

/// The self-calibration's Monte Carlo trials (thesis 6.6) on the same threads.
impl TrialRunner for Threads {
    fn run(&self, n: usize, f: &(dyn Fn(usize) -> Trial + Sync)) -> Vec<Trial> {
        run_indexed(self.threads, n, f)
            .into_iter()
            .map(|t| {
                t.unwrap_or_else(|| Trial {
                    nominal: Default::default(),
                    before: Default::default(),
                    after: None,
                    grasp_deviation_mm: None,
                    wrist_deviation_deg: None,
                    r_sc: None,
                    error: Some("the trial's worker thread failed".into()),
                })
            })
            .collect()
    }
}

/// The stiffness studies' poses (gravity map, influence samples).
impl PoseRunner for Threads {
    fn map(&self, n: usize, f: &(dyn Fn(usize) -> Vec<f64> + Sync)) -> Vec<Vec<f64>> {
        run_indexed(self.threads, n, f)
            .into_iter()
            .map(Option::unwrap_or_default)
            .collect()
    }
}

/// `f(0) .. f(n - 1)` on up to `threads` scoped threads, results in index order; None for
/// the tasks of a worker that panicked.
pub fn run_indexed<T: Send>(
    threads: usize,
    n: usize,
    f: &(dyn Fn(usize) -> T + Sync),
) -> Vec<Option<T>> {
    let threads = threads.clamp(1, n.max(1));
    if threads == 1 {
        return (0..n).map(|i| Some(f(i))).collect();
    }
    // Work stealing by a shared counter: the tasks differ a lot in cost.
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
    let mut all: Vec<Option<T>> = (0..n).map(|_| None).collect();
    for part in parts.iter_mut() {
        for (i, t) in part.drain(..) {
            all[i] = Some(t);
        }
    }
    all
}
