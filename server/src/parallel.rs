//! Parallel evaluation for the kinematics crate's pluggable runners (the crate itself has no
//! threads, so it builds for wasm32): scoped threads, one per core by default.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use kinematics::diagnose::{CandidateFit, CandidateRunner};
use kinematics::selfcal::montecarlo::{Trial, TrialRunner};
use kinematics::stiffness::studies::PoseRunner;

/// Told after each unit of work of a batch: (units done, units in the batch).
pub type OnDone = Arc<dyn Fn(usize, usize) + Send + Sync>;

/// Runs independent candidate fits on `threads` scoped threads; with a cancel flag, the
/// diagnosis stops at its next candidate once the flag is set; with `progress`, each unit
/// done is told (the command line's progress bar).
pub struct Threads {
    pub threads: usize,
    pub cancel: Option<Arc<AtomicBool>>,
    pub progress: Option<OnDone>,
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
            progress: None,
        }
    }

    /// The same threads, telling `on_done` after each unit of work.
    pub fn with_progress(mut self, on_done: OnDone) -> Self {
        self.progress = Some(on_done);
        self
    }

    /// [`run_indexed`] on these threads, counting the units done for `progress`.
    fn indexed<T: Send>(&self, n: usize, f: &(dyn Fn(usize) -> T + Sync)) -> Vec<Option<T>> {
        let Some(tell) = &self.progress else {
            return run_indexed(self.threads, n, f);
        };
        let done = AtomicUsize::new(0);
        let counted = |i: usize| {
            let t = f(i);
            tell(done.fetch_add(1, Ordering::Relaxed) + 1, n);
            t
        };
        run_indexed(self.threads, n, &counted)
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
        self.indexed(n, f)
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
        self.indexed(n, f)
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
        self.indexed(n, f)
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// Every unit of a batch is told once, on any number of threads, and the last count told
    /// is the batch's length: what the command line's bar shows.
    #[test]
    fn progress_counts_every_unit_once() {
        for threads in [1, 3] {
            let told = Arc::new(Mutex::new(Vec::new()));
            let t = told.clone();
            let runner = Threads::new(threads).with_progress(Arc::new(move |done, n| {
                t.lock().unwrap().push((done, n));
            }));
            let out = runner.indexed(17, &|i| i * 2);
            assert_eq!(out, (0..17).map(|i| Some(i * 2)).collect::<Vec<_>>());
            let mut seen = told.lock().unwrap().clone();
            seen.sort();
            assert_eq!(seen, (1..=17).map(|d| (d, 17)).collect::<Vec<_>>());
        }
    }
}
